"""Tests of the prescriptive baseline (LIPM foot-placement MPC + task-space QP)."""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mjx_walk import cpu, episode, scenario
from mjx_walk import model as robot
from mjx_walk.baseline import LipmAgent, lipm, tsc

warnings.filterwarnings("ignore", module="qpsolvers")
ROOT = Path(__file__).resolve().parent.parent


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


@pytest.mark.parametrize("start", ["rest", "walking"])
def test_agent_walks_10s(start: str) -> None:
    """10 s at 0.65 m/s without a fall, at the commanded speed (within 15 %) and stepping.

    Replaces a distance check (> 0.5 m in 5 s) that a baseline shuffling at 0.1 m/s passed.
    """
    runner = cpu.Runner()
    v, dur = 0.65, 10.0
    summary, _, _ = runner.run(LipmAgent(runner.m), scenario.make(v, 0.0, start=start), dur)
    assert not bool(summary["fell"]), f"fell at {float(summary['fall_time_s']):.2f} s"
    speed = float(summary["mean_speed"])  # last 5 s, along the ground
    assert abs(speed - v) / v <= 0.15, f"mean speed {speed:.3f} m/s for {v} m/s"
    assert float(summary["distance"]) >= 0.7 * v * dur
    assert 1.5 <= float(summary["cadence_steps_per_s"]) <= 4.0


def _compare_module():
    spec = importlib.util.spec_from_file_location("compare_baseline", ROOT / "experiments"
                                                  / "compare_baseline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_compare_script_subgrid_writes_every_key(tmp_path: Path) -> None:
    """The comparison on a two-speed sub-grid (short runs, one push per direction): one row per
    (controller, speed, slope) with every key, and the Markdown and figure beside the JSON."""
    mod = _compare_module()
    out = tmp_path / "cmp"
    rc = mod.main(["--out", str(out), "--speeds", "0.4,0.65", "--slopes", "0",
                   "--duration", "2.5", "--push-run", "2.5", "--push-start", "1.5",
                   "--bisect-iters", "0", "--max-impulse", "2"])
    assert rc == 0
    rows = json.loads(out.with_suffix(".json").read_text())["rows"]
    got = {(r["controller"], r["speed_cmd"], r["slope_deg"]) for r in rows}
    assert got == {(c, v, 0.0) for c in ("descriptive", "lipm") for v in (0.4, 0.65)}
    for r in rows:
        assert set(mod.KEYS) <= set(r), set(mod.KEYS) - set(r)
        assert r["walks"], r
        for k in mod.KEYS[3:]:
            assert r[k] is not None and np.isfinite(r[k]), (k, r)
    assert out.with_suffix(".md").read_text().count("| lipm |") == 3  # 2 speeds + the slope table
    assert out.with_suffix(".png").stat().st_size > 10_000
    # re-measure one side (a new policy): the other controller's rows are kept as they were;
    # on another grid --keep-others refuses
    lipm_before = [r for r in rows if r["controller"] == "lipm"]
    desc_before = [r for r in rows if r["controller"] == "descriptive"]
    flags = ["--out", str(out), "--slopes", "0", "--duration", "2.5", "--push-run", "2.5",
             "--push-start", "1.5", "--bisect-iters", "0", "--max-impulse", "1",
             "--controllers", "descriptive", "--keep-others"]
    assert mod.main(flags + ["--speeds", "0.4,0.65"]) == 0
    rows2 = json.loads(out.with_suffix(".json").read_text())["rows"]
    assert [r for r in rows2 if r["controller"] == "lipm"] == lipm_before
    desc = [r for r in rows2 if r["controller"] == "descriptive"]
    assert [r["speed_cmd"] for r in desc] == [r["speed_cmd"] for r in desc_before]
    # re-measured: the push search now tops out at 1 N s (it was 2)
    assert [r["max_push_forward_ns"] for r in desc_before] == [2.0, 2.0]
    assert [r["max_push_forward_ns"] for r in desc] == [1.0, 1.0]
    assert mod.main(flags + ["--speeds", "0.4", "--slope-speed", "0.4"]) == 2


def test_compare_script_bad_input_exits_2(capsys: pytest.CaptureFixture) -> None:
    mod = _compare_module()
    assert mod.main(["--speeds", "0,0.65"]) == 2
    assert mod.main(["--speeds", "0.4,nan"]) == 2
    assert mod.main(["--controllers", "lipm,ppo"]) == 2
    with pytest.raises(SystemExit) as e:
        mod.main(["--workers", "two"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("compare_baseline:") for line in err)
