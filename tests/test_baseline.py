"""Tests of the prescriptive baseline (LIPM foot-placement MPC + task-space QP)."""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mjx_walk import cpu, episode, scenario
from mjx_walk import model as robot
from mjx_walk.baseline import LipmAgent, lipm, tsc

warnings.filterwarnings("ignore", module="qpsolvers")


def test_lipm_matrices_match_integration() -> None:
    w, p, t = lipm.omega(0.8), 0.07, 0.37
    s0 = np.array([-0.05, 0.6])
    sol = solve_ivp(lambda _t, y: [y[1], w * w * (y[0] - p)], (0.0, t), s0, rtol=1e-11,
                    atol=1e-12)
    a, b = lipm.lipm_matrices(t, w)
    np.testing.assert_allclose(a @ s0 + b * p, sol.y[:, -1], atol=1e-8)


def test_mpc_capture_point_converges() -> None:
    cfg = lipm.MPCConfig(horizon=4)
    w, v = lipm.omega(0.8), 0.65
    T = cfg.step_time
    s, p = np.array([0.0, 0.2]), 0.0  # slow, CoM over the support at a touchdown
    offsets = []
    for _ in range(8):
        plan = lipm.plan_footholds(s, p, T, v, w, cfg)
        s = lipm.lipm_propagate(s, p, T, w)  # closed loop: apply the first foothold
        p = float(plan[0])
        offsets.append(lipm.capture_point(s[0], s[1], w) - p)
    v_td = lipm.nominal_touchdown_velocity(v, T, w)
    xi_nom = -0.5 * v * T + v_td / w  # periodic gait: xi - p at touchdown
    assert abs(offsets[-1] - xi_nom) < 0.01
    assert abs(offsets[-1] - xi_nom) < 0.2 * abs(offsets[0] - xi_nom)
    assert abs(s[1] - v_td) < 0.02


def test_tsc_standing_dynamics_and_friction() -> None:
    m = robot.load_model()
    d = mujoco.MjData(m)
    mc = robot.model_consts(m)
    d.qpos[:], d.qvel[:] = episode.initial_state(scenario.make(0.0, 0.0))
    mujoco.mj_forward(m, d)
    jcom, jdq = tsc.com_jac(m, d, mc.torso_body_id)
    jp = np.zeros((1, m.nv))
    jp[0, robot.Q_PITCH] = 1.0
    tasks = [tsc.Task(jcom, np.array([0.3, -0.2]) - jdq, 10.0), tsc.Task(jp, np.zeros(1), 1.0)]
    feet = [int(b) for b in mc.foot_body_ids]
    geoms = [(int(g[0]), int(g[1])) for g in mc.foot_geom_ids]
    cfg = tsc.TSCConfig()
    res = tsc.solve(m, d, tasks, feet, geoms, 0.0, cfg)
    assert res.ok
    mm, h = tsc.dynamics(m, d, 0.0)
    jf = np.vstack([tsc.point_jac(m, d, p, feet[i // 2]) for i, p in enumerate(res.points)])
    gen = np.zeros(m.nv)
    gen[tsc.actuated_dofs(m)] = res.tau
    resid = mm @ res.qdd + h - gen - jf.T @ res.force
    assert np.abs(resid).max() < 1e-3 * np.abs(h).max()
    f = res.force.reshape(-1, 2)
    assert np.all(f[:, 1] >= -1e-4)
    assert np.all(np.abs(f[:, 0]) <= cfg.mu * f[:, 1] + 1e-4)
    assert abs(f[:, 1].sum() - mc.total_mass * 9.81) < 0.15 * mc.total_mass * 9.81
    for b in feet:  # no slip: stance-foot acceleration matches the constraint
        j, jdq_f = tsc.foot_jac(m, d, b)
        want = -jdq_f - cfg.contact_damping * (j @ d.qvel)
        np.testing.assert_allclose(j @ res.qdd, want, atol=1e-3)
    assert np.all(np.abs(res.tau) <= np.asarray(cfg.torque_limit) + 1e-6)
    # The CoM x task is met (z is singular with the straight standing legs, so only x).
    got = jcom @ res.qdd + jdq
    assert abs(got[0] - 0.3) < 0.05


@pytest.mark.parametrize("duration", [5.0])
def test_agent_walks_flat(duration: float) -> None:
    runner = cpu.Runner()
    summary, _, _ = runner.run(LipmAgent(runner.m), scenario.make(0.65, 0.0), duration)
    assert not bool(summary["fell"])
    assert float(summary["distance"]) > 0.5
    assert int(summary["steps"]) >= 6
