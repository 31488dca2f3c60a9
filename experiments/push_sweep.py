"""Push-robustness sweep: one policy, pushes of several sizes (forward and backward) at several
speeds, all in one batched MJX call; writes a JSON list and prints recovery per push.

    python experiments/push_sweep.py [--policy checkpoints/default.npz] [--out runs/push_sweep]
"""

import argparse
import json
from pathlib import Path

import numpy as np

from mjx_walk import metrics, policy_io, rollout, scenario

CONFIG = {
    "speeds": [0.4, 0.65, 1.0, 1.5],
    "forces_n": [-100.0, -60.0, 60.0, 100.0, 150.0],
    "push_duration_s": 0.2,
    "push_start_s": 5.0,
    "duration_s": 12.0,
    "start": "rest",
}

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default="checkpoints/default.npz")
    ap.add_argument("--out", default="runs/push_sweep")
    a = ap.parse_args()
    params, _, _ = policy_io.load_policy(a.policy)
    c = CONFIG
    cells = [scenario.make(v, 0.0, (f, c["push_duration_s"], c["push_start_s"]), c["start"])
             for v in c["speeds"] for f in c["forces_n"]]
    res = rollout.evaluate({k: v[None] for k, v in params.items()}, scenario.stack(cells),
                           c["duration_s"])
    rows = []
    for i, cell in enumerate(cells):
        s = {k: np.asarray(v)[0, i] for k, v in res.items()}
        r = metrics.to_json(s, None, cell, duration=c["duration_s"], backend="mjx",
                            controller="descriptive", policy=a.policy, wall_s=0.0, lists=False)
        rows.append(r)
        print(f"v={r['speed_cmd']:.2f} push={r['push']['force_n']:+.0f} N: fell={r['fell']} "
              f"peak={r['push']['peak_speed']:.2f} recovery_steps={r['push']['recovery_steps']}")
    out = Path(a.out)
    policy_io.atomic_write_text(out / "push_sweep.json", json.dumps({"config": c, "cells": rows},
                                                                     indent=1))
