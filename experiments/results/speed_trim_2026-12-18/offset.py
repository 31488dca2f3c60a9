"""The shipped policy's IP layer aimed at a constant offset from the command (``controller.nominal``
monkey-patched: its speed + OFFSET), trim off; one plain-MuJoCo run per offset, walking start,
seed 0, 20 s.

    python offset.py SPEED SLOPE_DEG OFFSET [OFFSET ...]
"""

import sys

import numpy as np

from mjx_walk import controller, cpu, policy_io, scenario

if __name__ == "__main__":
    p = policy_io.load_policy("checkpoints/default.npz")[0]
    p["speed_trim"] = np.zeros_like(p["speed_trim"])  # trim off
    orig = controller.nominal
    runner = cpu.Runner()
    v, s = float(sys.argv[1]), float(sys.argv[2])
    for off in map(float, sys.argv[3:]):
        controller.nominal = lambda xp, pp, vd, sl, leg, m, o=off: orig(xp, pp, vd + o, sl, leg, m)
        out, _ = cpu.replay_json(
            runner, p, scenario.make(v, s, None, "walking", 0), 20.0, policy="offset"
        )
        print(v, s, off, round(out["mean_speed"], 3), out["cadence_steps_per_s"], out["fell"])
