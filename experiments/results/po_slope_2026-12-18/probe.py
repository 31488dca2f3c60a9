"""Edits ENTRY:I:J:VALUE (joined by +; I the speed knot, J the slope knot) of POLICY (default
candidate.npz here), walked at 1.3 m/s x +2.5..+10 deg (walking start, seed 0, 20 s, plain
MuJoCo): ``python probe.py VARIANT[,VARIANT...]`` (``base``: the policy as it is)."""

import os
import sys

import numpy as np
from walk import walk_variants

from mjx_walk.policy_io import load_policy

HERE = os.path.dirname(os.path.abspath(__file__))
POLICY = os.environ.get("POLICY", os.path.join(HERE, "candidate.npz"))
CELLS = [(1.3, s, "walking") for s in (2.5, 5, 7.5, 10)]


def variant(p, name):
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    if name != "base":
        for part in name.split("+"):
            k, i, j, x = part.split(":")
            q[k][int(i), int(j)] = float(x)
    return q


if __name__ == "__main__":
    names = sys.argv[1].split(",")
    p = load_policy(POLICY)[0]
    res = walk_variants(names, [(*c, 0) for c in CELLS], lambda nm, c: variant(p, nm))
    for nm in names:
        rs = [
            (c, (r["mean_speed"], r["fell"], r["accepted"], r["cadence_steps_per_s"]))
            for c, r in res[nm]
        ]
        cells = " ".join(
            f"{c[1]:+g}:{o[0]:.2f}/{o[3]:.1f}{'F' if o[1] else ''}{'*' if o[2] else ''}"
            for c, o in rs
        )
        print(f"{nm} {sum(o[2] for _, o in rs)}/{len(rs)}  {cells}", flush=True)
