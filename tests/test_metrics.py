"""Metric definitions on synthetic trajectories."""

import numpy as np
import pytest

from mjx_walk import metrics


def _acc(td_times, td_com, com_x0=0.0, duration=10.0, work=0.0, fell=False, fall_time=-1.0):
    a = metrics.init(np, np.float64(com_x0), duration)
    n = len(td_times)
    tt = np.zeros(metrics.MAX_STEPS)
    tc = np.zeros(metrics.MAX_STEPS)
    tt[:n], tc[:n] = td_times, td_com
    return a._replace(n_td=np.asarray(n), td_time=tt, td_com=tc, td_foot=tc,
                      com_x=np.float64(td_com[-1]), t=np.float64(duration), work=np.float64(work),
                      fell=np.asarray(fell), fall_time=np.float64(fall_time),
                      com_mark=np.float64(td_com[-1] - 5.0 * 0.65))


def test_steps_to_speed_and_recovery():
    # step speeds: 0.2, 0.4, 0.6, 0.65, 0.65, 0.65, (push) 1.2, 0.9, 0.66, 0.64, 0.65, 0.65
    speeds = [0.2, 0.4, 0.6, 0.65, 0.65, 0.65, 1.2, 0.9, 0.66, 0.64, 0.65, 0.65]
    t = np.arange(1, len(speeds) + 1) * 0.5
    x = np.cumsum(np.array(speeds) * 0.5)
    acc = _acc(t, x)
    v, valid = metrics.step_speeds(np, acc)
    np.testing.assert_allclose(v[: len(speeds)], speeds)
    s = metrics.summarize(np, acc, speed_cmd=0.65, push_start=3.1, push_force=100.0,
                          total_mass=30.0)
    # 0.6 is within 10 % of 0.65: first run of three in-band steps starts at step 2
    assert int(s["steps_to_speed"]) == 2
    # push starts at 3.1 s: first step ending after it is index 6 (t = 3.5); back in band from 8
    assert int(s["recovery_steps"]) == 2


def test_never_reaches_speed():
    t = np.arange(1, 8) * 0.5
    x = np.cumsum(np.full(7, 0.3) * 0.5)
    s = metrics.summarize(np, _acc(t, x), speed_cmd=0.65, push_start=1e9, push_force=0.0,
                          total_mass=30.0)
    assert int(s["steps_to_speed"]) == -1
    assert int(s["recovery_steps"]) == -1


def test_cost_of_transport():
    t = np.array([1.0, 2.0])
    x = np.array([1.0, 2.0])
    s = metrics.summarize(np, _acc(t, x, work=58.86), speed_cmd=1.0, push_start=1e9,
                          push_force=0.0, total_mass=30.0)
    np.testing.assert_allclose(s["cost_of_transport"], 58.86 / (30 * 9.81 * 2.0))


def test_update_accumulates_and_freezes_after_fall():
    a = metrics.init(np, np.float64(0.0), 2.0)
    kw = dict(dt=0.1, v_fw=1.0, foothold=0.3, ctrl=np.ones(6) * 10, qd_act=np.ones(6),
              stance_knee=0.1, flight=False, push_start=1e9)
    a = metrics.update(np, a, t=0.1, com_x=0.1, fell_now=False, touchdown=True, **kw)
    a = metrics.update(np, a, t=0.2, com_x=0.2, fell_now=True, touchdown=True, **kw)
    a = metrics.update(np, a, t=0.3, com_x=0.3, fell_now=False, touchdown=True, **kw)
    assert int(a.n_td) == 1 and bool(a.fell)
    np.testing.assert_allclose(a.fall_time, 0.2)
    np.testing.assert_allclose(a.com_x, 0.1)
    np.testing.assert_allclose(a.work, 6 * 10 * 1 * 0.1)


def test_cadence_and_step_length_over_the_last_5_s():
    """Touchdowns every 0.5 s with 0.3 m between footholds, in a 10 s run: the window (5..10 s]
    holds 10 touchdowns -> 2.0 steps/s and 0.3 m steps; a gait with 0.25 s steps has twice the
    cadence."""
    t = np.arange(1, 21) * 0.5
    x = 0.3 * np.arange(1, 21)
    s = metrics.summarize(np, _acc(t, x), speed_cmd=0.6, push_start=1e9, push_force=0.0,
                          total_mass=30.0)
    assert float(s["cadence_steps_per_s"]) == 2.0
    assert abs(float(s["mean_step_length_m"]) - 0.3) < 1e-9
    t2 = np.arange(1, 41) * 0.25
    s2 = metrics.summarize(np, _acc(t2, 0.15 * np.arange(1, 41)), speed_cmd=0.6, push_start=1e9,
                           push_force=0.0, total_mass=30.0)
    assert float(s2["cadence_steps_per_s"]) == 4.0
    assert abs(float(s2["mean_step_length_m"]) - 0.15) < 1e-9


def test_peak_speed_is_taken_in_the_push_direction():
    """Forward push: the largest forward speed in the window; backward push: the most negative
    (here the robot is pushed back to -0.3 m/s while walking at 0.6)."""
    speeds = [0.6, 0.9, 1.2, 0.8, -0.3, 0.4, 0.6]
    for sign, want in ((1.0, 1.2), (-1.0, -0.3)):
        a = metrics.init(np, np.float64(0.0), 10.0)
        for k, v in enumerate(speeds):
            a = metrics.update(
                np, a, t=np.float64(2.0 + 0.1 * k), dt=0.1, com_x=np.float64(0.0),
                v_fw=np.float64(v), fell_now=np.bool_(False), touchdown=np.bool_(False),
                foothold=np.float64(0.0), ctrl=np.zeros(6), qd_act=np.zeros(6),
                stance_knee=np.float64(0.0), flight=np.bool_(False), push_start=2.0,
                push_sign=sign)
        s = metrics.summarize(np, a, speed_cmd=0.6, push_start=2.0, push_force=100.0 * sign,
                              total_mass=30.0)
        assert float(s["peak_speed"]) == want


def test_acceptance_bounds():
    ok = dict(fell=False, speed_cmd=1.0, mean_speed=0.95, mean_stance_knee_deg=9.0,
              cadence_steps_per_s=2.2)
    assert metrics.acceptance(ok)
    for change in (dict(fell=True), dict(mean_speed=0.85), dict(mean_speed=1.15),
                   dict(mean_stance_knee_deg=12.0), dict(cadence_steps_per_s=2.8)):
        assert not metrics.acceptance(dict(ok, **change)), change


def test_fitness_terms_on_synthetic_metrics():
    """Each new term penalises exactly the gait fault it names, and nothing else."""
    from mjx_walk.optim import fitness as F

    good = dict(fell=np.array([False]), fall_time_s=np.array([-1.0]),
                mean_speed=np.array([1.0]), cost_of_transport=np.array([0.3]),
                mean_stance_knee_deg=np.array([5.0]), cadence_steps_per_s=np.array([2.0]),
                torque_use=np.array([0.05]), torque_chatter=np.array([0.02]))
    base = F.terms(good, np.array([1.0]), 8.0)
    assert float(base["knee"][0]) == 0.0 and float(base["cadence"][0]) == 0.0
    assert float(base["speed_ok"][0]) == 1.0 and float(base["accepted"][0]) == 1.0
    crouch = F.terms(dict(good, mean_stance_knee_deg=np.array([28.0])), np.array([1.0]), 8.0)
    assert float(crouch["knee"][0]) == -(28.0 - F.KNEE_OK_DEG) / 10.0
    assert {k for k in base if float(crouch[k][0]) != float(base[k][0])} == {"knee", "accepted"}
    shuffle = F.terms(dict(good, cadence_steps_per_s=np.array([4.3])), np.array([1.0]), 8.0)
    assert abs(float(shuffle["cadence"][0]) + (4.3 - F.CADENCE_OK)) < 1e-9
    assert {k for k in base if float(shuffle[k][0]) != float(base[k][0])} == {
        "cadence", "accepted", "human_cadence"}
    assert float(base["human_cadence"][0]) == pytest.approx(-abs(2.0 - 1.65))
    slow = F.terms(dict(good, mean_speed=np.array([0.85])), np.array([1.0]), 8.0)
    assert float(slow["speed_ok"][0]) == 0.0 and abs(float(slow["speed"][0]) - 0.85) < 1e-9
    fell = F.terms(dict(good, fell=np.array([True]), fall_time_s=np.array([2.0])),
                   np.array([1.0]), 8.0)
    assert float(fell["survival"][0]) == 0.25 and float(fell["speed_ok"][0]) == 0.0
    assert float(base["smooth"][0]) == 0.0
    chatter = F.terms(dict(good, torque_chatter=np.array([0.13])), np.array([1.0]), 8.0)
    assert float(chatter["smooth"][0]) == pytest.approx(-(0.13 - F.CHATTER_OK) / 0.1)
    assert {k for k in base if float(chatter[k][0]) != float(base[k][0])} == {"smooth"}
    total, means = F.aggregate(base, F.DEFAULT_WEIGHTS)
    assert set(means) == set(F.DEFAULT_WEIGHTS)


def test_speed_error_is_the_acceptance_bound():
    # one definition: relative to the command; acceptance's 10 % band is on the same number
    assert metrics.speed_error(np, 0.5, 0.4) == pytest.approx(0.25)
    assert metrics.speed_error(np, 0.3, 0.4) == pytest.approx(0.25)
    base = dict(fell=False, speed_cmd=1.0, mean_stance_knee_deg=5.0, cadence_steps_per_s=2.0)
    assert metrics.acceptance(dict(base, mean_speed=0.905))
    assert not metrics.acceptance(dict(base, mean_speed=0.895))
    assert not metrics.acceptance(dict(base, mean_speed=1.105))


def test_torque_chatter_is_the_rms_change_per_control_period():
    """A constant torque has no chatter (the jump from zero at the start is not counted); a
    torque that alternates +-a about a constant every period has chatter 2a / tau_max."""
    lim = metrics.TAU_MAX

    def run(torques):
        a = metrics.init(np, np.float64(0.0), 1.0)
        for k, tau in enumerate(torques):
            a = metrics.update(
                np, a, t=np.float64(0.004 * (k + 1)), dt=0.004, com_x=np.float64(0.0),
                v_fw=np.float64(0.0), fell_now=np.bool_(False), touchdown=np.bool_(False),
                foothold=np.float64(0.0), ctrl=tau, qd_act=np.zeros(6),
                stance_knee=np.float64(0.0), flight=np.bool_(False), push_start=1e9)
        return float(metrics.summarize(np, a, speed_cmd=0.6, push_start=1e9, push_force=0.0,
                                       total_mass=30.0)["torque_chatter"])

    const = 0.5 * lim
    assert run([const] * 50) == 0.0
    amp = 0.05 * lim
    alt = [const + (amp if k % 2 else -amp) for k in range(50)]
    assert run(alt) == pytest.approx(0.1)
    # Only the joints that jump count, averaged over the six.
    one = [const + np.eye(6)[0] * (amp if k % 2 else -amp) for k in range(50)]
    assert run(one) == pytest.approx(0.1 / np.sqrt(6))
