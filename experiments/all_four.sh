# Sourced by experiments/gpu_eval.sh and gpu_rows.sh (from the repo root, after gpu_env.sh):
# ALL_FOUR_FLAGS = issue 13's combined variation as `mjx-walk grid` flags, from the one
# definition that the report and knot_es.py use (experiments/robustness.py, VARIATIONS[ALL_FOUR]).
ALL_FOUR_FLAGS=$(python3 -c "import sys; sys.path.insert(0, 'experiments')
from robustness import ALL_FOUR, VARIATIONS; print(' '.join(VARIATIONS[ALL_FOUR]))") || exit 1
