#!/usr/bin/env bash
# Issue 13's success rate over many draws, on the GPU machine (from the repo root):
#   experiments/gpu_eval.sh SEEDS DRAW_SEED POLICY.npz [POLICY.npz ...]
# Each policy: `mjx-walk grid --backend mjx` under all four (mass x U(0.85, 1.15), friction
# U(0.5, 1.2), 8 ms delay, observation noise 0.02), walking start, 10 s, SEEDS runs per cell
# (seed 0 the nominal start, the others perturbed; every run its own draw from DRAW_SEED), in
# one batched call; JSON per policy in $OUT (the policy file's parent folder and stem, the draw
# seed and the seeds, so that several draws of one policy do not overwrite each other).
set -u
seeds=$1; draw=$2; shift 2
. experiments/gpu_env.sh
. experiments/all_four.sh
for p in "$@"; do
  name=$(basename "$(dirname "$p")")_$(basename "$p" .npz)_draw${draw}_seeds${seeds}
  t0=$SECONDS
  python3 -m mjx_walk.cli grid --backend mjx --policy "$p" $ALL_FOUR_FLAGS --duration 10 \
    --seeds "$seeds" --draw-seed "$draw" --json "$OUT/grid_${name}.json" 2>&1 | grep -v -i warp \
    | tail -1
  echo "$name: $((SECONDS - t0)) s wall (with the compile)"
done
