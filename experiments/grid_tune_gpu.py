"""Full-grid GPU tuning of the descriptive policy: CMA-ES over the paper's speed x slope grid.

    python experiments/grid_tune_gpu.py [--out runs/grid_tune] [--time-budget S] [--resume]

Config: the ``grid`` preset of :mod:`mjx_walk.optim.es` (10 speeds x 5 slopes x 2 seeds: one
walking start, one rest start with a 60 N push; 8 s episodes; population 96).
"""

import argparse

from mjx_walk import policy_io
from mjx_walk.optim import es

CONFIG = es.resolve_config("grid")

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/grid_tune")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-budget", type=float, default=None)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--base", default=None, help="policy .npz to start the search from")
    a = ap.parse_args()
    base = policy_io.load_policy(a.base)[0] if a.base else None
    r = es.train_es(a.out, config=CONFIG, seed=a.seed, resume=a.resume,
                    time_budget_s=a.time_budget, base=base)
    print({k: r[k] for k in ("fitness_best", "generations", "env_steps", "wall_s")})
