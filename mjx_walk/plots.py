"""Figures drawn with matplotlib (Agg: no display or GL needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjx_walk import metrics  # noqa: E402
from mjx_walk.policy_io import atomic_write_bytes  # noqa: E402


def _save(fig, path: str | Path) -> None:
    import io

    from PIL import Image

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    # the figures are opaque: RGB and PNG's optimised deflate, the same pixels in ~12 % less
    out = io.BytesIO()
    Image.open(io.BytesIO(buf.getvalue())).convert("RGB").save(out, format="PNG", optimize=True)
    atomic_write_bytes(path, out.getvalue())


def speed_and_footholds(trace, result: dict, path: str | Path) -> None:
    """The paper's two result figures: CoM speed vs time with the command, and foot placements
    (touchdown position vs time), with the push interval shaded."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.plot(trace.t, trace.v_fw, lw=1, label="CoM forward speed")
    a1.axhline(result["speed_cmd"], color="k", ls="--", lw=1, label="command")
    if result.get("step_speeds"):
        a1.step(result["touchdown_times_s"], result["step_speeds"], where="pre", color="C3",
                lw=1.2, label="step speed")
    push = result.get("push")
    for ax in (a1, a2):
        if push:
            ax.axvspan(push["start_s"], push["start_s"] + push["duration_s"], color="orange",
                       alpha=0.3, label="push" if ax is a1 else None)
    a1.set_ylabel("speed (m/s)")
    a1.legend(loc="best", fontsize=8)
    a1.set_title(f"{result['controller']} controller, {result['speed_cmd']} m/s, "
                 f"slope {result['slope_deg']} deg")
    a2.plot(result.get("touchdown_times_s", []), result.get("footholds_x", []), "o-", ms=4)
    a2.set_xlabel("time (s)")
    a2.set_ylabel("foothold x (m)")
    _save(fig, path)


def stick_points(xpos: np.ndarray, geom: np.ndarray, pitch: float, body_ids: dict) -> dict:
    """3-D points (m, world frame) of the stick figure at one instant, from one row of the CPU
    runner's trace: ``xpos`` (nbody, 3) body origins, ``geom`` (4, 3) heel/toe sphere centres
    ([leg][heel, toe] flattened), ``pitch`` (rad) of the torso. Returns ``trunk`` (2, 3) hip to
    the top of the trunk, ``head`` (3,) the head centre, ``leg_l`` and ``leg_r`` (5, 3) hip, knee,
    ankle, heel, toe."""
    from mjx_walk.model import RobotSpec

    trunk = RobotSpec().hat_length
    hip = xpos[body_ids["torso"]]
    up = np.array([np.sin(pitch), 0.0, np.cos(pitch)])
    g = np.asarray(geom).reshape(2, 2, 3)
    out = {"trunk": np.stack([hip, hip + trunk * up]), "head": hip + (trunk + 0.12) * up}
    for k, side in enumerate("lr"):
        out[f"leg_{side}"] = np.stack([hip, xpos[body_ids[f"shank_{side}"]],
                                       xpos[body_ids[f"foot_{side}"]], g[k, 0], g[k, 1]])
    return out


def snapshots(trace, body_ids: dict, path: str | Path, n_frames: int = 10,
              slope_deg: float = 0.0) -> None:
    """A stick-figure strip of one gait cycle (the last two touchdowns of the trace), drawn from
    body positions: torso, thighs, shanks, feet; consecutive frames offset along x."""
    t = trace.t
    change = np.nonzero(np.diff(trace.stance) != 0)[0]
    if len(change) >= 3:
        i0, i1 = change[-3], change[-1]
    else:
        i0, i1 = 0, len(t) - 1
    idx = np.linspace(i0, i1, n_frames).astype(int)
    fig, ax = plt.subplots(figsize=(12, 3.2))
    x0 = trace.xpos[idx[0], body_ids["torso"], 0]
    for k, i in enumerate(idx):
        fig_pts = stick_points(trace.xpos[i], trace.geom[i], trace.pitch[i], body_ids)
        shift = -trace.xpos[i, body_ids["torso"], 0] + x0 + 0.45 * k
        col = plt.cm.viridis(k / max(n_frames - 1, 1))
        tr = fig_pts["trunk"]
        ax.plot(tr[:, 0] + shift, tr[:, 2], color=col, lw=3)
        for side, ls in (("l", "-"), ("r", "--")):
            pts = fig_pts[f"leg_{side}"]
            ax.plot(pts[:, 0] + shift, pts[:, 2], ls, color=col, lw=1.5)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_title(f"gait cycle snapshots (slope {slope_deg} deg, frames offset 0.45 m)")
    ax.set_xlabel("x (m, offset per frame)")
    _save(fig, path)


PANELS = {  # name: (per-run value, colour map, range); the worst live run of each cell
    "runs accepted (%)": (None, "RdYlGn", 0, 100),
    "worst |mean speed - command| (%)": (
        lambda c: 100 * metrics.speed_error(np, c["mean_speed"], c["speed_cmd"]), "RdYlGn_r", 0,
        30),
    "worst stance knee (deg)": (lambda c: c["mean_stance_knee_deg"], "RdYlGn_r", 0, 20),
    "worst cadence (steps/s)": (lambda c: c.get("cadence_steps_per_s", np.nan), "RdYlGn_r",
                                1.0, 3.5),
    "worst cost of transport": (lambda c: c["cost_of_transport"], "RdYlGn_r", 0, 1.5),
}


def grid_heatmap(cells: list[dict], path: str | Path) -> None:
    """Heat maps over speed x slope, the worst run of each cell (all starts and seeds): runs that
    meet the acceptance bounds, speed error (%), stance knee (deg), cadence (steps/s) and cost of
    transport; a cell where any run fell says so (*)."""
    speeds, slopes, vals, fell = grid_values(cells, tuple(PANELS))
    n = len(PANELS)
    size = (1.5 + 0.75 * len(speeds), n * (0.8 + 0.45 * len(slopes)))
    fig, axes = plt.subplots(n, 1, figsize=size, squeeze=False, layout="constrained")
    for ax, (title, (_, cmap, lo, hi)) in zip(axes[:, 0], PANELS.items(), strict=True):
        val = vals[title]
        first = title.startswith("runs")
        im = ax.imshow(val, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        for i in range(val.shape[0]):
            for j in range(val.shape[1]):
                txt = f"{val[i, j]:.0f}" if first else (
                    "fell" if fell[i, j] and np.isnan(val[i, j]) else f"{val[i, j]:.2g}")
                if fell[i, j] and not first:
                    txt += "*"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(speeds)), [f"{s:g}" for s in speeds])
        ax.set_yticks(range(len(slopes)), [f"{s:g}" for s in slopes])
        ax.set_ylabel("slope (deg)")
        ax.set_title(title + ("" if first else " (* = a run fell)"), fontsize=9)
        fig.colorbar(im, ax=ax)
    axes[-1, 0].set_xlabel("commanded speed (m/s)")
    _save(fig, path)


def grid_values(cells: list[dict], names: tuple[str, ...] = tuple(PANELS)[:2]
                ) -> tuple[list, list, dict[str, np.ndarray], np.ndarray]:
    """Per speed x slope cell over all its runs (starts, seeds), for each panel in ``names``
    (:data:`PANELS`): ``runs accepted (%)``, or the worst value over the runs that did not fall
    (NaN where all fell). Returns (speeds, slopes, {name: (n_slopes, n_speeds)}, fell), ``fell``
    true where any run of the cell fell."""
    from mjx_walk.metrics import acceptance

    speeds = sorted({c["speed_cmd"] for c in cells})
    slopes = sorted({c["slope_deg"] for c in cells})
    shape = (len(slopes), len(speeds))
    vals = {k: np.full(shape, np.nan) for k in names}
    fell = np.zeros(shape, dtype=bool)
    for i, sl in enumerate(slopes):
        for j, sp in enumerate(speeds):
            runs = [c for c in cells if c["slope_deg"] == sl and c["speed_cmd"] == sp]
            live = [c for c in runs if not c["fell"]]
            fell[i, j] = len(live) < len(runs)
            for k in names:
                fn = PANELS[k][0]
                if fn is None:
                    vals[k][i, j] = 100.0 * np.mean([acceptance(c) for c in runs])
                elif live:
                    vals[k][i, j] = max(fn(c) for c in live)
    return speeds, slopes, vals, fell


def grid_compare(cells_a: list[dict], cells_b: list[dict], labels: tuple[str, str],
                 path: str | Path) -> None:
    """Two policies' grids side by side: rows accepted runs (%) and worst speed error (%), columns
    policy A, policy B and B - A (green where B is better). Both grids must have the same speeds
    and slopes."""
    sa, la, va, fa = grid_values(cells_a)
    sb, lb, vb, fb = grid_values(cells_b)
    if (sa, la) != (sb, lb):
        raise ValueError(f"the grids differ: speeds {sa} vs {sb}, slopes {la} vs {lb}")
    styles = {"runs accepted (%)": ("RdYlGn", 0, 100, "RdYlGn", 100),
              "worst |mean speed - command| (%)": ("RdYlGn_r", 0, 30, "RdYlGn_r", 30)}
    n_acc = [sum(_accepted(c)) for c in (cells_a, cells_b)]
    fig, axes = plt.subplots(2, 3, figsize=(3 * (1.6 + 0.55 * len(sa)), 2 * (1.4 + 0.42 * len(la))),
                             squeeze=False, layout="constrained")
    for r, (name, (cmap, lo, hi, dcmap, dlim)) in enumerate(styles.items()):
        title_a = f"A: {labels[0]} ({n_acc[0]}/{len(cells_a)} accepted)"
        title_b = f"B: {labels[1]} ({n_acc[1]}/{len(cells_b)} accepted)"
        cols = ((va[name], fa, title_a, cmap, lo, hi), (vb[name], fb, title_b, cmap, lo, hi),
                (vb[name] - va[name], fa | fb, "B - A", dcmap, -dlim, dlim))
        for c, (val, fell, title, cm, vlo, vhi) in enumerate(cols):
            ax = axes[r, c]
            im = ax.imshow(val, origin="lower", cmap=cm, vmin=vlo, vmax=vhi, aspect="auto")
            for i in range(val.shape[0]):
                for j in range(val.shape[1]):
                    v = val[i, j]
                    if np.isnan(v):
                        txt = "-" if c == 2 else "fell"
                    else:
                        txt = f"{round(v):+d}" if c == 2 and round(v) else f"{round(v):d}"
                    if fell[i, j] and r == 1:
                        txt += "*"
                    ax.text(j, i, txt, ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(sa)), [f"{s:g}" for s in sa], fontsize=7)
            ax.set_yticks(range(len(la)), [f"{s:g}" for s in la], fontsize=7)
            ax.set_title(f"{title}\n{name}" if r == 0 else name, fontsize=8)
            if c == 0:
                ax.set_ylabel("slope (deg)")
            if r == 1:
                ax.set_xlabel("commanded speed (m/s)")
            fig.colorbar(im, ax=ax)
    fig.suptitle("two policies on one grid (worst run per cell; * = a run fell)", fontsize=9)
    _save(fig, path)


def _accepted(cells: list[dict]) -> list[bool]:
    from mjx_walk.metrics import acceptance

    return [bool(acceptance(c)) for c in cells]


BENCH_LABELS = {"mjx_walk_closed_loop": "closed loop (descriptive controller, MJX)",
                "mjx_physics_only": "MJX physics alone (recorded walking states)",
                "mujoco_rollout": "mujoco.rollout, open loop, all host threads",
                "brax_walker2d": "Brax walker2d (MJX, random actions)"}


def bench_curves(records: list[dict], path: str | Path, title: str = "") -> None:
    """Physics steps/s against batch size, one line per kind of ``mjx-walk bench`` row (the
    closed loop, physics alone, the peers), from one run's records; rows of a lever or a
    terrain are left out (they are one batch each)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, label in BENCH_LABELS.items():
        rows = sorted((r for r in records if r.get("name") == name and "lever" not in r
                       and "terrain" not in r and "solver" not in r),
                      key=lambda r: r["batch"])
        if rows:
            ax.plot([r["batch"] for r in rows], [r["physics_steps_per_s"] for r in rows],
                    "o-", label=label)
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("batch (environments)")
    ax.set_ylabel("physics steps / s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    _save(fig, path)
