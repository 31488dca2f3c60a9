"""Task-space control (paper section III.C): one QP over (qddot, tau, F) per control step.

    min   sum_t w_t ||J_t qddot - a_t||^2 + r_q ||qddot||^2 + r_tau ||tau||^2 + r_F ||F||^2
    s.t.  M(q) qddot + h(q, qdot) = S^T tau + J_c^T F           (floating-base dynamics)
          J_s qddot + Jdot_s qdot = -k_c J_s qdot               (no-slip, flat stance feet)
          fz >= f_min, |fx| <= mu fz                            (unilateral, friction pyramid)
          CoP within [heel + margin, toe - margin] of each stance foot
          |tau| <= tau_max
          q + qdot h + qddot h^2 / 2 within the joint range (less a margin), for actuated joints

``M`` comes from ``mj_fullM``; ``h = qfrc_bias - qfrc_passive - qfrc_slope`` where
``qfrc_slope`` is the generalised force of the slope's extra gravity (the simulator adds it
through ``xfrc_applied``, :func:`mjx_walk.scenario.extra_gravity_force`). ``F`` stacks (fx, fz)
ground forces (N) at the heel and toe contact points of each stance foot (sagittal plane: world
x and z rows of ``mj_jac``). ``a_t = a_ref + Kp (r_ref - r) + Kd (rdot_ref - rdot)`` is the PD
task dynamics built by the caller (:mod:`mjx_walk.baseline.agent`). Solved with OSQP
(:func:`mjx_walk.baseline.qp.solve`).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import mujoco
import numpy as np

from mjx_walk.baseline import qp
from mjx_walk.model import RobotSpec
from mjx_walk.scenario import extra_gravity_force


@dataclasses.dataclass(frozen=True)
class TSCConfig:
    """QP weights and contact model (SI units)."""

    mu: float = 0.7  # friction coefficient used by the controller (the floor has 1.0)
    f_min: float = 0.0  # N: least normal force per contact point
    cop_margin: float = 0.015  # m: CoP kept this far inside the heel-toe segment
    contact_damping: float = 20.0  # 1/s: k_c, stance-foot velocity feedback in the no-slip row
    reg_qdd: float = 1e-4  # regulariser on qddot (1/(rad/s^2)^2)
    reg_tau: float = 1e-5  # regulariser on tau (1/(N m)^2)
    reg_force: float = 1e-6  # regulariser on F (1/N^2)
    torque_limit: tuple[float, ...] = RobotSpec().torque_limits  # N m, actuator order
    # Joint ranges: the simulator's limit constraints are forces the QP does not model (a
    # stance ankle at its dorsiflexion stop took ~20 N of the planned push-off), so the QP keeps
    # each actuated joint inside its range over the next limit_horizon seconds.
    limit_horizon: float = 0.05  # s
    limit_margin: float = 0.03  # rad
    limit_qdd_max: float = 300.0  # rad/s^2: the most the bound may demand back into the range


class Task(NamedTuple):
    """One task: rows ``jac`` (k, nv) whose acceleration should be ``acc`` (k,), with weight
    ``weight`` (a float or one per row)."""

    jac: np.ndarray
    acc: np.ndarray
    weight: float | np.ndarray


class TSCResult(NamedTuple):
    """QP solution: joint accelerations (nv,), torques (nu,), contact forces (2 per point)."""

    qdd: np.ndarray
    tau: np.ndarray
    force: np.ndarray
    ok: bool
    points: np.ndarray  # (n_points, 3) world contact points the forces act at


def slope_qfrc(m: mujoco.MjModel, d: mujoco.MjData, slope: float) -> np.ndarray:
    """Generalised force (nv,) of the extra per-body gravity that tilts gravity by ``slope``."""
    f = extra_gravity_force(np, np.asarray(m.body_mass), slope)
    out = np.zeros(m.nv)
    for b in range(1, m.nbody):
        mujoco.mj_applyFT(m, d, f[b], np.zeros(3), d.xipos[b], b, out)
    return out


def dynamics(m: mujoco.MjModel, d: mujoco.MjData, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Mass matrix ``M`` (nv, nv) and ``h`` (nv,) with ``M qddot + h = S^T tau + J^T F``.

    ``d`` must hold the current forward quantities (call ``mj_forward`` first).
    """
    mm = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mm)
    h = d.qfrc_bias - d.qfrc_passive - slope_qfrc(m, d, slope)
    return mm, h


def point_jac(m: mujoco.MjModel, d: mujoco.MjData, point: np.ndarray, body: int) -> np.ndarray:
    """Sagittal (x, z) translational Jacobian (2, nv) of a world point fixed to ``body``."""
    jp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jp, None, point, body)
    return jp[[0, 2]]


def foot_jac(m: mujoco.MjModel, d: mujoco.MjData, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Sagittal Jacobian (3, nv) of a foot body (origin x, z and pitch about +y) and its
    ``Jdot qdot`` (3,)."""
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jp, jr, d.xpos[body], body)
    jpd, jrd = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacDot(m, d, jpd, jrd, d.xpos[body], body)
    jac = np.vstack([jp[[0, 2]], jr[[1]]])
    jdot = np.vstack([jpd[[0, 2]], jrd[[1]]])
    return jac, jdot @ d.qvel


def com_jac(m: mujoco.MjModel, d: mujoco.MjData, root: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Sagittal (x, z) Jacobian (2, nv) of the CoM of the subtree at ``root`` and its
    ``Jdot qdot`` (2,), the mass-weighted sum over the bodies' ``mj_jacDot`` at their CoMs."""
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSubtreeCom(m, d, jac, root)
    jdq = np.zeros(3)
    jpd = np.zeros((3, m.nv))
    mass = 0.0
    for b in range(root, m.nbody):
        if m.body_rootid[b] != m.body_rootid[root]:
            continue
        mujoco.mj_jacDot(m, d, jpd, None, d.xipos[b], b)
        jdq += m.body_mass[b] * (jpd @ d.qvel)
        mass += m.body_mass[b]
    return jac[[0, 2]], (jdq / mass)[[0, 2]]


def actuated_dofs(m: mujoco.MjModel) -> np.ndarray:
    """DoF index (nu,) each actuator drives (all actuators are gear-1 joint motors)."""
    return np.array([m.jnt_dofadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])


def solve(m: mujoco.MjModel, d: mujoco.MjData, tasks: list[Task], stance_bodies: list[int],
          contact_geoms: list[tuple[int, int]], slope: float,
          cfg: TSCConfig = TSCConfig()) -> TSCResult:
    """Build and solve the task-space QP.

    ``stance_bodies`` are the foot bodies held fixed (no slip); ``contact_geoms`` the matching
    (heel, toe) sphere geom ids, whose lowest points carry the ground forces.
    """
    nv, nu = m.nv, m.nu
    pts, jf = [], []
    jc, jcd = [], []
    for body, (heel, toe) in zip(stance_bodies, contact_geoms, strict=True):
        j, jdq = foot_jac(m, d, body)
        jc.append(j)
        jcd.append(jdq)
        for gid in (heel, toe):
            p = d.geom_xpos[gid].copy()
            p[2] -= m.geom_size[gid, 0]
            pts.append(p)
            jf.append(point_jac(m, d, p, body))
    nf = 2 * len(pts)
    nx = nv + nu + nf
    iq, it, ifr = slice(0, nv), slice(nv, nv + nu), slice(nv + nu, nx)
    mm, h = dynamics(m, d, slope)
    sel = np.zeros((nv, nu))
    sel[actuated_dofs(m), np.arange(nu)] = 1.0
    # Equalities: dynamics and no-slip.
    rows_a, rows_b = [], []
    a_dyn = np.zeros((nv, nx))
    a_dyn[:, iq] = mm
    a_dyn[:, it] = -sel
    if nf:
        a_dyn[:, ifr] = -np.vstack(jf).T
    rows_a.append(a_dyn)
    rows_b.append(-h)
    for j, jdq in zip(jc, jcd, strict=True):
        a_c = np.zeros((3, nx))
        a_c[:, iq] = j
        rows_a.append(a_c)
        rows_b.append(-jdq - cfg.contact_damping * (j @ d.qvel))
    a_eq, b_eq = np.vstack(rows_a), np.concatenate(rows_b)
    # Inequalities G x <= h.
    g_rows, h_rows = [], []
    lim = np.asarray(cfg.torque_limit)
    for s in (1.0, -1.0):
        g = np.zeros((nu, nx))
        g[:, it] = s * np.eye(nu)
        g_rows.append(g)
        h_rows.append(lim)
    for i in range(len(pts)):
        fx, fz = nv + nu + 2 * i, nv + nu + 2 * i + 1
        for row, rhs in (({fz: -1.0}, -cfg.f_min), ({fx: 1.0, fz: -cfg.mu}, 0.0),
                         ({fx: -1.0, fz: -cfg.mu}, 0.0)):
            g = np.zeros(nx)
            for k, v in row.items():
                g[k] = v
            g_rows.append(g[None])
            h_rows.append(np.array([rhs]))
    for f in range(len(stance_bodies)):  # CoP of each foot within [heel + c, toe - c]
        ih, itoe = 2 * f, 2 * f + 1
        xh, xt = pts[ih][0], pts[itoe][0]
        ln, c = xt - xh, cfg.cop_margin
        zh, zt = nv + nu + 2 * ih + 1, nv + nu + 2 * itoe + 1
        for a_h, a_t in ((c, -(ln - c)), (-(ln - c), c)):  # -(sum fz (x - bound)) <= 0
            g = np.zeros(nx)
            g[zh], g[zt] = a_h, a_t
            g_rows.append(g[None])
            h_rows.append(np.zeros(1))
    if cfg.limit_horizon > 0.0:
        dofs = actuated_dofs(m)
        jnt = m.dof_jntid[dofs]
        lo, hi = m.jnt_range[jnt, 0] + cfg.limit_margin, m.jnt_range[jnt, 1] - cfg.limit_margin
        hz = cfg.limit_horizon
        q, qd = d.qpos[m.jnt_qposadr[jnt]], d.qvel[dofs]
        a_lo = np.minimum(2.0 * (lo - q - qd * hz) / hz**2, cfg.limit_qdd_max)
        a_hi = np.maximum(2.0 * (hi - q - qd * hz) / hz**2, -cfg.limit_qdd_max)
        a_hi = np.maximum(a_hi, a_lo)  # never infeasible on its own
        for s, rhs in ((1.0, a_hi), (-1.0, -a_lo)):
            g = np.zeros((nu, nx))
            g[np.arange(nu), dofs] = s
            g_rows.append(g)
            h_rows.append(rhs)
    g_in, h_in = np.vstack(g_rows), np.concatenate(h_rows)
    # Cost.
    p_mat = np.zeros((nx, nx))
    q_vec = np.zeros(nx)
    for t in tasks:
        w = np.broadcast_to(np.asarray(t.weight, dtype=np.float64), t.acc.shape)
        p_mat[iq, iq] += t.jac.T @ (w[:, None] * t.jac)
        q_vec[iq] -= t.jac.T @ (w * t.acc)
    p_mat[iq, iq] += cfg.reg_qdd * np.eye(nv)
    p_mat[it, it] += cfg.reg_tau * np.eye(nu)
    p_mat[ifr, ifr] += cfg.reg_force * np.eye(nf)
    x = qp.solve(2.0 * p_mat, 2.0 * q_vec, g_in, h_in, a_eq, b_eq, eps_abs=1e-6, eps_rel=1e-6,
                 max_iter=8000, polish=True)
    ok = x is not None and bool(np.all(np.isfinite(x)))
    if not ok:
        x = np.zeros(nx)
    return TSCResult(qdd=x[iq], tau=x[it], force=x[ifr], ok=ok,
                     points=np.asarray(pts).reshape(-1, 3))
