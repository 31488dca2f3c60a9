"""Physics of the IP model, the foot-placement tables and the DP ground truth."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mjx_walk import ip, ip_policy, policy_io
from mjx_walk.optim import ip_dp

KW = {"leg": 0.95, "mass": 30.0}


def test_steady_push_keeps_omega():
    w = np.linspace(0.3, 2.0, 7)[:, None]
    th = np.linspace(0.1, 0.45, 5)[None, :]
    p = ip.steady_push(w, th, **KW)
    w_next, ok = ip.step_map(w, th, p, **KW)
    assert ok.all()
    np.testing.assert_allclose(w_next, np.broadcast_to(w, w_next.shape), rtol=1e-12)


def test_no_push_collision_ratio_is_cos2theta():
    w, th = 1.0, 0.3
    w_minus = np.sqrt(w**2 + (2 * ip.G / KW["leg"]) * (1 - np.cos(th)))
    w_next, ok = ip.step_map(w, th, 0.0, **KW)
    w_plus = np.sqrt(w_next**2 + (2 * ip.G / KW["leg"]) * (1 - np.cos(th)))
    assert ok
    np.testing.assert_allclose(w_plus / w_minus, np.cos(2 * th), rtol=1e-12)


def test_swing_conserves_energy_and_time():
    """Integrate the pendulum ODE: speed at theta_sw and the time match the closed forms."""
    g, leg, w0, th = ip.G, KW["leg"], 0.8, 0.35

    def f(t, y):
        return [y[1], (g / leg) * np.sin(y[0])]

    hit = lambda t, y: y[0] - th
    hit.terminal = True
    sol = solve_ivp(f, (0, 5), [0.0, w0], events=hit, rtol=1e-11, atol=1e-12)
    t_hit, (_, w_hit) = sol.t_events[0][0], sol.y_events[0][0]
    energy = lambda th_, w_: 0.5 * leg**2 * w_**2 + g * leg * np.cos(th_)
    np.testing.assert_allclose(energy(th, w_hit), energy(0.0, w0), rtol=1e-9)
    np.testing.assert_allclose(ip.swing_time(w0, th, g=g, leg=leg), t_hit, rtol=1e-8)
    np.testing.assert_allclose(ip.step_time(w0, th, g=g, leg=leg), 2 * t_hit, rtol=1e-8)


def test_non_viable_flagged():
    # falls back: no push, long step, slow
    _, ok = ip.step_map(0.2, 0.5, 0.0, **KW)
    assert not ok
    # flight: too fast for l omega^2 <= g cos theta
    w_next, ok = ip.step_map(3.3, 0.1, 0.0, **KW)
    assert not ok and w_next == 0.0
    # negative push, negative omega
    assert not ip.step_map(1.0, 0.3, -1.0, **KW)[1]
    assert not ip.step_map(-0.5, 0.3, 10.0, **KW)[1]
    out = ip.step(0.2, 0.5, 0.0, 1.0, **KW)
    assert out.reward == 0.0 and not out.viable


def test_scalars_and_broadcast_numpy_and_jax():
    w = np.linspace(0.2, 2.0, 4)[:, None]
    th = np.linspace(0.1, 0.5, 3)[None, :]
    p = np.full((4, 3), 10.0)
    wn, ok = ip.step_map(w, th, p, **KW)
    assert wn.shape == (4, 3) and ok.dtype == bool
    s, sok = ip.step_map(float(w[1, 0]), float(th[0, 2]), 10.0, **KW)
    np.testing.assert_allclose(s, wn[1, 2])
    f = jax.jit(lambda a, b, c: ip.step(a, b, c, 1.0, **KW))
    out_j = f(jnp.asarray(w), jnp.asarray(th), jnp.asarray(p))
    out_n = ip.step(w, th, p, 1.0, **KW)
    assert isinstance(out_j.omega_next, jax.Array)
    np.testing.assert_allclose(np.asarray(out_j.omega_next), out_n.omega_next, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(out_j.reward), out_n.reward, rtol=1e-4, atol=1e-6)


def test_nominal_gait_is_steady_and_on_speed():
    v = np.array([0.4, 1.0, 1.8])
    g = ip.nominal_gait(v, **KW)
    assert g.viable.all()
    np.testing.assert_allclose(g.speed, v, rtol=1e-6)
    w_next, ok = ip.step_map(g.omega, g.theta_sw, g.push, **KW)
    np.testing.assert_allclose(w_next, g.omega, rtol=1e-9)
    assert np.all(np.diff(g.theta_sw) >= 0)  # longer steps at higher speed
    gj = ip.nominal_gait(jnp.asarray(v), **KW)
    np.testing.assert_allclose(np.asarray(gj.omega), g.omega, rtol=1e-4)


def test_tables_round_trip_numpy_and_jax():
    th, pu = ip_policy.tabulate(lambda w, v: (0.1 + 0.1 * v + 0.01 * w, 3.0 * w * v))
    assert th.shape == (10, 32) and pu.shape == (10, 32)
    w = np.array([0.0, 0.37, 1.5, 3.0, 4.0])  # 4.0 clamps to the grid edge
    v = np.array([0.2, 0.55, 1.1, 2.0, 2.0])
    t_n, p_n = ip_policy.evaluate(th, pu, w, v)
    wc = np.clip(w, 0, 3)
    np.testing.assert_allclose(t_n, 0.1 + 0.1 * v + 0.01 * wc, rtol=1e-12)  # bilinear is exact
    np.testing.assert_allclose(p_n[[0, 2, 3]], (3 * wc * v)[[0, 2, 3]], rtol=1e-12)
    t_j, p_j = jax.jit(ip_policy.evaluate)(jnp.asarray(th), jnp.asarray(pu), jnp.asarray(w),
                                           jnp.asarray(v))
    np.testing.assert_allclose(np.asarray(t_j), t_n, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(p_j), p_n, rtol=1e-5)
    th2, pu2 = ip_policy.tabulate(lambda w_, v_: ip_policy.evaluate(th, pu, w_, v_))
    np.testing.assert_allclose(th2, th)
    np.testing.assert_allclose(pu2, pu)


def test_analytic_tables_reach_target_in_one_step():
    th, pu = ip_policy.analytic_tables(n_theta=56, n_push=61, **KW)
    g = ip.nominal_gait(ip_policy.IP_TABLE_VDES, **KW)
    V, W = np.meshgrid(ip_policy.IP_TABLE_VDES, ip_policy.IP_TABLE_OMEGA, indexing="ij")
    w_next, ok = ip.step_map(W, th, pu, **KW)
    mid = (W > 0.5 * g.omega[:, None]) & (W < 1.3 * g.omega[:, None]) & (W < 2.4)
    assert ok[mid].all()
    np.testing.assert_allclose(w_next[mid], np.broadcast_to(g.omega[:, None], W.shape)[mid],
                               rtol=1e-6)


@pytest.fixture(scope="module")
def dp_solution():
    return ip_dp.solve_dp(np.array([0.6, 1.0, 1.6]), grid=ip_dp.DPGrid(3.3, 201, 41, 51), **KW)


def test_dp_recovers_target_speed_within_three_steps(dp_solution):
    """From disturbed, viable states, the DP policy walks at v_des (5 %) from step 3 on."""
    sol = dp_solution
    g = ip.nominal_gait(sol.vdes, **KW)
    vi = np.repeat(np.arange(3), 4)
    w = (g.omega[:, None] * np.array([0.5, 0.75, 1.3, 1.5])[None]).ravel()
    v = sol.vdes[vi]
    speeds = []
    for _ in range(8):
        th, pu = ip_dp.greedy_action(sol, w, vi, **KW)
        out = ip.step(w, th, pu, v, **KW)
        assert out.viable.all()
        speeds.append(out.speed)
        w = out.omega_next
    speeds = np.array(speeds)
    assert np.all(np.abs(speeds[2:] / v - 1) < 0.05)
    # the value is close to the steady nominal gait's return at the nominal state
    o = ip.step(g.omega, g.theta_sw, g.push, sol.vdes, **KW)
    v_star = [np.interp(g.omega[i], sol.omega, sol.value[i]) for i in range(3)]
    np.testing.assert_allclose(v_star, o.reward / (1 - sol.gamma), rtol=0.02)


def test_dp_around_the_robots_nominal_keeps_it_and_corrects():
    """Around the shipped policy's own nominal (its step_angle on flat ground, omega* and p* of
    controller.nominal) the target is a steady IP gait at the commanded speed, and the DP table
    returns (theta*, p*) at omega* (as the analytic search does), a shorter step when slower and
    a longer one when faster, the push-off kept at p*; tables blended by fp_gain 0 are the
    nominal whatever omega."""
    base, _, _ = policy_io.load_policy(policy_io.SHIPPED)
    v = ip_policy.IP_TABLE_VDES
    tg = ip_dp.robot_target(base, v)
    kw = {"leg": ip_dp.IP_LEG, "mass": ip_dp.MASS}
    w_next, ok = ip.step_map(tg.omega, tg.theta_sw, tg.push, **kw)
    assert ok.all()
    np.testing.assert_allclose(w_next, tg.omega, rtol=1e-9)
    np.testing.assert_allclose(tg.speed, v, rtol=0.01)
    np.testing.assert_allclose(tg.theta_sw, base["step_angle"][:, 1])  # flat-ground knots
    sol = ip_dp.solve_dp(v, grid=ip_dp.DPGrid(3.3, 201, 41, 1), params=ip.DEFAULT_TRACKING,
                         target=tg)
    th, pu = ip_policy.tabulate(ip_dp.table_policy(sol))
    th0, pu0 = ip_policy.evaluate(th, pu, tg.omega, v)
    np.testing.assert_allclose(th0, tg.theta_sw, atol=0.015)
    np.testing.assert_allclose(pu, np.broadcast_to(tg.push[:, None], pu.shape))
    slow = ip_policy.evaluate(th, pu, 0.8 * tg.omega, v)[0]
    fast = ip_policy.evaluate(th, pu, 1.2 * tg.omega, v)[0]
    assert np.all(slow < th0 - 0.01) and np.all(fast > th0 + 0.01)
    assert np.all(np.abs(th - tg.theta_sw[:, None]) <= ip_dp.DEFAULT_BOX.theta_half_width + 1e-9)
    th_b, pu_b = ip_policy.blend(th, pu, tg, np.zeros(v.size))
    np.testing.assert_allclose(th_b, np.broadcast_to(tg.theta_sw[:, None], th.shape))
    # the reward and its constants go together
    with pytest.raises(TypeError):
        ip.step(1.0, 0.2, 5.0, 0.6, params=ip.DEFAULT_TRACKING, **kw)
