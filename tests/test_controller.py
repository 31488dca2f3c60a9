"""The descriptive controller walks, and it is one source for numpy and jax.numpy."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_walk import controller, descriptors, episode, rollout, scenario
from mjx_walk import model as robot
from mjx_walk import params as P

MC = robot.model_consts(robot.load_model())  # the shipped robot's constants
LEVERS = controller.cop_levers(MC)


def test_walks_20s_flat_cpu(runner, default_params):
    s, acc, _ = runner.run(default_params, scenario.make(1.0, 0.0, None, "rest"), 20.0)
    assert not bool(s["fell"])
    assert float(s["distance"]) > 12.0
    assert int(s["steps"]) > 30
    assert float(s["mean_stance_knee_deg"]) < 15.0


@pytest.mark.parametrize("speed", [1.0])
def test_mjx_and_cpu_replays_agree(runner, default_params, speed):
    scn = scenario.make(speed, 0.0, None, "walking")
    c, _, _ = runner.run(default_params, scn, 10.0)
    m, _, _ = rollout.replay(default_params, scn, 10.0)
    assert not bool(c["fell"]) and not bool(m["fell"])
    assert abs(float(m["mean_speed"]) - float(c["mean_speed"])) <= 0.05 * float(c["mean_speed"])
    assert abs(int(m["steps"]) - int(c["steps"])) <= 2


def _mid_walk_data(runner, default_params, seconds=1.3):
    m, d, mc = runner.m, runner.d, runner.mc
    scn = scenario.make(1.0, 3.0, None, "walking")
    runner.run(default_params, scn, seconds)
    return m, d, mc, scn


def test_same_torques_numpy_and_jax(runner, default_params):
    m, d, mc, scn = _mid_walk_data(runner, default_params)
    obs = descriptors.observe(np, mc, d)
    pc = episode.policy_at(np, default_params, scn)
    cs, _ = episode.start(np, pc, mc, d, scn, 5.0)
    cs = cs._replace(stance=np.asarray(1), t_step=np.asarray(0.2), foot_x=obs.ankle[1, 0] - 0.05)
    dt = 0.004
    u_np, cs_np, _ = controller.step(np, pc, cs, obs, scn.speed, scn.slope, dt, MC)

    pj = {k: jnp.asarray(v) for k, v in default_params.items()}
    obs_j = descriptors.Obs(*[jnp.asarray(x) for x in obs])
    cs_j = controller.CtrlState(*[jnp.asarray(x) for x in cs])

    def step_j(p, c, o):
        v, sl = jnp.asarray(1.0), jnp.deg2rad(3.0)
        return controller.step(jnp, P.at_command(jnp, p, v, sl), c, o, v, sl, dt, MC)

    u_j, cs_j2, _ = jax.jit(step_j)(pj, cs_j, obs_j)
    np.testing.assert_allclose(np.asarray(u_j), u_np, rtol=2e-4, atol=2e-3)
    for a, b in zip(cs_np, cs_j2, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-4)
    assert np.abs(u_np).max() > 1.0  # a real control action was compared, not zeros


def _obs(**kw):
    """A synthetic single-instant observation: standing straight, both feet down."""
    base = dict(com=np.array([0.0, 0.9]), com_vel=np.array([1.0, 0.0]), hip=np.array([0.0, 0.8]),
                pitch=np.float64(0.0), pitch_vel=np.float64(0.0), q=np.zeros((2, 3)),
                qd=np.zeros((2, 3)), ankle=np.array([[-0.1, 0.06], [0.2, 0.06]]),
                contact=np.array([True, True]), knee_z=np.array([0.43, 0.43]),
                head_z=np.float64(1.23), body_clearance=np.float64(0.03))
    base.update(kw)
    return descriptors.Obs(**base)


def _cs(**kw):
    base = dict(stance=np.asarray(0), t_step=np.float64(0.3), steps=np.asarray(3),
                mid_done=np.asarray(True), omega_k=np.float64(1.0), theta_sw=np.float64(0.2),
                push=np.float64(5.0), foot_x=np.float64(-0.1), back=np.asarray(False),
                qd_prev=np.zeros((2, 3)), pitch_vel_prev=np.float64(0.0),
                v_trim=np.float64(0.0), x_td=np.float64(-0.5),
                u_hist=np.zeros((controller.PRED_PERIODS + 1, 6)))
    base.update(kw)
    return controller.CtrlState(**base)


def test_supervisor_touchdown_rules(default_params):
    """The swing foot's contact is a touchdown only after min_swing and ahead of the stance foot;
    then the legs switch, the step timer restarts and the new foothold is the landing ankle."""
    p = P.at_command(np, default_params, np.float64(1.0), np.float64(0.0))
    ph = controller.supervise(np, p, _cs(), _obs(), 0.004)
    assert bool(ph.touchdown) and int(ph.stance) == 1 and ph.t_step == 0.0
    assert ph.foot_x == 0.2 and not bool(ph.mid_done)
    early = controller.supervise(np, p, _cs(t_step=np.float64(0.01)), _obs(), 0.004)
    assert not bool(early.touchdown) and int(early.stance) == 0
    assert early.t_step == pytest.approx(0.014)
    # the swing foot lands only 5 cm ahead of the stance foot (MIN_STEP is 8 cm): no step
    behind = controller.supervise(np, p, _cs(), _obs(ankle=np.array([[-0.1, 0.06],
                                                                    [-0.05, 0.06]])), 0.004)
    assert not bool(behind.touchdown)
    air = controller.supervise(np, p, _cs(), _obs(contact=np.array([False, False])), 0.004)
    assert bool(air.flight) and not bool(air.touchdown)
    # during a back step a landing more than MIN_STEP behind the stance foot is a touchdown (and
    # that stance starts past mid-stance); outside a back step, or only 5 cm behind, it is not
    feet_back = np.array([[0.1, 0.06], [-0.05, 0.06]])
    stepped = controller.supervise(np, p, _cs(foot_x=np.float64(0.1), back=np.asarray(True),
                                              mid_done=np.asarray(False)),
                                   _obs(ankle=feet_back), 0.004)
    assert bool(stepped.touchdown) and int(stepped.stance) == 1 and stepped.foot_x == -0.05
    assert bool(stepped.mid_done)
    for cs in (_cs(foot_x=np.float64(0.1)), _cs(foot_x=np.float64(0.0), back=np.asarray(True))):
        assert not bool(controller.supervise(np, p, cs, _obs(ankle=feet_back), 0.004).touchdown)


def test_posture_and_velocity_laws_alone(default_params):
    """Posture: a torso pitched back behind its target gets a forward stance-hip torque, less
    what the swing hip applies; a bent stance knee is extended. Velocity: a pendulum slower than
    the target orbit gets ankle torque that speeds it up (toes down), and a huge error is
    clipped at what the heel/toe levers hold."""
    p = P.at_command(np, default_params, np.float64(1.0), np.float64(0.0))
    legs = controller.split_legs(np, _obs(q=np.array([[0.0, 0.3, 0.0], [0.0, 0.0, 0.0]])), 0)
    back = _obs(pitch=np.float64(-0.3))
    hip0, knee0 = controller.posture(np, p, back, legs, 0.0, 0.0)
    hip1, _ = controller.posture(np, p, back, legs, 0.0, 50.0)
    assert hip0 > 0 and hip1 == pytest.approx(hip0 - 50.0)
    assert knee0 < 0  # knee at 0.3 rad, target below: extend
    slow = controller.Balance(theta=np.float64(0.0), theta_dot=np.float64(0.3),
                              leg=np.float64(0.88), omega_k=np.float64(0.3),
                              theta_sw=np.float64(0.2), push=np.float64(0.0),
                              mid_done=np.asarray(True), back=np.asarray(False))
    fast = slow._replace(theta_dot=np.float64(3.0))
    t_slow = controller.velocity(np, p, _obs(), legs, slow, 1.0, 0.0, 30.0, LEVERS)
    t_fast = controller.velocity(np, p, _obs(), legs, fast, 1.0, 0.0, 30.0, LEVERS)
    assert t_slow > t_fast
    huge = dict(p, vel_gain=np.array([1e5, 1e5]), st_ankle_damp=np.float64(0.0),
                foot_flat_kp=np.float64(0.0))
    t_huge = controller.velocity(np, huge, _obs(), legs, slow, 1.0, 0.0, 30.0, LEVERS)
    assert t_huge == pytest.approx(0.04 * 30.0 * controller.G)  # the heel lever, 0.04 m


def test_latency_predictor_second_order_and_off_at_zero(default_params):
    """``controller.predict``: at lead 0 the joint loops' view is the observation bit for bit;
    at lead L each joint angle is q + L qd + L^2 a / 2 and each rate qd + L a, with a the rate
    change over the last control period / dt, clipped to +-PRED_ACC_LIMIT (numpy and jax); the
    step carries the rates it saw into the next state."""
    dt, lead = 0.004, 0.006
    qd = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0]])
    prev = np.array([[0.9, -2.0, 0.6], [0.0, 0.0, -1.0]])  # knee_r: a = 750 -> clipped to 200
    obs = _obs(q=np.full((2, 3), 0.1), qd=qd, pitch=np.float64(0.05), pitch_vel=np.float64(0.4))
    cs = _cs(qd_prev=prev, pitch_vel_prev=np.float64(0.2))
    a = np.clip((qd - prev) / dt, -controller.PRED_ACC_LIMIT, controller.PRED_ACC_LIMIT)
    assert a[1, 1] == controller.PRED_ACC_LIMIT and a[0, 0] == pytest.approx(25.0)
    for xp in (np, jnp):
        p = {"pred_lead": xp.asarray(0.0), "pred_smith": xp.asarray(0.0)}
        same = controller.predict(xp, p, cs, obs, dt)
        for f in ("q", "qd", "pitch", "pitch_vel"):
            want = np.asarray(xp.asarray(getattr(obs, f)))  # float32 under jax
            np.testing.assert_array_equal(np.asarray(getattr(same, f)), want)
        assert same.com is obs.com and same.ankle is obs.ankle  # the rest passes through
        ahead = controller.predict(xp, {"pred_lead": xp.asarray(lead),
                                        "pred_smith": xp.asarray(0.0)}, cs, obs, dt)
        np.testing.assert_allclose(np.asarray(ahead.q), 0.1 + lead * qd + 0.5 * lead**2 * a,
                                   rtol=1e-5)
        np.testing.assert_allclose(np.asarray(ahead.qd), qd + lead * a, rtol=1e-5)
        np.testing.assert_allclose(float(ahead.pitch), 0.05 + lead * 0.4 + 0.5 * lead**2 * 50.0,
                                   rtol=1e-5)
        np.testing.assert_allclose(float(ahead.pitch_vel), 0.4 + lead * 50.0, rtol=1e-5)
    pc = P.at_command(np, default_params, np.float64(1.0), np.float64(0.0))
    _, cs2, _ = controller.step(np, pc, cs, obs, 1.0, 0.0, dt, MC)
    np.testing.assert_array_equal(cs2.qd_prev, qd)
    assert cs2.pitch_vel_prev == 0.4


def test_smith_predictor_counts_the_torques_in_flight(default_params):
    """``controller.predict`` with ``pred_smith`` s (controller_version 8), against an
    independent period-by-period integration: over k = lead / dt periods the acceleration of
    period j is the last period's (which acted under the command of k + 1 periods ago) plus
    s * B (command in flight j - that command), B = SMITH_B in the stance/swing frame (right
    stance here: the legs swap); s = 0 is the second-order predictor bit for bit; a different
    lead counts a different number of torques; the step shifts its command into the history."""
    dt = 0.004
    qd = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, -1.0]])
    prev = np.array([[0.9, -2.0, 0.6], [0.0, 2.9, -1.0]])
    obs = _obs(q=np.full((2, 3), 0.1), qd=qd, pitch=np.float64(0.05), pitch_vel=np.float64(0.4))
    u = np.array([[5.0, -20.0, 3.0, 40.0, 10.0, -2.0], [1.0, -10.0, 2.0, 30.0, 0.0, 1.0],
                  [-4.0, 0.0, 1.0, 10.0, -5.0, 0.0], [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]])
    cs = _cs(stance=np.asarray(1), qd_prev=prev, pitch_vel_prev=np.float64(0.2), u_hist=u)
    st = np.array([3, 4, 5, 0, 1, 2])  # right stance: stance leg = actuators 3-5
    b = np.zeros((7, 6))
    b[np.ix_(np.r_[st, 6], st)] = np.asarray(controller.SMITH_B)

    def integrate(k, s):
        x = np.r_[np.ravel(obs.q), obs.pitch]
        v = np.r_[np.ravel(qd), obs.pitch_vel]
        a_meas = (v - np.r_[np.ravel(prev), 0.2]) / dt
        for j in range(k):  # u[r] was commanded r + 1 periods ago; u[k - 1 - j] acts in period j
            a = a_meas + s * b @ (u[k - 1 - j] - u[k])
            x, v = x + dt * v + 0.5 * dt * dt * a, v + dt * a
        return x, v

    for xp in (np, jnp):
        def view(lead, s, c=cs, xp=xp):
            o = controller.predict(xp, {"pred_lead": xp.asarray(lead),
                                        "pred_smith": xp.asarray(s)}, c, obs, dt)
            return (np.r_[np.ravel(np.asarray(o.q)), float(o.pitch)],
                    np.r_[np.ravel(np.asarray(o.qd)), float(o.pitch_vel)])

        for k, s in ((2, 0.6), (3, 1.0), (1, 0.5), (2, 0.0)):
            x, v = view(k * dt, s)
            xw, vw = integrate(k, s)
            np.testing.assert_allclose(x, xw, rtol=1e-5, atol=1e-7)
            np.testing.assert_allclose(v, vw, rtol=1e-5, atol=1e-6)
        x0, v0 = view(2 * dt, 0.0)
        x1, v1 = view(2 * dt, 0.6)
        assert np.abs(v1 - v0).max() > 1e-3  # the torques in flight move the prediction
        # the same torques with the left leg in stance: another frame, another prediction
        assert np.abs(view(2 * dt, 0.6, cs._replace(stance=np.asarray(0)))[1] - v1).max() > 1e-4
    plain = controller.predict(np, {"pred_lead": 0.008, "pred_smith": 0.0}, cs, obs, dt)
    old = controller.predict(np, {"pred_lead": 0.008, "pred_smith": 0.0},
                             cs._replace(u_hist=np.zeros_like(u)), obs, dt)
    for f in ("q", "qd", "pitch", "pitch_vel"):  # s = 0: the history has no effect
        np.testing.assert_array_equal(getattr(plain, f), getattr(old, f))
    pc = P.at_command(np, default_params, np.float64(1.0), np.float64(0.0))
    ctrl, cs2, _ = controller.step(np, pc, cs, obs, 1.0, 0.0, dt, MC)
    np.testing.assert_array_equal(cs2.u_hist, np.r_[np.asarray(ctrl)[None], u[:-1]])


def test_speed_trim_integrates_step_speed_error_from_the_fourth_touchdown(default_params):
    """``controller.speed_trim`` (controller_version 7): at a touchdown from the
    TRIM_START_STEPS-th on, the trim moves by gain x (command - step speed), the step speed
    being the CoM's travel since the last touchdown over the step's duration, the error
    clipped to +-err_max and the trim to +-max; no change between touchdowns, before the
    fourth, or when a back step ends; every touchdown records the CoM (numpy and jax).
    Through ``step`` (numpy): at gain 0 the trim stays 0; a trim changes the stance-ankle law
    and the mid-stance foot-placement decision (the IP layer), not the posture loops."""
    dt = 0.004
    td = controller.Phase(touchdown=np.asarray(True), stance=np.asarray(1), t_step=np.float64(0),
                          foot_x=np.float64(0.2), mid_done=np.asarray(False),
                          flight=np.asarray(False))
    obs = _obs(com=np.array([0.1, 0.9]))  # 0.6 m since x_td = -0.5, over 0.3 + dt s
    v_step = 0.6 / (0.3 + dt)
    for xp in (np, jnp):
        p = {"speed_trim": xp.asarray([0.25, 0.4, 0.5])}
        cs = _cs(steps=np.asarray(controller.TRIM_START_STEPS), v_trim=np.float64(0.05))
        trim, x_td = controller.speed_trim(xp, p, cs, obs, td, 1.5, dt)
        assert float(trim) == pytest.approx(0.05 + 0.25 * (1.5 - v_step), rel=1e-5)
        assert float(x_td) == pytest.approx(0.1)
        small = {"speed_trim": xp.asarray([0.25, 0.4, 0.1])}  # the error clipped to 0.1 m/s
        for v, want in ((1.5, 0.05 - 0.025), (3.0, 0.05 + 0.025)):
            t2, _ = controller.speed_trim(xp, small, cs, obs, td, v, dt)
            assert float(t2) == pytest.approx(want, rel=1e-5)
        p = {"speed_trim": xp.asarray([0.25, 0.4, 50.0])}
        hi, _ = controller.speed_trim(xp, p, cs, obs, td, 9.0, dt)  # clipped at +max
        lo, _ = controller.speed_trim(xp, p, cs, obs, td, -9.0, dt)
        assert float(hi) == pytest.approx(0.4) and float(lo) == pytest.approx(-0.4)
        for c, ph in ((cs, td._replace(touchdown=np.asarray(False))),
                      (cs._replace(steps=np.asarray(controller.TRIM_START_STEPS - 1)), td),
                      (cs._replace(back=np.asarray(True)), td)):
            same, x2 = controller.speed_trim(xp, p, c, obs, ph, 1.5, dt)
            assert float(same) == pytest.approx(0.05)
            assert float(x2) == pytest.approx(0.1 if bool(ph.touchdown) else -0.5)
    # through step(): gain 0 keeps the trim at 0 and the torques those of the command; a trim
    # of +0.3 m/s changes the stance ankle's (velocity law) and not the posture loops'
    pc = P.at_command(np, default_params, np.float64(1.0), np.float64(0.0))
    off = dict(pc, speed_trim=np.array([0.0, 0.4, 0.1]))
    cs = _cs(steps=np.asarray(6), t_step=np.float64(0.25), mid_done=np.asarray(True))
    walk = _obs(contact=np.array([True, False]))
    u0, c0, _ = controller.step(np, off, cs, walk, 1.0, 0.0, dt, MC)
    u1, _, _ = controller.step(np, off, cs._replace(v_trim=np.float64(0.3)), walk, 1.0, 0.0,
                               dt, MC)
    assert float(c0.v_trim) == 0.0 and float(c0.x_td) == -0.5  # no touchdown: x_td kept
    assert u1[2] != u0[2]  # stance (left) ankle: the velocity law aims at 1.3 m/s
    assert u1[1] == u0[1]  # stance knee: posture, at the command
    # at the mid-stance crossing the IP decision aims at 1.3 m/s: a faster orbit, more push-off
    cross = cs._replace(mid_done=np.asarray(False))
    _, d0, _ = controller.step(np, off, cross, walk, 1.0, 0.0, dt, MC)
    _, d1, _ = controller.step(np, off, cross._replace(v_trim=np.float64(0.3)), walk, 1.0, 0.0,
                               dt, MC)
    assert bool(d0.mid_done) and bool(d1.mid_done)  # the crossing happened in both
    assert d1.push > d0.push


def test_descriptors_same_in_mjx(runner, default_params):
    from mujoco import mjx

    m, d, mc, _ = _mid_walk_data(runner, default_params, 0.7)
    mujoco.mj_forward(m, d)
    o_np = descriptors.observe(np, mc, d)
    # one jitted program (op by op, mjx.forward dispatched hundreds of small compiles: 50 s)
    o_j = jax.jit(lambda mx, dx: descriptors.observe(jnp, mc, mjx.forward(mx, dx)))(
        mjx.put_model(m), mjx.put_data(m, d))
    for a, b in zip(o_np, o_j, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=2e-4)
    # CoM velocity from cvel equals the finite difference of the CoM
    c0 = d.subtree_com[mc.torso_body_id].copy()
    v = o_np.com_vel
    d2 = mujoco.MjData(m)
    d2.qpos[:] = d.qpos + 1e-6 * d.qvel
    mujoco.mj_forward(m, d2)
    fd = (d2.subtree_com[mc.torso_body_id] - c0) / 1e-6
    np.testing.assert_allclose([fd[0], fd[2]], v, atol=1e-4)


def test_ip_decision_deadbeat_in_ip_model(default_params):
    """Analytic foot placement (fp_gain 1): in the IP model a disturbed omega returns to omega*."""
    from mjx_walk import ip

    leg, mass, v = np.array(0.88), 30.0, np.array(1.0)
    p = dict(P.at_command(np, default_params, v, np.array(0.0)), fp_gain=np.array(1.0))
    th_s, w_s, p_s = controller.nominal(np, p, v, np.array(0.0), leg, mass)
    w = 1.3 * w_s
    for _ in range(3):
        th, push = controller.ip_decision(np, p, np.array(w), v, np.array(0.0), leg, mass)
        w, ok = ip.step_map(w, th, push, leg=float(leg), mass=mass)
        assert ok
    assert abs(w - w_s) < 0.05 * w_s


def test_parameter_vector_round_trip(default_params):
    flat = P.flatten(default_params)
    back = P.unflatten(np, flat, default_params)
    for k in P.NAMES:
        np.testing.assert_array_equal(back[k], default_params[k])
    lo, hi = P.flat_bounds()
    assert np.all(lo <= flat) and np.all(flat <= hi)


def test_shipped_policy_walks_at_the_papers_speed(runner):
    """checkpoints/default.npz from rest at 0.65 m/s: no fall, speed within 10 % by step 4,
    near-straight stance knee (the paper's claims)."""
    from mjx_walk import policy_io
    from mjx_walk.cli import DEFAULT_POLICY

    params, meta, kind = policy_io.load_policy(DEFAULT_POLICY)
    assert kind == "descriptive"
    s, _, _ = runner.run(params, scenario.make(0.65, 0.0, None, "rest"), 20.0)
    assert not bool(s["fell"])
    assert abs(float(s["mean_speed"]) - 0.65) <= 0.065
    assert 0 <= int(s["steps_to_speed"]) <= 3
    assert float(s["mean_stance_knee_deg"]) < 15.0


def test_shipped_policy_absorbs_the_papers_push(runner):
    """100 N for 0.2 s at 5 s while walking at 0.65 m/s: no fall, back in band within 3 steps."""
    from mjx_walk import policy_io
    from mjx_walk.cli import DEFAULT_POLICY

    params, _, _ = policy_io.load_policy(DEFAULT_POLICY)
    s, _, _ = runner.run(params, scenario.make(0.65, 0.0, (100.0, 0.2, 5.0), "rest"), 12.0)
    assert not bool(s["fell"])
    assert float(s["peak_speed"]) > 0.9  # the push really disturbed the gait
    assert 0 <= int(s["recovery_steps"]) <= 3
