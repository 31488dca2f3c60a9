#!/usr/bin/env bash
# One chunk of the PPO grid run (train-ppo --config grid) on the GPU machine, from the repo root:
#   experiments/gpu_ppo_chunk.sh BUDGET_S
# Carry .whl (../shared/tools/device-wheels.sh) and, after the first chunk, runs/ppo_grid.tgz
# (the previous chunk's $OUT/run.tgz). Back in $OUT: run.tgz (carry it into the next chunk),
# policy.npz, metrics.csv, config.json, machine.txt.
set -u
budget=${1:-420}
. experiments/gpu_env.sh
mkdir -p runs
[ -f runs/ppo_grid.tgz ] && tar -xzf runs/ppo_grid.tgz -C runs
python3 -m mjx_walk.cli train-ppo --config grid --out runs/ppo_grid --resume \
  --time-budget "$budget" 2>&1 | tr '\r' '\n' | grep -v -i warp | tail -5
tar -czf "$OUT/run.tgz" --exclude=.checkpoint_partial -C runs ppo_grid
cp runs/ppo_grid/{policy.npz,metrics.csv,config.json} "$OUT/" 2>/dev/null
tail -3 runs/ppo_grid/metrics.csv
