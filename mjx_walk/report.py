"""Markdown tables of grid runs for the result reports (``experiments/*.py``)."""

from __future__ import annotations

import json

from mjx_walk.metrics import acceptance

DIGITS = 4  # decimals a result file keeps (0.1 mm, 0.1 mm/s, 1e-4 of a fraction)


def rounded(obj, digits: int = DIGITS):
    """``obj`` (JSON data) with every float rounded to ``digits`` decimals."""
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v, digits) for v in obj]
    return obj


def dumps(x, ind: int = 0) -> str:
    """JSON of ``x`` for a result file: floats :func:`rounded`, indented, with each object or
    list that holds no other (a run, a basin cell) on one line: a line per run."""
    x = rounded(x) if ind == 0 else x
    pad = " " * ind
    if isinstance(x, dict) and any(isinstance(v, (dict, list)) for v in x.values()):
        items = [f"{pad} {json.dumps(k)}: {dumps(v, ind + 1).lstrip()}" for k, v in x.items()]
        return pad + "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(x, list) and any(isinstance(v, (dict, list)) for v in x):
        return pad + "[\n" + ",\n".join(dumps(v, ind + 1) for v in x) + "\n" + pad + "]"
    return pad + json.dumps(x)


def grid_table(runs: list[dict], *, mark_falls: bool = False) -> list[str]:
    """Accepted / runs per (slope, speed) cell of ``grid``/``replay`` JSON runs, as Markdown
    lines (acceptance: :func:`mjx_walk.metrics.acceptance`; ``mark_falls``: add ``nF`` where n
    runs of the cell fell)."""
    speeds = sorted({r["speed_cmd"] for r in runs})
    slopes = sorted({r["slope_deg"] for r in runs})
    lines = ["| slope \\ speed (m/s) | " + " | ".join(f"{v:g}" for v in speeds) + " |",
             "|---|" + "---|" * len(speeds)]
    for s in slopes:
        row = []
        for v in speeds:
            rs = [r for r in runs if r["speed_cmd"] == v and r["slope_deg"] == s]
            f = sum(bool(r["fell"]) for r in rs)
            row.append(f"{sum(acceptance(r) for r in rs)}/{len(rs)}"
                       + (f" {f}F" if mark_falls and f else ""))
        lines.append(f"| {s:+g} deg | " + " | ".join(row) + " |")
    return lines
