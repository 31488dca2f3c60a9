#!/usr/bin/env bash
# One chunk of the grid campaign on the GPU machine (from the repo root):
#   experiments/gpu_chunk.sh BUDGET_S [POPSIZE]
# Carry .whl and (after the first chunk) runs/grid_campaign.tgz; everything comes back in $OUT
# (at most 8 files): run.tgz (the whole run folder with policy.npz and config.json, to carry into
# the next chunk), metrics.csv, chunks.jsonl, machine.txt, bench.jsonl, grid_*.json.
set -u
budget=${1:-420}; pop=${2:-}
. experiments/gpu_env.sh
# PRESET=robust_regions: issue 13's varied models in the fitness (default grid_regions)
args=(--out runs/grid_campaign --time-budget "$budget" --resume --pack "$OUT/run.tgz"
      --preset "${PRESET:-grid_regions}")
if [ -f runs/grid_campaign.tgz ]; then args+=(--unpack runs/grid_campaign.tgz)
else args+=(--base "${BASE:-checkpoints/default.npz}"); fi  # first chunk: the shipped policy or $BASE
[ -n "$pop" ] && args+=(--popsize "$pop")
# optional: SETS='speeds=[1.4,2.0] sigma=0.15' overrides config keys (space-separated KEY=JSON)
for kv in ${SETS:-}; do args+=(--set "$kv"); done
# optional: BENCH=1024,16384 runs `mjx-walk bench` first (closed-loop steps/s on this card)
if [ -n "${BENCH:-}" ]; then
  python3 -m mjx_walk.cli bench --batch "$BENCH" --duration 2 2>&1 | grep -v -i warp \
    | tee "$OUT/bench.jsonl" | tail -4; fi
python3 experiments/grid_campaign.py "${args[@]}" 2>&1 | grep -v -i warp | tail -5
# at most 8 files come back: the run folder (policy, config, checkpoints) is in run.tgz
cp runs/grid_campaign/{metrics.csv,chunks.jsonl} "$OUT/" 2>/dev/null
tail -3 runs/grid_campaign/metrics.csv | cut -c1-400
# optional: EVAL=1 grades the chunk's policy on this card with the MJX grid (all 300 nominal runs,
# 20 s; and issue 13's combined variation, 10 s, walking start), JSON in $OUT
if [ -n "${EVAL:-}" ] && [ -f runs/grid_campaign/policy.npz ]; then
  python3 -m mjx_walk.cli grid --backend mjx --policy runs/grid_campaign/policy.npz --start both \
    --seeds 3 --duration 20 --json "$OUT/grid_nominal.json" 2>&1 | tail -1
  python3 -m mjx_walk.cli grid --backend mjx --policy runs/grid_campaign/policy.npz \
    --mass-scale 0.85:1.15 --friction 0.5:1.2 --delay-ms 8 --obs-noise 0.02 --duration 10 \
    --json "$OUT/grid_varied.json" 2>&1 | tail -1
fi
