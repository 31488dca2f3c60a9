"""The push-recovery basin (robustness.py's: walking start, 0.1 s pushes of -60..60 N s in steps
of 5 x 10 phases, plain MuJoCo) of the shipped policy with the speed trim set as ``probe.py``'s
``GAIN MAX [ERR] LEVEL=1`` (level column only), at each speed given; one summary line each.

    GAIN=0.2 MAX=0.4 ERR=0.1 python basin_probe.py 0.65 1.2
"""

import os
import sys

import numpy as np
from probe import env_trim

from mjx_walk import basin, policy_io

if __name__ == "__main__":
    p = policy_io.load_policy(os.environ.get("POLICY", "checkpoints/default.npz"))[0]
    if "GAIN" in os.environ:
        p["speed_trim"] = env_trim(p["speed_trim"].shape, level=True)
    for v in map(float, sys.argv[1:]):
        spec = basin.BasinSpec(speed=v, impulses=tuple(np.round(np.arange(-60, 60.001, 5), 6)))
        s = basin.measure(p, spec, backend="cpu", policy="probe", workers=2)["summary"]
        print(
            os.environ.get("GAIN", "-"),
            os.environ.get("MAX", "-"),
            os.environ.get("ERR", "-"),
            f"{v} m/s: forward best {s['forward_max_best_phase_ns']} every "
            f"{s['forward_min_over_phases_ns']}; backward best {s['backward_max_best_phase_ns']} "
            f"every {s['backward_min_over_phases_ns']}; survived {s['survived_fraction']:.3f}",
            flush=True,
        )
