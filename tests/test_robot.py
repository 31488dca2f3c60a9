"""Another robot (``--robot``): every constant the controller and the descriptors use comes from
its spec, and the commands run it (deterministic checks, far from any basin edge)."""

import json

import numpy as np
import pytest

from mjx_walk import cli, controller, cpu, descriptors, episode, policy_io, scenario
from mjx_walk import model as robot

LONG_LEGS = {"thigh_length": 0.425, "shank_length": 0.425, "ankle_torque": 60.0}


@pytest.fixture(scope="module")
def long_legs():
    spec = robot.spec_from_overrides(LONG_LEGS)
    return spec, robot.model_consts(robot.load_model(spec), spec)


def test_shipped_robot_files_parse_to_their_specs():
    root = robot.MODEL_DIR / "robots"
    heavy = robot.spec_from_overrides(json.loads((root / "heavy.json").read_text()))
    legs = robot.spec_from_overrides(json.loads((root / "long_legs.json").read_text()))
    assert heavy.total_mass == 36.0 and heavy.torque_limits == robot.RobotSpec().torque_limits
    assert (legs.thigh_length, legs.shank_length, legs.ankle_torque) == (0.425, 0.425, 60.0)


def test_model_consts_carry_the_spec(long_legs):
    spec, mc = long_legs
    base = robot.model_consts(robot.load_model())
    assert (mc.thigh_length, mc.shank_length) == (0.425, 0.425)
    assert mc.leg_length == pytest.approx(0.91)
    np.testing.assert_array_equal(mc.torque_limit, [120, 120, 60, 120, 120, 60])
    np.testing.assert_array_equal(base.torque_limit, [120, 120, 80, 120, 120, 80])
    # the shipped robot's foot levers are the controller's old constants, exactly
    assert controller.cop_levers(base) == (0.15, 0.04)


def _mid_walk(runner, params):
    scn = scenario.make(1.0, 0.0, None, "walking")
    runner.run(params, scn, 1.3)
    d, mc = runner.d, runner.mc
    pc = episode.policy_at(np, params, scn)
    cs, _ = episode.start(np, pc, mc, d, scn, 5.0)
    obs = descriptors.observe(np, mc, d)
    # right leg in stance, 0.2 s into the step (as test_controller's numpy-vs-jax check)
    cs = cs._replace(stance=np.asarray(1), t_step=np.asarray(0.2), foot_x=obs.ankle[1, 0] - 0.05)
    return obs, pc, cs


def test_controller_clips_to_the_robots_limits_and_swings_its_legs(runner, default_params):
    obs, pc, cs = _mid_walk(runner, default_params)
    base = runner.mc
    u0, _, _ = controller.step(np, pc, cs, obs, 1.0, 0.0, 0.004, base)
    assert 2.0 < np.abs(u0).max() < 119.0  # a real action, below every limit
    weak = robot.model_consts(runner.m, robot.spec_from_overrides(
        {"hip_torque": 2.0, "knee_torque": 2.0, "ankle_torque": 2.0}))
    u1, _, _ = controller.step(np, pc, cs, obs, 1.0, 0.0, 0.004, weak)
    assert np.abs(u1).max() == 2.0  # the clip is the spec's, not the shipped robot's
    # the swing leg's landing pose follows the segment lengths (equal thigh and shank give
    # the same thigh angle at any length: a longer thigh moves it)
    thigh = robot.model_consts(runner.m, robot.spec_from_overrides({"thigh_length": 0.45}))
    u2, _, _ = controller.step(np, pc, cs, obs, 1.0, 0.0, 0.004, thigh)
    assert abs(u2[0] - u0[0]) > 0.5  # the swing (left) hip
    # the stance knee and ankle loops do not care (the stance hip offsets the swing hip)
    np.testing.assert_array_equal(u2[4:], u0[4:])


def test_fall_heights_scale_with_the_leg(long_legs):
    _, mc_l = long_legs
    base = robot.model_consts(robot.load_model())
    obs = descriptors.Obs(
        com=np.array([0.0, 0.6]), com_vel=np.zeros(2), hip=np.array([0.0, 0.48]),
        pitch=np.float64(0.0), pitch_vel=np.float64(0.0), q=np.zeros((2, 3)),
        qd=np.zeros((2, 3)), contact=np.array([True, True]), ankle=np.zeros((2, 2)),
        knee_z=np.array([0.3, 0.3]), head_z=np.float64(0.95), body_clearance=np.float64(0.2))
    # a hip 0.48 m up: standing low on 0.80 m legs, fallen on 0.91 m legs (0.45 x 0.91 / 0.80)
    assert not bool(descriptors.fallen(np, obs, 0.0, base))
    assert bool(descriptors.fallen(np, obs, 0.0, mc_l))


def test_cli_runs_another_robot_and_refuses_the_shipped_policy_on_it(tmp_path, capsys):
    spec = robot.spec_from_overrides(LONG_LEGS)
    rfile = tmp_path / "long_legs.json"
    rfile.write_text(json.dumps(LONG_LEGS))
    params = policy_io.load_policy(policy_io.SHIPPED)[0]
    pol = tmp_path / "ll.npz"
    policy_io.save_policy(pol, params, {"role": "test"}, spec=spec)
    # the shipped policy is the shipped robot's: another robot's model hash refuses it
    assert cli.main(["replay", "--robot", str(rfile), "--duration", "1"]) == 2
    assert "model" in capsys.readouterr().err
    assert cli.main(["replay", "--policy", str(pol), "--duration", "1"]) == 2  # and vice versa
    capsys.readouterr()
    out = tmp_path / "r.json"
    assert cli.main(["replay", "--robot", str(rfile), "--policy", str(pol), "--speed", "1.0",
                     "--start", "walking", "--duration", "3", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    # the same policy on the long-legged robot: it walks, and not as on the shipped one
    walk = scenario.make(1.0, 0.0, None, "walking")
    ref, _ = cpu.replay_json(cpu.Runner(), params, walk, 3.0, policy="")
    assert not r["fell"] and r["steps"] >= 4
    assert r["mean_speed"] != ref["mean_speed"]
    got, _ = cpu.replay_json(cpu.Runner(spec), params, walk, 3.0, policy="")
    assert got["mean_speed"] == r["mean_speed"]  # the CLI ran exactly Runner(spec)
    g = tmp_path / "g.json"
    assert cli.main(["grid", "--robot", str(rfile), "--policy", str(pol), "--speeds", "1.0",
                     "--slopes", "0", "--duration", "3", "--backend", "cpu", "--workers", "1",
                     "--json", str(g)]) == 0
    assert json.loads(g.read_text())[0]["mean_speed"] == pytest.approx(r["mean_speed"])


@pytest.mark.parametrize("name", ["heavy", "long_legs"])
def test_shipped_robot_policies_beat_the_defaults_on_their_robot(name):
    """checkpoints/robots/NAME.npz (tune --config cpu --robot models/robots/NAME.json, the
    2-core CPU) against the hand-set defaults it started from, on its own robot in plain
    MuJoCo: the 10 grid speeds on the level, walking start, 10 s. Measured here (AMD EPYC):
    heavy 9/10 vs 0/10, long_legs 10/10 vs 0/10; asserted with a margin."""
    from mjx_walk import evaluate
    from mjx_walk import params as P

    spec = robot.spec_from_overrides(
        json.loads((robot.MODEL_DIR / "robots" / f"{name}.json").read_text()))
    pol = policy_io.load_policy(f"checkpoints/robots/{name}.npz", spec)
    assert pol.meta["tune"]["robot"] == json.loads(
        (robot.MODEL_DIR / "robots" / f"{name}.json").read_text())
    sw = evaluate.Sweep(speeds=tuple(P.SPEED_KNOTS), slopes_deg=(0.0,), starts=("walking",),
                        seeds=1, duration=10.0)
    tuned = evaluate.summarize(evaluate.run(pol.params, sw, backend="cpu", robot=spec))
    base = evaluate.summarize(evaluate.run(P.default_params(), sw, backend="cpu", robot=spec))
    assert tuned["accepted"] >= 7 and tuned["accepted"] >= base["accepted"] + 5, (tuned, base)
