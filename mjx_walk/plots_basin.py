"""Figures of push-recovery basins (matplotlib Agg): survival over impulse x phase with the IP
model's viability boundary drawn over it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjx_walk.plots import _save, plt


def basin_grid(cells: list[dict]) -> tuple[list[float], list[float], np.ndarray, np.ndarray,
                                              np.ndarray]:
    """(impulses N s, phases, survived (I, P) bool, ip_viable (I, P) bool, recovery steps (I, P)
    float, NaN where none) from basin JSON cells."""
    imps = sorted({c["impulse_ns"] for c in cells})
    phases = sorted({c["phase"] for c in cells})
    surv = np.zeros((len(imps), len(phases)), dtype=bool)
    viab = np.zeros_like(surv)
    rec = np.full(surv.shape, np.nan)
    for c in cells:
        i, j = imps.index(c["impulse_ns"]), phases.index(c["phase"])
        surv[i, j] = c["survived"]
        viab[i, j] = c["ip_viable"]
        if c.get("recovery_steps") is not None:
            rec[i, j] = c["recovery_steps"]
    return imps, phases, surv, viab, rec


def draw_basin(ax, cells: list[dict], title: str = "") -> None:
    """One basin on ``ax``: green survived / red fell, the recovery steps written in each
    survived pushed cell, and the IP model's viable region outlined in black."""
    from matplotlib.colors import ListedColormap

    imps, phases, surv, viab, rec = basin_grid(cells)
    ax.imshow(surv.astype(float), origin="lower", aspect="auto", vmin=0, vmax=1,
              cmap=ListedColormap(["#e06060", "#70c070"]))
    for i in range(len(imps)):
        for j in range(len(phases)):
            if surv[i, j] and not np.isnan(rec[i, j]):
                ax.text(j, i, f"{rec[i, j]:.0f}", ha="center", va="center", fontsize=6)
            elif surv[i, j] and imps[i] != 0:
                ax.text(j, i, "-", ha="center", va="center", fontsize=6)
    if viab.any() and not viab.all():
        ax.contour(np.arange(len(phases)), np.arange(len(imps)), viab.astype(float),
                   levels=[0.5], colors="k", linewidths=1.5)
    ax.set_xticks(range(len(phases)), [f"{p:g}" for p in phases])
    step = max(1, len(imps) // 12)
    ax.set_yticks(range(0, len(imps), step), [f"{imps[i]:g}" for i in range(0, len(imps), step)])
    ax.set_xlabel("push phase (fraction of the step after touchdown)")
    ax.set_ylabel("impulse on the torso (N s, + forward)")
    ax.set_title(title, fontsize=9)


def basin_heatmap(result: dict, path: str | Path) -> None:
    """The ``mjx-walk basin`` figure of one basin JSON object."""
    fig, ax = plt.subplots(figsize=(1.5 + 0.5 * len({c["phase"] for c in result["cells"]}),
                                    1.5 + 0.22 * len({c["impulse_ns"] for c in result["cells"]})),
                           layout="constrained")
    draw_basin(ax, result["cells"], _title(result))
    _save(fig, path)


def basins_figure(results: list[dict], path: str | Path) -> None:
    """Several basins side by side (e.g. three speeds)."""
    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 6.5), squeeze=False, layout="constrained")
    for ax, r in zip(axes[0], results, strict=True):
        draw_basin(ax, r["cells"], _title(r))
    _save(fig, path)


def _title(r: dict) -> str:
    return (f"{r['speed_cmd']:g} m/s, slope {r['slope_deg']:g} deg ({r['backend']}): green "
            f"survived (recovery steps), red fell;\nblack line: IP model viable boundary")


def reach_grid_figure(result: dict, path: str | Path) -> None:
    """The push sweep over a grid (``mjx-walk basin --speeds ... --slopes ...``): per command,
    the forward and the backward reach at the worst phase (N s: the largest impulse survived
    at every phase with every smaller one), speed x slope; a cross where the command had no
    reference step."""
    bs = result["commands"]
    speeds = sorted({b["speed_cmd"] for b in bs})
    slopes = sorted({b["slope_deg"] for b in bs})
    fig, axes = plt.subplots(1, 2, figsize=(2 * (2.8 + 0.7 * len(slopes)),
                                            2.0 + 0.4 * len(speeds)),
                             squeeze=False, layout="constrained")
    for ax, key, name in zip(axes[0], ("forward_min_over_phases_ns",
                                       "backward_min_over_phases_ns"),
                             ("forward", "backward"), strict=True):
        z = np.full((len(speeds), len(slopes)), np.nan)
        for b in bs:
            if b.get("summary"):
                z[speeds.index(b["speed_cmd"]), slopes.index(b["slope_deg"])] = b["summary"][key]
        im = ax.imshow(z, origin="lower", aspect="auto", cmap="viridis", vmin=0)
        for i in range(len(speeds)):
            for j in range(len(slopes)):
                ax.text(j, i, "x" if np.isnan(z[i, j]) else f"{z[i, j]:g}", ha="center",
                        va="center", fontsize=7, color="w")
        ax.set_xticks(range(len(slopes)), [f"{s:g}" for s in slopes])
        ax.set_yticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_xlabel("slope (deg)")
        ax.set_ylabel("commanded speed (m/s)")
        ax.set_title(f"{name} reach, every phase (N s)", fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    _save(fig, path)
