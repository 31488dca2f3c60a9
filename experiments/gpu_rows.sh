#!/usr/bin/env bash
# Grade variants of a policy row by row and assemble the best rows, then grade the assembled
# policy on other draws, in one call on the GPU machine (from the repo root):
#   experiments/gpu_rows.sh "SEL_DRAWS" "HELD_DRAWS" BASE.npz VARIANT.npz [VARIANT.npz ...]
# e.g. experiments/gpu_rows.sh "8 9" "10 11" checkpoints/latency_8ms.npz cand/a.npz cand/b.npz
# Every grid: `mjx-walk grid --backend mjx` under all four (mass x U(0.85, 1.15), friction
# U(0.5, 1.2), 8 ms delay, observation noise 0.02), walking start, 10 s, 20 runs per cell (1,000
# runs). Each policy on each selection draw; `experiments/assemble_rows.py` picks each speed
# row's knots from the policy with the most accepted runs on that row (the base on a tie); then
# the base and the assembled policy on each held-out draw. Everything in $OUT/rows.tgz (grid
# JSONs, assembled.npz, assemble.txt) and the summary lines in $OUT/rows.txt.
# GRID_FLAGS replaces "--backend mjx --seeds 20 --duration 10" and NO_ENV=1 skips the wheel
# install (a quick check on the CPU: GRID_FLAGS="--backend cpu --seeds 1 --duration 1").
set -u
sel=$1; held=$2; shift 2
[ -n "${NO_ENV:-}" ] || . experiments/gpu_env.sh
. experiments/all_four.sh
w=/tmp/rows; rm -rf $w; mkdir -p $w/sel $w/held
grid() {  # POLICY DRAW JSON
  python3 -m mjx_walk.cli grid ${GRID_FLAGS:---backend mjx --seeds 20 --duration 10} \
    --policy "$1" $ALL_FOUR_FLAGS --draw-seed "$2" --json "$3" 2>&1 | grep -v -i warp | tail -1 | sed "s|^|$(basename "$3" .json): |" \
    | tee -a "$OUT/rows.txt"
}
name() { echo "$(basename "$(dirname "$1")")_$(basename "$1" .npz)"; }
args=()
for p in "$@"; do
  js=()
  for d in $sel; do f=$w/sel/$(name "$p")_draw${d}.json; grid "$p" "$d" "$f"; js+=("$f"); done
  args+=("$p:$(IFS=,; echo "${js[*]}")")
done
python3 experiments/assemble_rows.py $w/assembled.npz "${args[@]}" > $w/assemble.txt 2>&1 \
  || { cat $w/assemble.txt; exit 1; }
grep -v -i warp $w/assemble.txt | tee -a "$OUT/rows.txt"
for d in $held; do
  grid "$1" "$d" $w/held/$(name "$1")_draw${d}.json
  grid $w/assembled.npz "$d" $w/held/assembled_draw${d}.json
done
tar -czf "$OUT/rows.tgz" -C $w .
