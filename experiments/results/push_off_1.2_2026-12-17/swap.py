"""Which blended entry loses 1.3-1.35 m/s uphill: each table/scheduled entry's 1.2 m/s knot value
replaced by the 1.4 m/s knot's (README.md). POLICY=path (default checkpoints/default.npz);
the committed output used the (h) policy: git show d73ebfc:checkpoints/default.npz."""

import os
import sys
from multiprocessing import get_context

import numpy as np

POLICY = os.environ.get("POLICY", "checkpoints/default.npz")
CELLS = [(v, s) for v in (1.3, 1.35) for s in (2.5, 5.0, 7.5, 10.0)]
_S = {}


def variant(p, name):
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    if name != "base":
        src, dst = (6, 5) if not name.startswith("~") else (5, 6)
        k = name.lstrip("~")
        q[k][dst] = q[k][src]
    return q


def work(a):
    from mjx_walk import cpu, metrics, scenario
    from mjx_walk.policy_io import load_policy

    name, n = a
    if not _S:
        _S["r"] = cpu.Runner()
        _S["p"] = load_policy(POLICY)[0]
    v, s = CELLS[n]
    out, _ = cpu.replay_json(
        _S["r"], variant(_S["p"], name), scenario.make(v, s, start="walking"), 20.0, policy=POLICY
    )
    return name, v, s, out["mean_speed"], out["fell"], metrics.acceptance(out)


if __name__ == "__main__":
    from mjx_walk import params as P

    names = ["base"] + [k for k in P.TUNABLE if P.SPEC[k].kind in ("table", "sched")]
    if len(sys.argv) > 1:
        names = sys.argv[1].split(",")
    jobs = [(nm, n) for nm in names for n in range(len(CELLS))]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(work, jobs)
    by = {}
    for nm, v, s, sp, fell, acc in res:
        by.setdefault(nm, []).append(
            f"{v}/{s:+.1f}:{sp:.2f}{'F' if fell else ''}{'*' if acc else ''}"
        )
    for nm in names:
        print(f"{nm:14s}", " ".join(by[nm]), sum("*" in x for x in by[nm]), flush=True)
