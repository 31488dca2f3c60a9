"""The CPU tuning run that produced the shipped ``checkpoints/default.npz`` (no GPU was available):
CMA-ES on 4 speeds x 3 slopes x 2 starts (walking, rest), 6 s episodes, population 12,
40 generations (about 32 minutes on a 2-core CPU).

    python experiments/cpu_grid_tune.py [--out runs/cpu_tune] [--resume]
"""

import argparse
from pathlib import Path

from mjx_walk.optim import es

CONFIG = es.resolve_config(str(Path(__file__).with_name("cpu_tune_config.json")))

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/cpu_tune")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--time-budget", type=float, default=None)
    a = ap.parse_args()
    r = es.train_es(a.out, config=CONFIG, seed=a.seed, resume=a.resume,
                    time_budget_s=a.time_budget)
    print({k: r[k] for k in ("fitness_best", "generations", "env_steps", "wall_s")})
