"""The two variants of the latency policy (as shipped before them) graded row by row on the GPU
(``experiments/gpu_rows.sh``), from the repo root:

    python experiments/results/knot_es_2026-12-21c/make_variants.py

Each variant changes knots of different speed rows (``experiments/assemble_rows.py`` picks per
row), from the 1,000-run measure's misses (``../heldout_1000_2026-12-21/``):
- 0.2 m/s: round 16's knot_es pick at -10 deg (scored on heavy draws, mass x U(1.08, 1.15):
  the cell walks too fast above x1.06) in v1; round 17's pick at +10 deg in v2.
- 0.8 m/s +10 deg: the stance-knee target 0.105 -> 0.075 rad (v1) or 0.09 rad (v2): the cell's
  mean stance knee sits at 9.4-10.3 deg against the 10 deg limit.
- 1.2 m/s +10 deg: round 17's knot_es pick in v1 (the +5 deg midpoint walks at cadence 2.4-2.6
  with a 10 deg knee); in v2 the stance-knee target there 0.203 -> 0.15 rad (at +5 deg, halfway
  to the level knot's 0.0, 0.10 -> 0.075 rad).
Neither pick passed knot_es's own checks (held-out draws, 10 runs; the 1.2 m/s row on 100 CPU
runs, 94 -> 91): the GPU grades every variant on 200 runs per row.
- 1.6 m/s -10 deg: the speed trim's gain 0 -> 0.15 (v1) or 0.08 (v2): heavy draws walk 10-18 %
  slow and the trim was off there.
"""

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent / "knot_es_2026-12-18"))
from apply_picks import apply_pick  # noqa: E402  (a knot_es.json pick into a policy)

from mjx_walk import params as P  # noqa: E402
from mjx_walk import policy_io  # noqa: E402

BASE = HERE / "base_latency_8ms.npz"  # the latency policy the variants were made from


def main() -> None:
    base, meta, ctrl = policy_io.load_policy(BASE)
    i08, i16 = P.speed_index(0.8), P.speed_index(1.6)
    j10, jm10 = P.slope_index(10.0), P.slope_index(-10.0)
    for name, knee, trim, picks in (("v1", 0.075, 0.15, [(16, 0.2, -10.0), (17, 1.2, 10.0)]),
                                    ("v2", 0.09, 0.08, [(17, 0.2, 10.0)])):
        p = {k: np.array(v, dtype=np.float64) for k, v in base.items()}
        p["st_knee"][i08, j10] = knee
        p["speed_trim"][i16, jm10, 0] = trim
        if name == "v2":
            p["st_knee"][P.speed_index(1.2), j10] = 0.15
        for rnd, v, sl in picks:
            apply_pick(p, HERE / f"round{rnd}" / "knot_es.json", v, sl)
        note = (f"latency_8ms with st_knee(0.8, +10) {knee}, speed-trim gain(1.6, -10) {trim}, "
                + ("st_knee(1.2, +10) 0.15, " if name == "v2" else "") +
                "knot_es picks " + ", ".join(f"{v:g}:{sl:+g} (round {r})" for r, v, sl in picks))
        policy_io.save_policy(HERE / f"{name}.npz", p, dict(meta, note=note), controller=ctrl)
        print(name, note)


if __name__ == "__main__":
    main()
