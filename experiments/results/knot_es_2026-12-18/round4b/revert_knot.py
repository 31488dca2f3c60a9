"""Round 4b: round 4's policy with one knot's values put back to round 3's.

    python experiments/results/knot_es_2026-12-18/round4b/revert_knot.py \\
        round4/policy.npz round3/policy.npz round4b/policy.npz

(paths under experiments/results/knot_es_2026-12-18/; run from the repo root). The knot is
0.8 m/s, +10 deg: round 4's pick there lost 0.8 m/s +5 deg under mass x0.9, friction 0.6.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # experiments/: knot_es
from knot_es import knot_slots  # noqa: E402

from mjx_walk import policy_io  # noqa: E402

KNOTS = [(0.8, 10.0)]


def main() -> None:
    src, keep_from, out = sys.argv[1:4]
    p, meta, ctrl = policy_io.load_policy(src)
    q = policy_io.load_policy(keep_from)[0]
    for v, s in KNOTS:
        for k, ij in knot_slots(v, s):
            p[k][ij] = q[k][ij]
    print("entries differing from", keep_from, [k for k in p if not np.array_equal(p[k], q[k])])
    note = meta.get("note", "") + "; knot 0.8:+10 back to round 3"
    policy_io.save_policy(out, p, dict(meta, note=note), controller=ctrl)


if __name__ == "__main__":
    main()
