"""Figures of the IP foot-placement policy (matplotlib, Agg backend): policy, value, recovery."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjx_walk import ip  # noqa: E402

PolicyFn = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


def _save(fig: Any, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)


def plot_policy(path: str | Path, rl_policy: PolicyFn, dp_policy: PolicyFn,
                vdes: tuple[float, ...] = (0.4, 0.8, 1.2, 1.6, 2.0),
                omega: np.ndarray | None = None) -> None:
    """theta_sw (rad) and push (N s) against omega (rad/s) for several v_des, RL solid, DP dashed.

    Args:
      path: PNG file. rl_policy, dp_policy: ``(omega, v_des) -> (theta_sw, push)`` on arrays.
      vdes: commanded speeds (m/s) to draw; omega: the abscissa (default 0..3 rad/s, 151 points).
    """
    w = np.linspace(0.0, 3.0, 151) if omega is None else np.asarray(omega, float)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for i, v in enumerate(vdes):
        c = f"C{i}"
        for fn, ls, lab in ((rl_policy, "-", "RL"), (dp_policy, "--", "DP")):
            th, pu = fn(w, np.full_like(w, v))
            ax[0].plot(w, th, ls, color=c, label=f"{lab} v_des={v:.1f}")
            ax[1].plot(w, pu, ls, color=c)
    ax[0].set(xlabel="omega_k (rad/s)", ylabel="theta_sw (rad)", title="step angle")
    ax[1].set(xlabel="omega_k (rad/s)", ylabel="push-off p (N s)", title="push-off impulse")
    ax[0].legend(fontsize=7, ncol=2)
    _save(fig, Path(path))


def plot_value(path: str | Path, omega: np.ndarray, vdes: np.ndarray, value: np.ndarray) -> None:
    """The DP value function V(omega, v_des) as curves over omega, one per v_des.

    Args: omega (n_omega,) rad/s; vdes (n_v,) m/s; value (n_v, n_omega) discounted return.
    """
    fig, ax = plt.subplots(figsize=(6, 4))
    for i, v in enumerate(vdes):
        ax.plot(omega, value[i], color=plt.cm.viridis(i / max(len(vdes) - 1, 1)),
                label=f"{v:.1f} m/s")
    ax.set(xlabel="omega_k (rad/s)", ylabel="V (discounted return)", title="DP value function")
    ax.legend(fontsize=7, ncol=2)
    _save(fig, Path(path))


def plot_recovery(path: str | Path, policies: dict[str, PolicyFn], v_des: float,
                  omega0: float, *, steps: int = 10, ip_kw: dict | None = None,
                  params: ip.RewardParams = ip.DEFAULT_REWARD) -> None:
    """Recovery of the IP after a disturbance: omega_k and step speed over steps, per policy.

    Args:
      path: PNG file. policies: name -> policy. v_des (m/s); omega0: disturbed start (rad/s).
      steps: number of steps; ip_kw: ``g``, ``leg``, ``mass`` of the IP; params: reward.
    """
    ip_kw = ip_kw or {}
    gait = ip.nominal_gait(v_des, params=params, **ip_kw)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, fn in policies.items():
        w = np.array([omega0])
        ws, vs = [omega0], []
        for _ in range(steps):
            th, pu = fn(w, np.array([v_des]))
            o = ip.step(w, th, pu, v_des, params=params, **ip_kw)
            w = np.where(o.viable, o.omega_next, 0.0)
            ws.append(float(w[0]))
            vs.append(float(o.speed[0]) if bool(o.viable[0]) else np.nan)
        ax[0].plot(ws, "o-", label=name)
        ax[1].plot(np.arange(1, steps + 1), vs, "o-", label=name)
    ax[0].axhline(float(gait.omega), color="k", ls=":", label="omega*")
    ax[1].axhline(v_des, color="k", ls=":", label="v_des")
    ax[0].set(xlabel="step k", ylabel="omega_k (rad/s)",
              title=f"recovery from omega_0={omega0:.2f}")
    ax[1].set(xlabel="step k", ylabel="step speed (m/s)")
    ax[0].legend(fontsize=8)
    _save(fig, Path(path))


def write_all(out_dir: str | Path, *, sol_omega: np.ndarray, sol_vdes: np.ndarray,
              sol_value: np.ndarray, rl_policy: PolicyFn, dp_policy: PolicyFn,
              cfg: dict) -> list[Path]:
    """Write policy.png, value.png and recovery.png into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    params = ip.RewardParams(**cfg["reward"])
    v = 1.2
    w_star = float(ip.nominal_gait(v, params=params, **cfg["ip"]).omega)
    paths = [out / "ip_policy.png", out / "ip_value.png", out / "ip_recovery.png"]
    plot_policy(paths[0], rl_policy, dp_policy)
    plot_value(paths[1], sol_omega, sol_vdes, sol_value)
    plot_recovery(paths[2], {"RL": rl_policy, "DP": dp_policy}, v, 1.6 * w_star,
                  ip_kw=cfg["ip"], params=params)
    return paths
