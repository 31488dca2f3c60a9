# Sourced by the experiments/gpu_*.sh scripts on a GPU machine without package access (from the
# repo root): installs the carried wheels (.whl/: the dependencies of pyproject.toml built for
# that machine) into .site, puts the checkout on PYTHONPATH, and writes the card, core count and
# versions to $OUT/machine.txt.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target .site .whl/*.whl && export PYTHONPATH=$PWD/.site:$PWD || exit 1
export JAX_COMPILATION_CACHE_DIR=/tmp/jaxcache
{ nvidia-smi --query-gpu=name,memory.total --format=csv,noheader; nproc;
  python3 -c "import jax, mujoco; print(jax.__version__, mujoco.__version__, jax.devices())"; } \
  > "$OUT/machine.txt" 2>&1
