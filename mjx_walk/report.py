"""Markdown tables of grid runs for the result reports (``experiments/*.py``)."""

from __future__ import annotations

from mjx_walk.metrics import acceptance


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
