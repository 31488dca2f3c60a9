"""Figures drawn with matplotlib (Agg: no display or GL needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjx_walk.policy_io import atomic_write_bytes  # noqa: E402


def _save(fig, path: str | Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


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
    from mjx_walk.model import RobotSpec

    trunk = RobotSpec().hat_length
    fig, ax = plt.subplots(figsize=(12, 3.2))
    x0 = trace.xpos[idx[0], body_ids["torso"], 0]
    for k, i in enumerate(idx):
        xp_ = trace.xpos[i]
        shift = -xp_[body_ids["torso"], 0] + x0 + 0.45 * k
        hip = xp_[body_ids["torso"]]
        pitch = trace.pitch[i]
        head = hip + trunk * np.array([np.sin(pitch), 0.0, np.cos(pitch)])
        col = plt.cm.viridis(k / max(n_frames - 1, 1))
        ax.plot([hip[0] + shift, head[0] + shift], [hip[2], head[2]], color=col, lw=3)
        for side, ls in (("l", "-"), ("r", "--")):
            pts = [hip, xp_[body_ids[f"shank_{side}"]], xp_[body_ids[f"foot_{side}"]]]
            g = trace.geom[i].reshape(2, 2, 3)[0 if side == "l" else 1]
            pts += [g[0], g[1]]
            ax.plot([p[0] + shift for p in pts], [p[2] for p in pts], ls, color=col, lw=1.5)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_title(f"gait cycle snapshots (slope {slope_deg} deg, frames offset 0.45 m)")
    ax.set_xlabel("x (m, offset per frame)")
    _save(fig, path)


def grid_heatmap(cells: list[dict], path: str | Path) -> None:
    """Heat maps over speed x slope, the worst run of each cell (all starts and seeds): runs that
    meet the acceptance bounds, speed error (%), stance knee (deg), cadence (steps/s) and cost of
    transport; a cell where any run fell says so."""
    from mjx_walk.metrics import acceptance

    speeds = sorted({c["speed_cmd"] for c in cells})
    slopes = sorted({c["slope_deg"] for c in cells})
    shape = (len(slopes), len(speeds))
    panels = {
        "runs accepted (%)": (np.full(shape, np.nan), "RdYlGn", 0, 100),
        "worst |mean speed - command| (%)": (np.full(shape, np.nan), "RdYlGn_r", 0, 30),
        "worst stance knee (deg)": (np.full(shape, np.nan), "RdYlGn_r", 0, 20),
        "worst cadence (steps/s)": (np.full(shape, np.nan), "RdYlGn_r", 1.0, 3.5),
        "worst cost of transport": (np.full(shape, np.nan), "RdYlGn_r", 0, 1.5),
    }
    fell = np.zeros(shape, dtype=bool)
    for i, sl in enumerate(slopes):
        for j, sp in enumerate(speeds):
            runs = [c for c in cells if c["slope_deg"] == sl and c["speed_cmd"] == sp]
            live = [c for c in runs if not c["fell"]]
            fell[i, j] = len(live) < len(runs)
            vals = list(panels.values())
            vals[0][0][i, j] = 100.0 * np.mean([acceptance(c) for c in runs])
            if live:
                vals[1][0][i, j] = max(100 * abs(c["mean_speed"] - sp) / sp for c in live)
                vals[2][0][i, j] = max(c["mean_stance_knee_deg"] for c in live)
                vals[3][0][i, j] = max(c.get("cadence_steps_per_s", np.nan) for c in live)
                vals[4][0][i, j] = max(c["cost_of_transport"] for c in live)
    n = len(panels)
    size = (1.5 + 0.75 * len(speeds), n * (0.8 + 0.45 * len(slopes)))
    fig, axes = plt.subplots(n, 1, figsize=size, squeeze=False)
    for ax, (title, (val, cmap, lo, hi)) in zip(axes[:, 0], panels.items(), strict=True):
        im = ax.imshow(val, origin="lower", cmap=cmap, vmin=lo, vmax=hi, aspect="auto")
        for i in range(shape[0]):
            for j in range(shape[1]):
                first = title.startswith("runs")
                txt = f"{val[i, j]:.0f}" if first else (
                    "fell" if fell[i, j] and np.isnan(val[i, j]) else f"{val[i, j]:.2g}")
                if fell[i, j] and not first:
                    txt += "*"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7)
        ax.set_xticks(range(len(speeds)), [f"{s:g}" for s in speeds])
        ax.set_yticks(range(len(slopes)), [f"{s:g}" for s in slopes])
        ax.set_ylabel("slope (deg)")
        ax.set_title(title + (" (* = a run fell)" if not title.startswith("runs") else ""),
                     fontsize=9)
        fig.colorbar(im, ax=ax)
    axes[-1, 0].set_xlabel("commanded speed (m/s)")
    _save(fig, path)
