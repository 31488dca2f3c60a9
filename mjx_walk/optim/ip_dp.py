"""Exact dynamic programming on the IP foot-placement MDP: the ground truth for the RL policy.

The MDP (``mjx_walk.ip.step``): state (omega_k, v_des), v_des constant within an episode; action
(theta_sw, push) in ``ActionBounds``; reward the paper's (or a tracking reward, below); a
non-viable step ends the episode with reward 0. Because v_des never changes, the problem splits
into one 1-D problem per commanded speed: value iteration over a fine omega grid with a fine
action grid, V interpolated linearly in omega. The transitions (omega_next, viability, step
time) do not depend on v_des and are computed once (with a target gait the action grid is a box
around each speed's target: once per speed).

Solver: modified policy iteration (a greedy sweep over all actions, then ``eval_sweeps`` cheap
sweeps with the greedy actions fixed), which converges to the same fixed point as value iteration
in far fewer full sweeps. Pure numpy.

Two rewards: the paper's (``ip.reward``: speed, swing effort, push-off work against v_des), whose
optimal steady gait is the IP's own (``ip.nominal_gait``), or the gait-tracking reward
(``ip.tracking_reward``) around a target gait per commanded speed, normally the robot policy's
own nominal step (``robot_target``), so that the learned table agrees with the controller's
analytic search at the nominal and differs from it only in how it corrects.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_walk import controller, ip, ip_policy
from mjx_walk import params as P
from mjx_walk.model import RobotSpec

IP_LEG = RobotSpec().ip_leg_length  # m: the robot's standing CoM height, the IP's leg
MASS = RobotSpec().total_mass


class DPGrid(NamedTuple):
    """Discretisation of the DP: omega grid (rad/s) and action grid sizes."""

    omega_max: float = 3.3
    n_omega: int = 331
    n_theta: int = 111
    n_push: int = 141


DEFAULT_GRID = DPGrid()
# The gait-tracking policy's actions: the step angle within the controller's analytic-search
# window around theta*, the push-off fixed at p* (``ip.TargetBox`` says why).
DEFAULT_BOX = ip.TargetBox(theta_half_width=controller.SEARCH_HALF_WIDTH, push_half_width=0.0)


class DPSolution(NamedTuple):
    """DP result; arrays over (v_des, omega) of shape (n_v, n_omega).

    vdes (m/s, (n_v,)), omega (rad/s, (n_omega,)), value V (discounted return), theta and push
    (greedy actions, rad and N s), gamma, iterations, residual (max |V - T V| at exit), and the
    action grids theta_grid (n_v, n_theta), push_grid (n_v, n_push) per commanded speed (one
    uniform grid over the bounds for every speed, or, with a target gait, a box around each
    speed's target: ``ip.TargetBox``).
    """

    vdes: np.ndarray
    omega: np.ndarray
    value: np.ndarray
    theta: np.ndarray
    push: np.ndarray
    gamma: float
    iterations: int
    residual: float
    theta_grid: np.ndarray
    push_grid: np.ndarray


def _interp_weights(x: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower index and weight of linear interpolation of ``x`` on the uniform ``grid`` (clamped)."""
    n = grid.size
    f = np.clip((x - grid[0]) / (grid[-1] - grid[0]) * (n - 1), 0.0, n - 1.0)
    i = np.minimum(np.floor(f).astype(np.int64), n - 2)
    return i, f - i


def action_grids(
    n_v: int,
    grid: DPGrid,
    bounds: ip.ActionBounds,
    target: ip.Gait | None = None,
    box: ip.TargetBox | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The DP's action grids per commanded speed: (theta (n_v, n_theta) rad, push (n_v, n_push)
    N s). Without a target the uniform grids over ``bounds``, the same for every speed; with one,
    theta* + linspace(-w, w) and p* + linspace(-w_p, w_p) of ``box`` (a single push p* where
    w_p = 0), clipped to ``bounds``."""
    if target is None:
        th = np.linspace(bounds.theta_min, bounds.theta_max, grid.n_theta)
        pu = np.linspace(0.0, bounds.push_max, grid.n_push)
        return np.tile(th, (n_v, 1)), np.tile(pu, (n_v, 1))
    box = box or DEFAULT_BOX
    th = np.asarray(target.theta_sw, float)[:, None] + np.linspace(
        -box.theta_half_width, box.theta_half_width, grid.n_theta)[None, :]
    n_p = grid.n_push if box.push_half_width > 0 else 1
    pu = np.asarray(target.push, float)[:, None] + np.linspace(
        -box.push_half_width, box.push_half_width, n_p)[None, :]
    return (np.clip(th, bounds.theta_min, bounds.theta_max),
            np.clip(pu, 0.0, bounds.push_max))


def _actions(th_g: np.ndarray, p_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every (theta, push) pair of one speed's grids, as rows (1, n_theta * n_push)."""
    return np.repeat(th_g, p_g.size)[None, :], np.tile(p_g, th_g.size)[None, :]


def solve_dp(
    vdes: np.ndarray,
    *,
    gamma: float = 0.95,
    grid: DPGrid = DEFAULT_GRID,
    g: float = ip.G,
    leg: float = IP_LEG,
    mass: float = MASS,
    params: ip.RewardParams | ip.TrackingReward = ip.DEFAULT_REWARD,
    target: ip.Gait | None = None,
    box: ip.TargetBox | None = None,
    bounds: ip.ActionBounds = ip.DEFAULT_BOUNDS,
    tol: float = 1e-7,
    max_iter: int = 200,
    eval_sweeps: int = 60,
) -> DPSolution:
    """Solve the discounted MDP for each commanded speed in ``vdes``.

    Args:
      vdes: commanded speeds (m/s), shape (n_v,).
      gamma: discount per step. grid: omega/action discretisation.
      g, leg, mass, params, bounds: the IP, the reward constants and the action bounds.
      target: None (the paper's reward, ``params`` a ``RewardParams``, actions over ``bounds``)
        or the target gait per commanded speed (fields of shape (n_v,); ``params`` a
        ``TrackingReward``; actions in ``box`` around it, default ``DEFAULT_BOX``).
      tol: stop when the greedy sweep changes V by less than this (sup norm).
      max_iter: most greedy sweeps; eval_sweeps: policy-evaluation sweeps after each.
    Returns:
      a ``DPSolution``.
    """
    vdes = np.atleast_1d(np.asarray(vdes, float))
    w = np.linspace(0.0, grid.omega_max, grid.n_omega)
    th_grids, p_grids = action_grids(vdes.size, grid, bounds, target, box)

    def transitions(iv: int):
        th, pu = _actions(th_grids[iv], p_grids[iv])
        # transitions only (the reward of each commanded speed is computed below)
        out = ip.step(w[:, None], th, pu, 0.0, g=g, leg=leg, mass=mass)
        i_lo, wt = _interp_weights(out.omega_next, w)
        return th, pu, out, i_lo, wt, out.viable.astype(float)

    # the paper's MDP: one action grid for every speed, so its transitions are computed once
    shared = transitions(0) if target is None else None
    values, thetas, pushes = [], [], []
    iters, resid = 0, 0.0
    for iv, v in enumerate(vdes):  # independent 1-D problems, one per commanded speed
        th, pu, out, i_lo, wt, alive = shared if shared is not None else transitions(iv)
        if target is None:
            r = ip.reward(out.speed, v, out.swing_distance, out.step_time, pu, params=params,
                          g=g, leg=leg, mass=mass) * alive
        else:
            r = ip.tracking_reward(out.speed, th, pu, gait_row(target, iv), params=params) * alive
        V = np.zeros(grid.n_omega)
        rows = np.arange(grid.n_omega)
        it = 0
        for it in range(max_iter):  # noqa: B007 - `it` is read after the loop
            q = r + gamma * alive * ((1 - wt) * V[i_lo] + wt * V[i_lo + 1])
            a = np.argmax(q, axis=1)
            V_new = q[rows, a]
            delta = float(np.max(np.abs(V_new - V)))
            V = V_new
            if delta < tol:
                break
            ia, wa, ra, la = i_lo[rows, a], wt[rows, a], r[rows, a], alive[rows, a]
            for _ in range(eval_sweeps):
                V = ra + gamma * la * ((1 - wa) * V[ia] + wa * V[ia + 1])
        iters, resid = max(iters, it + 1), max(resid, delta)
        values.append(V)
        thetas.append(th[0, a])
        pushes.append(pu[0, a])
    return DPSolution(vdes, w, np.array(values), np.array(thetas), np.array(pushes), gamma,
                      iters, resid, th_grids, p_grids)


def policy(
    sol: DPSolution, omega: np.ndarray, v_index: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The DP greedy policy between grid points: actions interpolated linearly in omega.

    Args:
      sol: a DP solution; omega: states (rad/s), shape (n,); v_index: index into ``sol.vdes``.
    Returns:
      ``(theta_sw, push)`` (rad, N s), shape (n,).
    """
    i, wt = _interp_weights(np.asarray(omega, float), sol.omega)
    vi = np.asarray(v_index)
    th = (1 - wt) * sol.theta[vi, i] + wt * sol.theta[vi, i + 1]
    pu = (1 - wt) * sol.push[vi, i] + wt * sol.push[vi, i + 1]
    return th, pu


def greedy_action(
    sol: DPSolution,
    omega: np.ndarray,
    v_index: np.ndarray,
    *,
    g: float = ip.G,
    leg: float = IP_LEG,
    mass: float = MASS,
    params: ip.RewardParams | ip.TrackingReward = ip.DEFAULT_REWARD,
    target: ip.Gait | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact greedy action argmax_a r + gamma V(omega') at arbitrary omega (not just grid points).

    Args:
      sol: a DP solution (same IP, reward and target as passed here).
      omega: states (rad/s), shape (n,); v_index: index into ``sol.vdes`` per state, shape (n,).
      target: the target gait of ``solve_dp`` (fields (n_v,)) or None.
    Returns:
      ``(theta_sw, push)`` (rad, N s), shape (n,).
    """
    omega = np.asarray(omega, float)[:, None]
    vi = np.asarray(v_index)
    n_p = sol.push_grid.shape[-1]
    th = np.repeat(sol.theta_grid[vi], n_p, axis=-1)  # (n, n_theta * n_push)
    pu = np.tile(sol.push_grid[vi], (1, sol.theta_grid.shape[-1]))
    v = sol.vdes[vi][:, None]
    tg = None if target is None else ip.Gait(*(np.asarray(f)[np.asarray(v_index)][:, None]
                                               for f in target))
    out = ip.step(omega, th, pu, v, params=params, target=tg, g=g, leg=leg, mass=mass)
    i_lo, wt = _interp_weights(out.omega_next, sol.omega)
    V = sol.value[np.asarray(v_index)]
    Vn = (1 - wt) * np.take_along_axis(V, i_lo, 1) + wt * np.take_along_axis(V, i_lo + 1, 1)
    q = out.reward + sol.gamma * out.viable * Vn
    a = np.argmax(q, axis=1)[:, None]
    return (np.take_along_axis(th, a, axis=1)[:, 0], np.take_along_axis(pu, a, axis=1)[:, 0])


def rollout_return(
    policy_fn,
    omega0: np.ndarray,
    vdes0: np.ndarray,
    *,
    horizon: int,
    gamma: float,
    g: float = ip.G,
    leg: float = IP_LEG,
    mass: float = MASS,
    params: ip.RewardParams | ip.TrackingReward = ip.DEFAULT_REWARD,
    target: ip.Gait | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Discounted return of a policy from start states, in the true (continuous) IP model.

    Args:
      policy_fn: ``(omega (n,), step_index) -> (theta_sw (n,), push (n,))``, rad and N s.
      omega0, vdes0: start states (rad/s, m/s), shape (n,).
      horizon: number of steps; gamma: discount.
      params, target: the reward (as ``ip.step``); target fields of shape (n,) or None.
    Returns:
      ``(returns (n,), omegas (horizon + 1, n))``; a fallen walker earns 0 from then on.
    """
    w = np.asarray(omega0, float).copy()
    v = np.asarray(vdes0, float)
    alive = np.ones_like(w, dtype=bool)
    ret = np.zeros_like(w)
    traj = [w.copy()]
    for k in range(horizon):  # host-side evaluation loop (numpy), not part of any jitted path
        th, pu = policy_fn(w, k)
        out = ip.step(w, th, pu, v, params=params, target=target, g=g, leg=leg, mass=mass)
        ret += (gamma**k) * np.where(alive, out.reward, 0.0)
        alive = alive & out.viable
        w = np.where(alive, out.omega_next, 0.0)
        traj.append(w.copy())
    return ret, np.array(traj)


def gait_row(gait: ip.Gait, i: int | np.ndarray) -> ip.Gait:
    """The gait of row(s) ``i`` of a gait whose fields are arrays over commanded speeds."""
    return ip.Gait(*(np.asarray(f)[i] for f in gait))


def robot_target(
    policy: dict, vdes: np.ndarray, slope: float = 0.0, *, g: float = ip.G, leg: float = IP_LEG,
    mass: float = MASS
) -> ip.Gait:
    """The robot policy's own nominal gait at the commands ``vdes`` (m/s) on ``slope`` (rad).

    theta* is the policy's ``step_angle`` table at the command, omega* and p* are those of
    ``controller.nominal`` (what the controller's analytic search and velocity control steer to);
    step time and speed are the exact IP's for that steady step (speed within a few per cent of
    v_des: ``nominal`` uses the small-angle swing time).

    Args:
      policy: a parameter dict (``mjx_walk.params``) with at least ``step_angle``, (NV, NS).
      vdes: commanded speeds (m/s), shape (n,); slope (rad); g, leg, mass: the IP.
    Returns:
      an ``ip.Gait`` with fields of shape (n,).
    """
    v = np.atleast_1d(np.asarray(vdes, float))
    s = np.full_like(v, float(slope))
    theta = P.table_value(np, P.features(np, v, s), np.asarray(policy["step_angle"], float))
    th, omega, _ = controller.nominal(np, {"step_angle": theta}, v, s, leg, mass)
    return ip.steady_gait(omega, th, g=g, leg=leg, mass=mass)


def table_policy(sol: DPSolution):
    """The DP greedy policy as ``(omega, v_des) -> (theta_sw, push)`` at any state (numpy): linear
    in omega (``policy``), exact on the ``sol.vdes`` rows and linear in v_des between them."""

    def fn(omega: np.ndarray, v_des: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(omega, float)
        v = np.broadcast_to(np.asarray(v_des, float), w.shape)
        f = np.interp(v, sol.vdes, np.arange(sol.vdes.size))
        i0 = np.clip(np.floor(f).astype(int), 0, max(sol.vdes.size - 2, 0))
        i1 = np.minimum(i0 + 1, sol.vdes.size - 1)
        a = (f - i0).ravel()
        t0, p0 = policy(sol, w.ravel(), i0.ravel())
        t1, p1 = policy(sol, w.ravel(), i1.ravel())
        return ((1 - a) * t0 + a * t1).reshape(w.shape), ((1 - a) * p0 + a * p1).reshape(w.shape)

    return fn


def robot_gain(policy: dict, vdes: np.ndarray) -> np.ndarray:
    """The robot policy's foot-placement gain ``fp_gain`` at the speeds ``vdes`` (m/s), (n,):
    the fraction of the IP policy's correction to theta* that its controller applies."""
    v = np.atleast_1d(np.asarray(vdes, float))
    gain = np.asarray(policy["fp_gain"], float)
    return np.array([P.sched_value(np, P.speed_weights(np, x), gain) for x in v])


def robot_tables(
    policy_fn, robot_policy: dict, *, blend: bool = True, slope: float = 0.0,
    g: float = ip.G, leg: float = IP_LEG, mass: float = MASS
) -> tuple[np.ndarray, np.ndarray]:
    """An IP policy as the controller's foot-placement tables for ``robot_policy`` on one slope.

    ``policy_fn`` (``(omega, v_des) -> (theta_sw, push)``, e.g. ``table_policy`` of a DP around
    ``robot_target(robot_policy, ..., slope)``) is tabulated on the controller's grid; with
    ``blend`` each row applies the policy's ``fp_gain`` of its correction to the target gait on
    ``slope`` (rad; ``ip_policy.blend``), as the controller's analytic search is applied: the IP
    model lacks the stance ankle's velocity control, which on the robot does the rest of the
    correction. ``g``, ``leg``, ``mass``: the IP (the robot's, :attr:`RobotSpec.ip_leg_length`).

    Returns:
      ``(theta_table, push_table)``, shape ``params.IP_TABLE_SHAPE_V2`` (rad, N s): one slope's
      slice of a policy's tables (``robot_tables_by_slope`` builds all of them).
    """
    th, pu = ip_policy.tabulate(policy_fn)
    if not blend:
        return th, pu
    v = ip_policy.IP_TABLE_VDES
    target = robot_target(robot_policy, v, slope, g=g, leg=leg, mass=mass)
    return ip_policy.blend(th, pu, target, robot_gain(robot_policy, v))


def robot_tables_by_slope(
    policy_fns, robot_policy: dict, *, blend: bool = True, **ip_kw
) -> tuple[np.ndarray, np.ndarray]:
    """A policy's foot-placement tables with their slope axis: ``robot_tables`` of
    ``policy_fns[j]`` (e.g. the DP around ``robot_target`` on that slope) on each slope knot
    ``params.SLOPE_KNOTS_DEG[j]``.

    Args:
      policy_fns: ``params.NS`` callables ``(omega, v_des) -> (theta_sw, push)``, one per knot.
      robot_policy: the robot's parameter dict (``step_angle``, ``fp_gain``).
    Returns:
      ``(theta_table, push_table)``, shape ``params.IP_TABLE_SHAPE`` (rad, N s).
    """
    pairs = [robot_tables(fn, robot_policy, blend=blend, slope=float(np.deg2rad(s)), **ip_kw)
             for fn, s in zip(policy_fns, P.SLOPE_KNOTS_DEG, strict=True)]
    return P.ip_tables_by_slope([q[0] for q in pairs]), P.ip_tables_by_slope([q[1] for q in pairs])
