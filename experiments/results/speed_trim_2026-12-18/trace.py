"""One plain-MuJoCo run with the speed trim on the level column (``GAIN``, ``MAX``, as
``probe.py LEVEL=1``; ``ERR`` the error clip; no ``GAIN``: the policy's own, ``POLICY``): the
trim after every touchdown and the speed of every step.

    [GAIN=0.2 MAX=0.4 ERR=0.2] DUR=60 python trace.py SPEED SLOPE_DEG rest|walking
"""

import os
import sys

import numpy as np
from probe import env_trim

from mjx_walk import cpu, policy_io, scenario


class Logged(cpu.Descriptive):
    def act(self, *a, **k):
        self.t += a[4]  # dt
        obs, ctrl, cs, info = super().act(*a, **k)
        if bool(info.touchdown):
            self.log.append((float(cs.v_trim), float(cs.x_td), self.t))
        return obs, ctrl, cs, info


if __name__ == "__main__":
    p = policy_io.load_policy(os.environ.get("POLICY", "checkpoints/default.npz"))[0]
    if "GAIN" in os.environ:
        p["speed_trim"] = env_trim(p["speed_trim"].shape, level=True)
    v, s, start = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
    ag = Logged(p)
    ag.log, ag.t = [], 0.0
    out, _ = cpu.replay_json(
        cpu.Runner(),
        ag,
        scenario.make(v, s, None, start, 0),
        float(os.environ.get("DUR", 20)),
        policy="trace",
    )
    print("mean speed (last 5 s)", round(out["mean_speed"], 3), "fell", out["fell"])
    x, tt = np.array([r[1] for r in ag.log]), np.array([r[2] for r in ag.log])
    print("trim after each touchdown", [round(r[0], 3) for r in ag.log])
    print("step speed", np.round(np.diff(x) / np.diff(tt), 2).tolist())
