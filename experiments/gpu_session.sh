#!/usr/bin/env bash
# One GPU-machine session: install the carried wheels, record the machine, benchmark the
# closed-loop rollout and its peers, then tune on the full grid until the time budget runs out.
# Usage (on the GPU machine, from the repo root): experiments/gpu_session.sh OUT ES_BUDGET_S [BASE]
set -u
out=${1:?out dir}; budget=${2:-200}; base=${3:-}
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target .site .whl/*.whl && export PYTHONPATH=$PWD/.site:$PWD || exit 1
export JAX_COMPILATION_CACHE_DIR=$out/jaxcache
mkdir -p "$out"
{ nvidia-smi --query-gpu=name,memory.total --format=csv; nproc; lscpu | grep "Model name";
  python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"; } \
  > "$out/machine.txt" 2>&1
cat "$out/machine.txt"
if [ "${BENCH:-1}" = 1 ]; then
  timeout 240 python3 -m mjx_walk.cli bench --batch 4096,16384,65536 --duration 1 --peers \
    --peer-batch 8192 2>&1 | grep -v warp | tee "$out/bench.jsonl"
fi
args=(--out "$out/grid_tune" --time-budget "$budget")
[ -n "$base" ] && args+=(--base "$base")
[ -d "$out/grid_tune/checkpoints" ] && args+=(--resume)
timeout $((budget + 150)) python3 experiments/grid_tune_gpu.py "${args[@]}" 2>&1 \
  | grep -v warp | tr '\r' '\n' | grep -v "^$" | tail -4
