"""The two variants of the shipped latency policy graded row by row on the GPU
(``experiments/gpu_rows.sh``), from the repo root:

    python experiments/results/knot_es_2026-12-21c/make_variants.py

Each variant changes knots of different speed rows (``experiments/assemble_rows.py`` picks per
row), from the 1,000-run measure's misses (``../heldout_1000_2026-12-21/``):
- 0.2 m/s -10 deg: round 16's knot_es pick (scored on heavy draws, mass x U(1.08, 1.15): the
  cell walks too fast above x1.06) in v1; v2 keeps the base's.
- 0.8 m/s +10 deg: the stance-knee target 0.105 -> 0.075 rad (v1) or 0.09 rad (v2): the cell's
  mean stance knee sits at 9.4-10.3 deg against the 10 deg limit.
- 1.2 m/s +10 deg: round 17's knot_es pick in v1 (the +5 deg midpoint walks at cadence 2.4-2.6
  with a 10 deg knee); v2 keeps the base's.
- 1.6 m/s -10 deg: the speed trim's gain 0 -> 0.15 (v1) or 0.08 (v2): heavy draws walk 10-18 %
  slow and the trim was off there.
"""

import json
from pathlib import Path

import numpy as np

from mjx_walk import params as P
from mjx_walk import policy_io

HERE = Path(__file__).parent
BASE = "checkpoints/latency_8ms.npz"


def pick(p: dict, report: Path, speed: float, slope: float) -> None:
    rows = json.loads(report.read_text())["knots"]
    (row,) = [r for r in rows
              if np.isclose(r["speed"], speed) and np.isclose(r["slope_deg"], slope)]
    for key, val in row["pick"]["values"].items():
        name, idx = key.split("[", 1)
        p[name][tuple(int(i) for i in idx.rstrip("]").split(","))] = val


def main() -> None:
    base, meta, ctrl = policy_io.load_policy(BASE)
    i08, i16 = P.speed_index(0.8), P.speed_index(1.6)
    j10, jm10 = P.slope_index(10.0), P.slope_index(-10.0)
    for name, knee, trim, picks in (("v1", 0.075, 0.15, True), ("v2", 0.09, 0.08, False)):
        p = {k: np.array(v, dtype=np.float64) for k, v in base.items()}
        p["st_knee"][i08, j10] = knee
        p["speed_trim"][i16, jm10, 0] = trim
        if picks:
            pick(p, HERE / "round16" / "knot_es.json", 0.2, -10.0)
            pick(p, HERE / "round17" / "knot_es.json", 1.2, 10.0)
        note = (f"latency_8ms with st_knee(0.8, +10) {knee}, speed-trim gain(1.6, -10) {trim}"
                + (", knot_es picks at 0.2:-10 (round 16) and 1.2:+10 (round 17)" if picks else ""))
        policy_io.save_policy(HERE / f"{name}.npz", p, dict(meta, note=note), controller=ctrl)
        print(name, note)


if __name__ == "__main__":
    main()
