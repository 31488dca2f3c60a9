"""One line per grid JSON (``mjx-walk grid --json``): accepted, no fall, then every miss
(F = fell, else the mean speed of the last 5 s and k = the mean stance knee, deg).

    python experiments/results/knot_es_2026-12-18/summarize.py GRID.json [...]
"""

import json
import sys

for f in sys.argv[1:]:
    r = json.load(open(f))
    runs = r["runs"] if "runs" in r else r
    acc = sum(x["accepted"] for x in runs)
    nf = sum(not x["fell"] for x in runs)
    bad = [
        f"{x['speed_cmd']:.1f}/{x['slope_deg']:+.0f}:"
        + ("F" if x["fell"] else f"{x['mean_speed']:.2f}k{x['mean_stance_knee_deg']:.0f}")
        for x in runs
        if not x["accepted"]
    ]
    print(f, acc, nf, " ".join(bad))
