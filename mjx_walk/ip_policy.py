"""Foot-placement policy tables: the IP policy (omega_k, v_des) -> (theta_sw, push) as data.

The full walking controller does not run a neural network for foot placement: it reads two tables
over a FIXED grid (``IP_TABLE_VDES`` x ``IP_TABLE_OMEGA``) by bilinear interpolation. Any policy
(dynamic-programming optimum, PPO inference function, the analytic one-step policy below) becomes
such a pair of tables through ``tabulate``. A policy file holds one such pair per slope knot
(``params.IP_TABLE_SHAPE``, v_des x slope knots x omega); ``params.at_command`` blends them to
the command's slope, so the controller reads one (v_des, omega) pair. ``read_tables`` builds the
policy's tables from ``ip_tables.npz`` files of ``train-ip`` runs. Namespace-generic (numpy or
jax.numpy, jit-safe); no JAX import at module import time.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjx_walk import ip
from mjx_walk import params as P
from mjx_walk.arrays import namespace
from mjx_walk.model import RobotSpec

IP_LEG = RobotSpec().ip_leg_length  # m: the robot's standing CoM height, the IP's leg

IP_TABLE_VDES = np.linspace(0.2, 2.0, 10)  # commanded speed (m/s), table axis 0
IP_TABLE_OMEGA = np.linspace(0.0, 3.0, 32)  # mid-stance stance-leg angular speed (rad/s), axis 1

PolicyFn = Callable[[Any, Any], tuple[Any, Any]]


def interp2(table: Any, x: Any, y: Any, x_range: tuple[float, float], y_range: tuple[float, float]):
    """Bilinear interpolation on a uniform grid, clamped to the grid's edges.

    Args:
      table: values, shape (nx, ny), on ``linspace(*x_range, nx)`` x ``linspace(*y_range, ny)``.
      x, y: query points, broadcastable arrays (x along axis 0, y along axis 1).
      x_range, y_range: (first, last) grid values (Python floats: static under jit).
    Returns:
      interpolated values, broadcast shape of ``x`` and ``y``.
    """
    xp = namespace(table, x, y)
    table = xp.asarray(table)
    nx, ny = table.shape

    def locate(q: Any, lo: float, hi: float, n: int) -> tuple[Any, Any]:
        f = xp.clip((xp.asarray(q) - lo) / (hi - lo) * (n - 1), 0.0, n - 1.0)
        i = xp.clip(xp.floor(f), 0, n - 2).astype(np.int32)
        return i, f - i

    i, wx = locate(x, *x_range, nx)
    j, wy = locate(y, *y_range, ny)
    i, j, wx, wy = xp.broadcast_arrays(i, j, wx, wy)
    return (
        (1 - wx) * (1 - wy) * table[i, j]
        + wx * (1 - wy) * table[i + 1, j]
        + (1 - wx) * wy * table[i, j + 1]
        + wx * wy * table[i + 1, j + 1]
    )


def evaluate(theta_table: Any, push_table: Any, omega: Any, v_des: Any) -> tuple[Any, Any]:
    """Foot-placement actions from the tables, bilinear in (v_des, omega), clamped to the grid.

    Args:
      theta_table, push_table: shape (10, 32) over ``IP_TABLE_VDES`` x ``IP_TABLE_OMEGA``
        (rad and N s): a policy's tables at one slope (``params.at_command``).
      omega: mid-stance angular speed (rad/s); v_des: commanded speed (m/s); broadcastable.
    Returns:
      ``(theta_sw, push)`` (rad, N s), broadcast shape of ``omega`` and ``v_des``.
    """
    vr = (float(IP_TABLE_VDES[0]), float(IP_TABLE_VDES[-1]))
    wr = (float(IP_TABLE_OMEGA[0]), float(IP_TABLE_OMEGA[-1]))
    return (
        interp2(theta_table, v_des, omega, vr, wr),
        interp2(push_table, v_des, omega, vr, wr),
    )


def tabulate(
    policy_fn: PolicyFn,
    vdes_grid: np.ndarray = IP_TABLE_VDES,
    omega_grid: np.ndarray = IP_TABLE_OMEGA,
) -> tuple[np.ndarray, np.ndarray]:
    """Fill the tables from any policy.

    Args:
      policy_fn: ``(omega, v_des) -> (theta_sw, push)`` on arrays of shape (n_v, n_omega)
        (rad/s, m/s -> rad, N s); numpy or jax outputs.
      vdes_grid, omega_grid: the table axes (default: the fixed controller grid).
    Returns:
      ``(theta_table, push_table)``, float64 numpy arrays of shape (n_v, n_omega).
    """
    v, w = np.meshgrid(np.asarray(vdes_grid, float), np.asarray(omega_grid, float), indexing="ij")
    theta, push = policy_fn(w, v)
    shape = v.shape
    return (
        np.broadcast_to(np.asarray(theta, dtype=float), shape).copy(),
        np.broadcast_to(np.asarray(push, dtype=float), shape).copy(),
    )


def analytic_tables(
    *,
    g: float = ip.G,
    leg: float = IP_LEG,
    mass: float = RobotSpec().total_mass,
    params: ip.RewardParams = ip.DEFAULT_REWARD,
    bounds: ip.ActionBounds = ip.DEFAULT_BOUNDS,
    n_theta: int = 111,
    n_push: int = 141,
    vdes_grid: np.ndarray = IP_TABLE_VDES,
    omega_grid: np.ndarray = IP_TABLE_OMEGA,
    gait: ip.Gait | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The analytic one-step IP policy as tables (numpy).

    For each (v_des, omega): the target is the nominal omega* of v_des (``ip.nominal_gait``, or
    ``gait``, a target gait with fields of shape (len(vdes_grid),)). For
    every step angle on a grid of ``n_theta`` the push that lands exactly on omega* follows in
    closed form from the collision law, p = m l (omega^+ - omega^- cos 2theta) / sin 2theta with
    omega^+ = sqrt(omega*^2 + (2g/l)(1 - cos theta)); among the angles whose push lies in bounds and
    whose step is viable, take the one closest to the nominal theta* (keep the nominal step, adjust
    the push). Where omega* is out of reach in one step, take the viable (theta, p) of a
    ``n_theta`` x ``n_push`` grid whose omega_next is closest to omega*; where nothing is viable
    (the walker falls whatever it does), the nominal step and push.

    Returns:
      ``(theta_table, push_table)`` of shape (len(vdes_grid), len(omega_grid)), rad and N s.
    """
    if gait is None:
        gait = ip.nominal_gait(np.asarray(vdes_grid, float), g=g, leg=leg, mass=mass,
                               params=params, bounds=bounds)
    v_star = gait.omega[:, None, None]  # (n_v, 1, 1)
    th_star = gait.theta_sw[:, None, None]
    w = np.asarray(omega_grid, float)[None, :, None]  # (1, n_w, 1)
    th = np.linspace(bounds.theta_min, bounds.theta_max, n_theta)[None, None, :]

    drop = (2.0 * g / leg) * (1.0 - np.cos(th))
    w_minus = np.sqrt(w**2 + drop)
    w_plus = np.sqrt(v_star**2 + drop)
    p_exact = mass * leg * (w_plus - w_minus * np.cos(2 * th)) / np.sin(2 * th)
    w_next, ok = ip.step_map(w, th, p_exact, g=g, leg=leg, mass=mass)
    ok = ok & (p_exact <= bounds.push_max)
    dist = np.where(ok, np.abs(th - th_star), np.inf)
    k = np.argmin(dist, axis=-1)
    reach = np.isfinite(np.take_along_axis(dist, k[..., None], -1)[..., 0])
    th_b = np.broadcast_to(th, dist.shape)
    theta_reach = np.take_along_axis(th_b, k[..., None], -1)[..., 0]
    push_reach = np.take_along_axis(np.broadcast_to(p_exact, dist.shape), k[..., None], -1)[..., 0]

    # Fallback: full action grid, closest viable omega_next.
    tg, pg = np.meshgrid(th[0, 0], np.linspace(0.0, bounds.push_max, n_push), indexing="ij")
    tg, pg = tg.ravel()[None, None, :], pg.ravel()[None, None, :]
    wn, okg = ip.step_map(w, tg, pg, g=g, leg=leg, mass=mass)
    err = np.where(okg, np.abs(wn - v_star), np.inf)
    kk = np.argmin(err, axis=-1)
    any_ok = np.isfinite(np.take_along_axis(err, kk[..., None], -1)[..., 0])
    theta_fb = np.where(any_ok, tg[0, 0][kk], gait.theta_sw[:, None])
    push_fb = np.where(any_ok, pg[0, 0][kk], gait.push[:, None])
    return np.where(reach, theta_reach, theta_fb), np.where(reach, push_reach, push_fb)


def blend(theta_table: np.ndarray, push_table: np.ndarray, target: ip.Gait,
          gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tables that apply a fraction ``gain`` of a policy's correction to a target gait, per row:
    theta* + gain (theta - theta*), p* + gain (p - p*). Gain 1 is the policy itself, 0 the target
    gait whatever omega; the controller's analytic search is applied the same way (``fp_gain``).

    Args:
      theta_table, push_table: (n_v, n_omega) over ``IP_TABLE_VDES`` x ``IP_TABLE_OMEGA``.
      target: the target gait at the table's speeds (fields (n_v,)); gain: (n_v,).
    Returns:
      ``(theta_table, push_table)``, same shapes (rad, N s).
    """
    k = np.asarray(gain, float)[:, None]
    th_s = np.asarray(target.theta_sw, float)[:, None]
    p_s = np.asarray(target.push, float)[:, None]
    return th_s + k * (np.asarray(theta_table) - th_s), p_s + k * (np.asarray(push_table) - p_s)


def read_tables(paths: list[str | Path]) -> tuple[np.ndarray, np.ndarray]:
    """A policy's foot-placement tables (``params.IP_TABLE_SHAPE``, v_des x slope knots x omega;
    rad, N s) from ``ip_tables.npz`` files (keys ``theta_table``, ``push_table``).

    One file: its tables as they are if they have the slope axis, else its (v_des, omega) pair
    on every slope knot. ``params.NS`` files: one (v_des, omega) pair per slope knot, in
    ``params.SLOPE_KNOTS_DEG`` order; a file that records the slope of its target gait
    (``slope_deg``, written by ``train-ip`` with a ``target_gait``) must sit at that knot.

    Raises:
      ValueError: unreadable file, missing key, wrong count, shape or slope, non-finite values.
    """
    pairs = []
    for path in paths:
        try:
            with np.load(path, allow_pickle=False) as z:
                th, pu = np.asarray(z["theta_table"], float), np.asarray(z["push_table"], float)
                slope = float(z["slope_deg"]) if "slope_deg" in z.files else None
        except (OSError, KeyError, ValueError) as e:
            raise ValueError(f"{path}: {e}") from None
        if not (np.isfinite(th).all() and np.isfinite(pu).all()):
            raise ValueError(f"{path}: non-finite values")
        pairs.append((path, th, pu, slope))
    if len(pairs) == 1 and pairs[0][1].shape == pairs[0][2].shape == P.IP_TABLE_SHAPE:
        return pairs[0][1], pairs[0][2]
    if len(pairs) == 1:
        pairs = pairs * P.NS
    elif len(pairs) != P.NS:
        raise ValueError(f"give 1 file or {P.NS} (one per slope knot {P.SLOPE_KNOTS_DEG} deg), "
                         f"got {len(pairs)}")
    else:
        for (path, _, _, slope), knot in zip(pairs, P.SLOPE_KNOTS_DEG, strict=True):
            if slope is not None and not np.isclose(slope, knot):
                raise ValueError(f"{path}: tables for slope {slope:g} deg at the {knot:g} deg knot")
    for path, th, pu, _ in pairs:
        if th.shape != P.IP_TABLE_SHAPE_V2 or pu.shape != P.IP_TABLE_SHAPE_V2:
            raise ValueError(f"{path}: tables of shape {th.shape}, {pu.shape}; expected "
                             f"{P.IP_TABLE_SHAPE_V2} per slope knot or {P.IP_TABLE_SHAPE}")
    return (P.ip_tables_by_slope([q[1] for q in pairs]),
            P.ip_tables_by_slope([q[2] for q in pairs]))
