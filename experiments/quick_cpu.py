"""A quick ES run on a 2-core CPU (the ``quick`` preset: 2 speeds, 2 s episodes, population 8).

    python experiments/quick_cpu.py [--out runs/quick_cpu] [--resume]
"""

import argparse

from mjx_walk.optim import es

CONFIG = es.resolve_config("quick")

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/quick_cpu")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true")
    a = ap.parse_args()
    r = es.train_es(a.out, config=CONFIG, seed=a.seed, resume=a.resume)
    print({k: r[k] for k in ("fitness_best", "generations", "env_steps", "wall_s")})
