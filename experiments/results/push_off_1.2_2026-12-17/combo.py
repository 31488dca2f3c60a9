"""Edits ENTRY:KNOT:VALUE (joined by +; VALUE ``@K``: knot K's value) of a policy, walked at
SPEEDS x 9 slopes (README.md); ``variant`` and ``work`` also serve ``swap.py``.
POLICY=path (default checkpoints/default.npz); the committed output used the (h) policy:
git show d73ebfc:checkpoints/default.npz."""

import os
import sys
from multiprocessing import get_context

import numpy as np

POLICY = os.environ.get("POLICY", "checkpoints/default.npz")
SL = (-10, -7.5, -5, -2.5, 0, 2.5, 5, 7.5, 10)
SP = tuple(float(x) for x in os.environ.get("SPEEDS", "1.1,1.2,1.3,1.35").split(","))
CELLS = [(v, s, "walking") for v in SP for s in SL] + (
    [(1.2, s, "rest") for s in (-10, -5, 0, 5, 10)] if 1.2 in SP else []
)
_S = {}


def variant(p, name):
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    if name != "base":
        for part in name.split("+"):
            k, i, x = part.split(":")
            q[k][int(i)] = q[k][int(x[1:])] if x.startswith("@") else float(x)
    return q


def work(a):
    """(variant name, (speed, slope_deg, start)) -> (mean speed, fell, accepted), 20 s."""
    from mjx_walk import cpu, metrics, scenario
    from mjx_walk.policy_io import load_policy

    name, (v, s, st) = a
    if not _S:
        _S["r"] = cpu.Runner()
        _S["p"] = load_policy(POLICY)[0]
    out, _ = cpu.replay_json(
        _S["r"], variant(_S["p"], name), scenario.make(v, s, start=st), 20.0, policy=POLICY
    )
    return out["mean_speed"], out["fell"], metrics.acceptance(out)


if __name__ == "__main__":
    names = sys.argv[1].split(",")
    jobs = [(nm, n) for nm in names for n in range(len(CELLS))]
    with get_context("spawn").Pool(2) as pool:
        out = pool.map(work, [(nm, CELLS[n]) for nm, n in jobs])
    res = [(nm, n, *o) for (nm, n), o in zip(jobs, out, strict=True)]
    for nm in names:
        rs = [r for r in res if r[0] == nm]
        print(nm, sum(r[4] for r in rs), "/", len(rs))
        for v in SP:
            print(
                "  ",
                v,
                " ".join(
                    f"{CELLS[r[1]][1]:+g}{CELLS[r[1]][2][0]}:{r[2]:.2f}"
                    f"{'F' if r[3] else ''}{'*' if r[4] else ''}"
                    for r in rs
                    if CELLS[r[1]][0] == v
                ),
            )
        sys.stdout.flush()
