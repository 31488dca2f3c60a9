"""Exact dynamic programming on the IP foot-placement MDP: the ground truth for the RL policy.

The MDP (``mjx_walk.ip.step``): state (omega_k, v_des), v_des constant within an episode; action
(theta_sw, push) in ``ActionBounds``; reward the paper's; a non-viable step ends the episode with
reward 0. Because v_des never changes, the problem splits into one 1-D problem per commanded speed:
value iteration over a fine omega grid with a fine action grid, V interpolated linearly in omega.
The transitions (omega_next, viability, step time) do not depend on v_des and are computed once.

Solver: modified policy iteration (a greedy sweep over all actions, then ``eval_sweeps`` cheap
sweeps with the greedy actions fixed), which converges to the same fixed point as value iteration
in far fewer full sweeps. Pure numpy.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjx_walk import ip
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


class DPSolution(NamedTuple):
    """DP result; arrays over (v_des, omega) of shape (n_v, n_omega).

    vdes (m/s, (n_v,)), omega (rad/s, (n_omega,)), value V (discounted return), theta and push
    (greedy actions, rad and N s), gamma, iterations, residual (max |V - T V| at exit), and the
    action grids theta_grid (n_theta,), push_grid (n_push,).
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


def solve_dp(
    vdes: np.ndarray,
    *,
    gamma: float = 0.95,
    grid: DPGrid = DEFAULT_GRID,
    g: float = ip.G,
    leg: float = IP_LEG,
    mass: float = MASS,
    params: ip.RewardParams = ip.DEFAULT_REWARD,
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
      tol: stop when the greedy sweep changes V by less than this (sup norm).
      max_iter: most greedy sweeps; eval_sweeps: policy-evaluation sweeps after each.
    Returns:
      a ``DPSolution``.
    """
    vdes = np.atleast_1d(np.asarray(vdes, float))
    w = np.linspace(0.0, grid.omega_max, grid.n_omega)
    th_g = np.linspace(bounds.theta_min, bounds.theta_max, grid.n_theta)
    p_g = np.linspace(0.0, bounds.push_max, grid.n_push)
    th = np.repeat(th_g, grid.n_push)[None, :]
    pu = np.tile(p_g, grid.n_theta)[None, :]
    out = ip.step(w[:, None], th, pu, 0.0, params=params, g=g, leg=leg, mass=mass)
    i_lo, wt = _interp_weights(out.omega_next, w)
    alive = out.viable.astype(float)

    values, thetas, pushes = [], [], []
    iters, resid = 0, 0.0
    for v in vdes:  # independent 1-D problems, one per commanded speed
        r = ip.reward(out.speed, v, out.swing_distance, out.step_time, pu, params=params, g=g,
                      leg=leg, mass=mass) * alive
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
                      iters, resid, th_g, p_g)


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
    params: ip.RewardParams = ip.DEFAULT_REWARD,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact greedy action argmax_a r + gamma V(omega') at arbitrary omega (not just grid points).

    Args:
      sol: a DP solution (same IP and reward as passed here).
      omega: states (rad/s), shape (n,); v_index: index into ``sol.vdes`` per state, shape (n,).
    Returns:
      ``(theta_sw, push)`` (rad, N s), shape (n,).
    """
    omega = np.asarray(omega, float)[:, None]
    th = np.repeat(sol.theta_grid, sol.push_grid.size)[None, :]
    pu = np.tile(sol.push_grid, sol.theta_grid.size)[None, :]
    v = sol.vdes[np.asarray(v_index)][:, None]
    out = ip.step(omega, th, pu, v, params=params, g=g, leg=leg, mass=mass)
    i_lo, wt = _interp_weights(out.omega_next, sol.omega)
    V = sol.value[np.asarray(v_index)]
    Vn = (1 - wt) * np.take_along_axis(V, i_lo, 1) + wt * np.take_along_axis(V, i_lo + 1, 1)
    q = out.reward + sol.gamma * out.viable * Vn
    a = np.argmax(q, axis=1)
    return th[0, a], pu[0, a]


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
    params: ip.RewardParams = ip.DEFAULT_REWARD,
) -> tuple[np.ndarray, np.ndarray]:
    """Discounted return of a policy from start states, in the true (continuous) IP model.

    Args:
      policy_fn: ``(omega (n,), step_index) -> (theta_sw (n,), push (n,))``, rad and N s.
      omega0, vdes0: start states (rad/s, m/s), shape (n,).
      horizon: number of steps; gamma: discount.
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
        out = ip.step(w, th, pu, v, params=params, g=g, leg=leg, mass=mass)
        ret += (gamma**k) * np.where(alive, out.reward, 0.0)
        alive = alive & out.viable
        w = np.where(alive, out.omega_next, 0.0)
        traj.append(w.copy())
    return ret, np.array(traj)
