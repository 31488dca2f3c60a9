"""Linear inverted pendulum (LIPM) and the N-step foot-placement QP (paper section III.A-B).

The LIPM lives in the gravity frame: ``x`` is the CoM coordinate along gravity's horizontal
(forward), the CoM is held at a constant height ``z_c`` above the support point, and
``xddot = w^2 (x - p)`` with ``w = sqrt(g / z_c)`` and ``p`` the support (CoP) point.
Closed form over a time ``t`` with a fixed support ``p``::

    S(t) = A(t) S(0) + B(t) p,  S = [x, xdot]
    A(t) = [[cosh wt, sinh wt / w], [w sinh wt, cosh wt]],  B(t) = [1 - cosh wt, -w sinh wt]^T

Foot placement (no double support, fixed step time T, no pre-defined footholds)::

    S_1     = A(t_rem) S_0 + B(t_rem) p_0          (p_0: current support, fixed)
    S_{k+1} = A(T) S_k + B(T) p_k,  k = 1..N       (p_1..p_N: decision variables)
    min_p   sum_{k=1..N} (S_{k+1} - S*)^T Q (S_{k+1} - S*) + (p_k - p_{k-1} - L)^T R (...)
    s.t.    step_min <= p_k - p_{k-1} <= step_max

``L`` is 0 in the paper's form (``MPCConfig.step_ref = False``); by default it is the nominal
step length ``v_des T`` so that the step regulariser does not bias the gait towards standing
still. ``S*`` is the touchdown state of the periodic LIPM gait of mean speed ``v_des``
(:func:`nominal_touchdown_velocity`); by default only its velocity is weighted (``q_pos = 0``).
The QP is solved with OSQP (:func:`mjx_walk.baseline.qp.solve`). Units: m, s, m/s.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjx_walk.baseline import qp
from mjx_walk.model import RobotSpec

G = RobotSpec().gravity


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """Foot-placement MPC settings (SI units)."""

    step_time: float = 0.45  # s: fixed step time T
    horizon: int = 3  # N future footholds
    q_pos: float = 0.0  # 1/m^2: weight on x - x*_k (x*_k = x now + v_des t_k); 0 = velocity only
    q_vel: float = 1.0  # s^2/m^2: weight on touchdown velocity error
    r_step: float = 5.0  # 1/m^2: weight on (p_k - p_{k-1} - L)
    step_ref: bool = True  # L = v_des T (True) or 0 (the paper's literal form)
    step_min: float = -0.15  # m: shortest (most backward) step
    step_max: float = 0.45  # m: longest step (kinematic reach of the bent-knee legs)


def omega(z_c: float, g: float = G) -> float:
    """LIPM natural frequency w = sqrt(g / z_c) (1/s) for CoM height ``z_c`` (m)."""
    return float(np.sqrt(g / z_c))


def lipm_matrices(t: float, w: float) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form LIPM transition over ``t`` seconds: ``A`` (2, 2) and ``B`` (2,)."""
    c, s = np.cosh(w * t), np.sinh(w * t)
    a = np.array([[c, s / w], [w * s, c]])
    b = np.array([1.0 - c, -w * s])
    return a, b


def lipm_propagate(state: np.ndarray, p: float, t: float, w: float) -> np.ndarray:
    """CoM state [x (m), xdot (m/s)] after ``t`` seconds on a support at ``p`` (m)."""
    a, b = lipm_matrices(t, w)
    return a @ np.asarray(state, dtype=np.float64) + b * p


def capture_point(x: float, xdot: float, w: float) -> float:
    """Instantaneous capture point xi = x + xdot / w (m)."""
    return x + xdot / w


def nominal_touchdown_velocity(v_des: float, step_time: float, w: float) -> float:
    """CoM velocity (m/s) at touchdown of the symmetric periodic LIPM gait whose mean speed is
    ``v_des``: the step ``L = v_des T`` runs from x - p = -L/2 to +L/2, so
    ``v_td = w L / 2 coth(w T / 2)``."""
    half = 0.5 * w * step_time
    return float(w * 0.5 * v_des * step_time / np.tanh(half))


def prediction(s0: np.ndarray, p0: float, t_rem: float, step_time: float, n: int,
               w: float, disturbance: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stacked touchdown states S_2..S_{N+1} as ``c + G p`` with p = (p_1..p_N).

    Returns ``c`` (N, 2) and ``g`` (N, 2, N). ``t_rem`` (s) is the time left in the current step.
    ``disturbance`` (2,) [m, m/s] is added to every full step's transition (its share
    ``t_rem / T`` to the current one): the offset-free MPC's estimate of what the LIPM misses.
    """
    dist = np.zeros(2) if disturbance is None else np.asarray(disturbance, dtype=np.float64)
    a0, b0 = lipm_matrices(t_rem, w)
    a, b = lipm_matrices(step_time, w)
    s1 = a0 @ np.asarray(s0, dtype=np.float64) + b0 * p0 + dist * (t_rem / step_time)
    c = np.zeros((n, 2))
    g = np.zeros((n, 2, n))
    cur_c, cur_g = s1, np.zeros((2, n))
    for k in range(n):
        cur_c = a @ cur_c + dist
        cur_g = a @ cur_g
        cur_g[:, k] += b
        c[k], g[k] = cur_c, cur_g
    return c, g


def plan_footholds(s0: np.ndarray, p0: float, t_rem: float, v_des: float, w: float,
                   cfg: MPCConfig = MPCConfig(),
                   disturbance: np.ndarray | None = None) -> np.ndarray:
    """Solve the N-step foot-placement QP (OSQP): footholds p_1..p_N (m, gravity frame).

    ``s0`` = [x (m), xdot (m/s)] now, ``p0`` the current support (m), ``t_rem`` (s) left in
    this step, ``v_des`` (m/s) the commanded speed, ``disturbance`` see :func:`prediction`.
    """
    n, T = cfg.horizon, cfg.step_time
    t_rem = float(max(t_rem, 0.0))
    c, g = prediction(s0, p0, t_rem, T, n, w, disturbance)
    v_star = nominal_touchdown_velocity(v_des, T, w)
    t_k = t_rem + T * (np.arange(n) + 1.0)
    x_star = s0[0] + v_des * t_k
    q = np.diag([cfg.q_pos, cfg.q_vel])
    # Cost in p: sum_k (c_k + G_k p - S*_k)^T Q (...) + r (D p - d)^T (D p - d).
    hess = np.zeros((n, n))
    lin = np.zeros(n)
    for k in range(n):
        err = c[k] - np.array([x_star[k], v_star])
        hess += g[k].T @ q @ g[k]
        lin += g[k].T @ q @ err
    dmat = np.eye(n) - np.eye(n, k=-1)  # (D p)_k = p_k - p_{k-1}
    dvec = np.zeros(n)
    dvec[0] = p0
    length = v_des * T if cfg.step_ref else 0.0
    off = dvec + length
    hess += cfg.r_step * dmat.T @ dmat
    lin -= cfg.r_step * dmat.T @ off
    # step_min <= D p - dvec <= step_max
    gin = np.vstack([dmat, -dmat])
    hin = np.concatenate([cfg.step_max + dvec, -(cfg.step_min + dvec)])
    try:  # the unconstrained optimum is the QP's when it meets the bounds (most steps)
        sol = np.linalg.solve(hess, -lin)
    except np.linalg.LinAlgError:  # r_step = 0 and a singular prediction: let OSQP decide
        sol = np.full(n, np.inf)
    if not np.all(gin @ sol <= hin):
        sol = qp.solve(2.0 * hess, 2.0 * lin, gin, hin, eps_abs=1e-9, eps_rel=1e-9)
    if sol is None:  # infeasible cannot happen (bounds only); numerical failure: hold the gait
        sol = p0 + length * (np.arange(n) + 1.0)
    return np.asarray(sol, dtype=np.float64)


def predicted_states(s0: np.ndarray, p0: float, t_rem: float, footholds: np.ndarray,
                     step_time: float, w: float) -> np.ndarray:
    """Touchdown states S_1..S_{N+1} (N+1, 2) of the LIPM under ``footholds`` p_1..p_N."""
    out = [lipm_propagate(s0, p0, t_rem, w)]
    for p in footholds:
        out.append(lipm_propagate(out[-1], float(p), step_time, w))
    return np.asarray(out)
