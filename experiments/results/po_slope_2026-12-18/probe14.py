"""The 1.4 m/s, +10 deg knot's ``po_gain`` of the shipped (i) policy set to G (``probe14.py
G[,G...]``): 1.3 m/s at +2.5..+10 deg (seed 0, rest and walking), 1.4 m/s at +10 deg from rest
with seeds 0-9 and at +5 deg from rest with seeds 7-9; 20 s, plain MuJoCo (output probe14.txt)."""

import os
import sys

import numpy as np
from walk import walk_variants

from mjx_walk.policy_io import load_policy

CELLS = (
    [(1.3, s, st, 0) for s in (2.5, 5, 7.5, 10) for st in ("rest", "walking")]
    + [(1.4, 10.0, "rest", k) for k in range(10)]
    + [(1.4, 5.0, "rest", k) for k in (7, 8, 9)]
)
POLICY = os.path.join(os.path.dirname(os.path.abspath(__file__)), "candidate.npz")  # = (i)


def variant(p, g):
    q = {k: np.array(x) for k, x in p.items()}
    q["po_gain"][6, 2] = g
    return q


if __name__ == "__main__":
    gs = [float(x) for x in sys.argv[1].split(",")]
    p = load_policy(POLICY)[0]
    res = walk_variants(gs, CELLS, lambda g, c: variant(p, g))
    for g in gs:
        rs = [(c, (r["mean_speed"], r["fell"], r["accepted"])) for c, r in res[g]]
        print(
            g,
            sum(o[2] for _, o in rs),
            "/",
            len(rs),
            " ".join(
                f"{c[0]}/{c[1]:+g}{c[2][0]}{c[3]}:{o[0]:.2f}"
                f"{'F' if o[1] else ''}{'*' if o[2] else ''}"
                for c, o in rs
            ),
            flush=True,
        )
