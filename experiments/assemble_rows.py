"""One policy from several variants of a base, a speed row at a time, by their grid results:

    python experiments/assemble_rows.py OUT.npz BASE.npz:GRID.json[,GRID.json...] \\
        VARIANT.npz:GRID.json[,...] [VARIANT.npz:GRID.json[,...] ...]

Every variant must differ from the base only in entries with a speed-knot axis (``table``,
``sched``, ``slope_sched``; :mod:`mjx_walk.params`), so that on the grid's speeds, which are the
knots, a row's runs depend on that row's knots alone: variants that change different rows can be
graded together in one grid each. For each speed row the variant with the most accepted runs on
that row over its grid JSONs (``mjx-walk grid`` output, the same draws for every policy) gives
that row's knots; a tie keeps the earlier one (the base first). Prints the choice per row and
writes OUT.npz (its ``meta_json`` note names the choice). The count of the assembled policy on
these same grids is the best of several per row, a selection: grade it on other draws.
"""

import json
import sys
from pathlib import Path

import numpy as np

from mjx_walk import params as P
from mjx_walk import policy_io

ROW_KINDS = ("table", "sched", "slope_sched")


def row_counts(grids: list[str]) -> dict[int, tuple[int, int]]:
    """Accepted and total runs per speed-knot index over the grid JSONs."""
    out: dict[int, list[int]] = {}
    for g in grids:
        for r in json.loads(Path(g).read_text()):
            c = out.setdefault(P.speed_index(r["speed_cmd"]), [0, 0])
            c[0] += bool(r["accepted"])
            c[1] += 1
    return {i: (a, n) for i, (a, n) in out.items()}


def assemble(base: dict, variants: list[dict], counts: list[dict]) -> tuple[dict, list[int]]:
    """The assembled parameters and, per speed knot, the index of the chosen policy (0 = base,
    k = variants[k - 1]). ``counts``: :func:`row_counts` per policy, the base first."""
    for v in variants:
        for k, e in P.SPEC.items():
            if e.kind not in ROW_KINDS and not np.array_equal(v[k], base[k]):
                raise SystemExit(f"a variant changes {k!r} ({e.kind}): not a per-row entry")
    pols = [base, *variants]
    choice = []
    for i in range(P.NV):
        scores = [c.get(i, (-1, 0))[0] for c in counts]
        choice.append(int(np.argmax(scores)))  # first of the best: the base on a tie
    out = {k: np.array(v, dtype=np.float64) for k, v in base.items()}
    for k, e in P.SPEC.items():
        if e.kind in ROW_KINDS:
            for i, c in enumerate(choice):
                out[k][i] = pols[c][k][i]
    return out, choice


def main() -> None:
    if len(sys.argv) < 4:
        raise SystemExit(__doc__)
    out = sys.argv[1]
    specs = [a.split(":", 1) for a in sys.argv[2:]]
    loaded = [policy_io.load_policy(f) for f, _ in specs]
    counts = [row_counts(g.split(",")) for _, g in specs]
    params, choice = assemble(loaded[0][0], [p for p, _, _ in loaded[1:]], counts)
    names = [f for f, _ in specs]
    for i, c in enumerate(choice):
        row = " ".join(f"{counts[j].get(i, (0, 0))[0]}/{counts[j].get(i, (0, 0))[1]}"
                       for j in range(len(specs)))
        print(f"{P.SPEED_KNOTS[i]:.1f} m/s: {row} -> {names[c]}")
    note = "rows from " + ", ".join(f"{P.SPEED_KNOTS[i]:g}: {Path(names[c]).name}"
                                    for i, c in enumerate(choice))
    meta = dict(loaded[0][1], note=note)
    policy_io.save_policy(out, params, meta, controller=loaded[0][2])


if __name__ == "__main__":
    main()
