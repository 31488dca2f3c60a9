"""Emulates a push-off gain with a slope axis before the format has one: for a run at slope s (deg),
the 1.2 m/s knot's ``po_gain`` is G * max(s, 0) / 10 (the +10 deg knot G, 0 on level ground and
downhill, linear between: what a speed x slope table gives there), the 1.0 m/s knot's ``po_phase``
1.2 (inert where the gain is 0). Variants: G[:G14] (G14: the 1.4 knot's +10 value, default its level
one); a trailing ``!`` leaves ``po_phase`` as it is. Walking start, seed 0, 20 s, plain MuJoCo.
POLICY= (default (h))."""

import os
import sys

import numpy as np
from walk import walk_variants

from mjx_walk.policy_io import load_policy

POLICY = os.environ.get("POLICY", "checkpoints/default.npz")
SL = (2.5, 5, 7.5, 10)
SP = tuple(float(x) for x in os.environ.get("SPEEDS", "1.1,1.2,1.3,1.35").split(","))
CELLS = (
    [(v, s, "walking") for v in SP for s in SL]
    + ([(1.3, s, "rest") for s in SL] if 1.3 in SP else [])
    + ([(1.2, s, "rest") for s in (5, 10)] if 1.2 in SP else [])
)


def variant(p, name, slope):
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    if name == "base":
        return q
    keep_phase = name.endswith("!")  # "!": the 1.0 knot's po_phase left as it is
    g, _, g14 = name.rstrip("!").partition(":")
    f = max(slope, 0.0) / 10.0
    q["po_gain"][5] = float(g) * f
    if g14:
        q["po_gain"][6] = q["po_gain"][6] + (float(g14) - q["po_gain"][6]) * f
    if not keep_phase:
        q["po_phase"][4] = 1.2
    return q


if __name__ == "__main__":
    names = sys.argv[1].split(",")
    p = load_policy(POLICY)[0]
    res = walk_variants(names, [(*c, 0) for c in CELLS], lambda nm, c: variant(p, nm, c[1]))
    for nm in names:
        rs = [(c, (r["mean_speed"], r["fell"], r["accepted"])) for c, r in res[nm]]
        print(nm, sum(o[2] for _, o in rs), "/", len(rs))
        for v in SP:
            cells = " ".join(
                f"{c[1]:+g}{c[2][0]}:{o[0]:.2f}{'F' if o[1] else ''}{'*' if o[2] else ''}"
                for c, o in rs
                if c[0] == v
            )
            print("  ", v, cells)
        sys.stdout.flush()
