#!/usr/bin/env bash
# One resumable chunk of a long `mjx-walk` run on the GPU machine (from the repo root):
#   experiments/gpu_chunk.sh BUDGET_S COMMAND --out DIR [ARGS...]
# e.g. experiments/gpu_chunk.sh 420 tune --out runs/paper
#      experiments/gpu_chunk.sh 420 train-es --config grid_regions --out runs/es
# COMMAND is a resumable `mjx-walk` command (tune, train-es, train-ppo): it runs with
# `--time-budget BUDGET_S --resume`, continuing the run folder DIR if a previous chunk left it
# (carry runs/carry/run.tgz, the last chunk's $OUT/run.tgz, and the .whl wheels). Everything
# comes back in $OUT: run.tgz (the whole run folder, to carry into the next chunk), machine.txt,
# chunk.log.
set -u
budget=$1; shift
. experiments/gpu_env.sh
out=""
prev=""
for a in "$@"; do [ "$prev" = "--out" ] && out=$a; prev=$a; done
[ -n "$out" ] || { echo "gpu_chunk.sh: the command needs --out DIR" >&2; exit 2; }
mkdir -p "$(dirname "$out")"
if [ -f runs/carry/run.tgz ]; then tar -xzf runs/carry/run.tgz -C "$(dirname "$out")"; fi
python3 -m mjx_walk.cli "$@" --time-budget "$budget" --resume 2>&1 | grep -v -i warp \
  > "$OUT/chunk.log"
rc=${PIPESTATUS[0]}
tail -5 "$OUT/chunk.log"
tar -czf "$OUT/run.tgz" -C "$(dirname "$out")" "$(basename "$out")"
exit "$rc"
