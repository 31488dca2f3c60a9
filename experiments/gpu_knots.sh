#!/usr/bin/env bash
# Knot-by-knot CMA-ES on the GPU, then its best graded row by row against the base, in one
# call on the GPU machine (from the repo root):
#   experiments/gpu_knots.sh BUDGET_S "SEL_DRAWS" "HELD_DRAWS" [BASE.npz]
# e.g. experiments/gpu_knots.sh 300 "14 15" "16 17" checkpoints/latency_8ms.npz
# The ES: experiments/grid_campaign.py --preset latency_knots (mjx_walk.optim.es: one CMA-ES per
# speed x slope knot, all of them in one batched MJX call per generation, every run its own draw
# of all four), BUDGET_S seconds, then `mjx-walk export --run`; carry runs/knots.tgz (the $OUT
# run.tgz of the last call) to resume it. Then experiments/gpu_rows.sh: base and the ES's best on
# the selection draws, each speed row from the better, base and assembled on the held-out draws.
# $OUT: run.tgz, metrics.csv, rows.tgz, rows.txt, machine.txt. SETS='knots=[[1.0,10]] seeds=8'
# overrides preset keys (a first chunk only); NO_ENV=1 skips the wheel install (CPU check).
set -u -o pipefail
budget=$1; sel=$2; held=$3; base=${4:-checkpoints/latency_8ms.npz}
[ -n "${NO_ENV:-}" ] || . experiments/gpu_env.sh
args=(--out runs/knots --time-budget "$budget" --resume --pack "$OUT/run.tgz"
      --preset latency_knots)
if [ -f runs/knots.tgz ]; then args+=(--unpack runs/knots.tgz); else args+=(--base "$base"); fi
for kv in ${SETS:-}; do args+=(--set "$kv"); done
t0=$SECONDS
python3 experiments/grid_campaign.py "${args[@]}" 2>&1 | grep -v -i warp | tail -3 \
  || { echo "es chunk failed"; exit 1; }
echo "es: $((SECONDS - t0)) s wall"
cp runs/knots/metrics.csv "$OUT/"
rm -f runs/knots/best.npz
python3 -m mjx_walk.cli export --run runs/knots --out runs/knots/best.npz 2>&1 | grep -v -i warp \
  | tail -1 || { echo "export failed"; exit 1; }
NO_ENV=1 bash experiments/gpu_rows.sh "$sel" "$held" "$base" runs/knots/best.npz
echo "all: $((SECONDS - t0)) s wall"
