"""Which blended entry loses 1.3-1.35 m/s uphill: each table/scheduled entry's 1.2 m/s knot value
replaced by the 1.4 m/s knot's (README.md), through ``combo.py``'s ``ENTRY:5:@6`` edits.
POLICY=path (default checkpoints/default.npz); the committed output used the (h) policy:
git show d73ebfc:checkpoints/default.npz."""

import sys
from multiprocessing import get_context

from combo import work

CELLS = [(v, s, "walking") for v in (1.3, 1.35) for s in (2.5, 5.0, 7.5, 10.0)]

if __name__ == "__main__":
    from mjx_walk import params as P

    names = ["base"] + [k for k in P.TUNABLE if P.SPEC[k].kind in ("table", "sched")]
    if len(sys.argv) > 1:
        names = sys.argv[1].split(",")
    jobs = [(nm, c) for nm in names for c in CELLS]
    with get_context("spawn").Pool(2) as pool:
        res = pool.map(work, [(nm if nm == "base" else f"{nm}:5:@6", c) for nm, c in jobs])
    by = {}
    for (nm, (v, s, _)), (sp, fell, acc) in zip(jobs, res, strict=True):
        by.setdefault(nm, []).append(
            f"{v}/{s:+.1f}:{sp:.2f}{'F' if fell else ''}{'*' if acc else ''}"
        )
    for nm in names:
        print(f"{nm:14s}", " ".join(by[nm]), sum("*" in x for x in by[nm]), flush=True)
