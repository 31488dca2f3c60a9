"""A policy with chosen knot_es picks written in, kept or not:

    python experiments/results/knot_es_2026-12-18/apply_picks.py BASE.npz OUT.npz \\
        ROUND/knot_es.json SPEED:SLOPE[,SPEED:SLOPE...]

(run from the repo root): each named knot's pick values (``knot_es.json``, ``pick.values``)
replace the base's entries at that knot; everything else stays the base's.
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # experiments/: knot_es
from knot_es import knot_slots  # noqa: E402

from mjx_walk import policy_io  # noqa: E402


def apply_pick(p: dict, report: str | Path, v: float, s: float) -> None:
    """Write the pick of knot ``v`` m/s, ``s`` deg from ``report`` (a ``knot_es.json``) into the
    parameter dict ``p`` (in place)."""
    rows = json.loads(Path(report).read_text())["knots"]
    (row,) = [r for r in rows if np.isclose(r["speed"], v) and np.isclose(r["slope_deg"], s)]
    for k, ij in knot_slots(v, s):
        p[k][ij] = row["pick"]["values"][f"{k}{list(ij)}"]


def main() -> None:
    base, out, report, knots = sys.argv[1:5]
    p, meta, ctrl = policy_io.load_policy(base)
    for text in knots.split(","):
        v, s = (float(x) for x in text.split(":"))
        apply_pick(p, report, v, s)
    note = meta.get("note", "") + f"; picks of {report} at {knots}"
    policy_io.save_policy(out, p, dict(meta, note=note), controller=ctrl)


if __name__ == "__main__":
    main()
