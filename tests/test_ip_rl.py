"""PPO on the IP MDP end to end (tiny): files, learning beyond random, deterministic resume, and
the learned table on the robot (plain MuJoCo)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from mjx_walk import cpu, policy_io, scenario
from mjx_walk import params as P
from mjx_walk.optim import ip_rl

TINY = {
    "segments": 2,
    "timesteps_per_segment": 40_960,
    "ppo": {"num_envs": 64, "batch_size": 64},
    "dp": {"n_omega": 161, "n_theta": 41, "n_push": 41},
    "eval": {"omega0_factors": [0.75, 1.25], "horizon": 60},
}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ip") / "run"
    report = ip_rl.train_ip(out, config=TINY, seed=0, quick=True, progress=False)
    return out, report


def test_env_steps_and_shapes():
    import jax

    env = ip_rl.IPStepEnv(ip_rl.default_config(quick=True))
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert s.obs.shape == (env.observation_size,) == (3,)
    # action 0 is the nominal steady gait of v_des; the action box still spans the whole bounds
    v = np.array([0.2, 1.1, 2.0])
    gait = ip_rl.NominalGait(ip_rl.default_config(quick=True))
    th0, p0 = env.to_ip(np.zeros((3, 2)), v)
    np.testing.assert_allclose(th0, gait(v)[1])
    np.testing.assert_allclose(p0, gait(v)[2])
    b = ip_rl.ip.ActionBounds()
    lo, hi = env.to_ip(-np.ones((3, 2)), v), env.to_ip(np.ones((3, 2)), v)
    np.testing.assert_allclose(lo, [[b.theta_min] * 3, [0.0] * 3])
    np.testing.assert_allclose(hi, [[b.theta_max] * 3, [b.push_max] * 3])
    s2 = jax.jit(env.step)(s, jax.numpy.zeros(2))
    assert s2.reward.shape == () and s2.done.shape == ()


def test_train_ip_writes_files_and_learns(tiny_run):
    out, report = tiny_run
    for name in ["config.json", "metrics.csv", "report.json", "ip_tables.npz", "ip_policy.png",
                 "ip_value.png", "ip_recovery.png"]:
        assert (out / name).exists(), name
    assert len(list((out / "checkpoints").iterdir())) == 2
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert len(rows) == 2
    assert {"iteration", "fitness_best", "fitness_mean", "env_steps", "wall_s"} <= set(rows[0])
    z = np.load(out / "ip_tables.npz", allow_pickle=False)
    for k in ["theta_table", "push_table", "dp_theta_table", "dp_push_table"]:
        assert z[k].shape == P.IP_TABLE_SHAPE_V2 == (10, 32) and np.isfinite(z[k]).all()
    assert "slope_deg" not in z.files  # the paper's MDP has no slope
    assert json.loads((out / "report.json").read_text())["rl_return"] == report["rl_return"]
    # learning: a clear margin over the random policy (which falls within a few steps)
    assert report["rl_return"] > report["random_return"] + 3.0
    assert 0.0 < report["ratio"] < 1.05


def test_resume_matches_uninterrupted(tiny_run, tmp_path):
    out, report = tiny_run
    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    shutil.rmtree(sorted((cut / "checkpoints").iterdir())[-1])  # killed during segment 2
    (cut / "report.json").unlink()
    resumed = ip_rl.train_ip(cut, config=TINY, seed=0, quick=True, resume=True, progress=False)
    np.testing.assert_allclose(resumed["rl_return"], report["rl_return"], rtol=1e-6)
    # the run-folder convention of every train-* command: another config or seed is refused
    saved = (cut / "config.json").read_text()
    with pytest.raises(ValueError, match="--resume"):
        ip_rl.train_ip(cut, config=dict(TINY, segments=3), seed=0, quick=True, resume=True,
                       progress=False)
    from mjx_walk import cli

    assert cli.main(["train-ip", "--quick", "--out", str(cut), "--seed", "1", "--resume"]) == 2
    assert (cut / "config.json").read_text() == saved  # nothing already written is lost


@pytest.fixture(scope="module")
def robot_run(tmp_path_factory):
    """The same tiny PPO run on the MDP around the shipped policy's own nominal gait."""
    out = tmp_path_factory.mktemp("ip_robot") / "run"
    cfg = dict(TINY, target_gait={"policy": str(policy_io.SHIPPED)})
    report = ip_rl.train_ip(out, config=cfg, seed=0, quick=True, progress=False)
    return out, report


@pytest.fixture(scope="module")
def uphill_run(tmp_path_factory):
    """The same around the shipped policy's nominal on the +10 deg slope knot."""
    out = tmp_path_factory.mktemp("ip_robot_up") / "run"
    cfg = dict(TINY, target_gait={"policy": str(policy_io.SHIPPED), "slope_deg": 10.0})
    ip_rl.train_ip(out, config=cfg, seed=0, quick=True, progress=False)
    return out


def _walk_table(tables, speed: float, prefix: str = "", slope_deg: float = 0.0) -> dict:
    """``speed`` (m/s) from rest on ``slope_deg``, 10 s on the CPU runner: the shipped policy with
    ip_mode 1 and foot-placement tables: ``tables`` an ip_tables.npz (``prefix`` "" the RL
    policy's, "dp_" the DP's; its (v_des, omega) tables on every slope knot) or a pair of
    slope-axis tables ``params.IP_TABLE_SHAPE``."""
    base, _, _ = policy_io.load_policy(policy_io.SHIPPED)
    if isinstance(tables, tuple):
        th, pu = tables
    else:
        with np.load(tables, allow_pickle=False) as z:
            th, pu = (P.ip_tables_by_slope([z[prefix + k]] * P.NS)
                      for k in ("theta_table", "push_table"))
    pol = dict(base, ip_mode=np.array(1.0), ip_theta_table=th, ip_push_table=pu)
    out, _ = cpu.replay_json(cpu.Runner(), pol, scenario.make(speed, slope_deg, None, "rest"),
                             10.0, policy="test")
    return out


def test_learned_table_walks_on_the_robot(robot_run, tiny_run, uphill_run):
    """The table learned around the robot's nominal walks 0.65 and 1.0 m/s from rest within
    10 %; the optimum of the paper's MDP (its DP table, which PPO approaches: 0.96 of its
    return), around the IP's own longer-stepping gait, does not: it falls at 1.0 m/s (and walks
    0.51-0.61 m/s at 0.65, depending on the DP grid). With the slope axis (the flat run's tables
    on the -10 and 0 deg knots, the +10 deg run's on +10 deg) the learned tables also walk
    1.0 m/s up +10 deg within 10 %, where the flat table on every slope (what a file without the
    slope axis held) falls or walks clearly slower."""
    out, report = robot_run
    assert report["target"] == str(policy_io.SHIPPED)
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert len(cfg["target_gait"]["step_angle"]) == 10  # resolved: the run rebuilds from config
    old_ok = []
    for v in (0.65, 1.0):
        r = _walk_table(out / "ip_tables.npz", v)
        assert not r["fell"] and r["speed_error"] < 0.10, (v, r["mean_speed"])
        old = _walk_table(tiny_run[0] / "ip_tables.npz", v, "dp_")
        old_ok.append(not old["fell"] and old["speed_error"] < 0.10)
    assert not all(old_ok)
    with (np.load(out / "ip_tables.npz", allow_pickle=False) as zf,
          np.load(uphill_run / "ip_tables.npz", allow_pickle=False) as zu):
        assert float(zf["slope_deg"]) == 0.0 and float(zu["slope_deg"]) == 10.0
        sloped = tuple(P.ip_tables_by_slope([zf[k], zf[k], zu[k]])
                       for k in ("theta_table", "push_table"))
    r = _walk_table(sloped, 1.0, slope_deg=10.0)
    assert not r["fell"] and r["speed_error"] < 0.10, r["mean_speed"]
    # the flat table on every slope (what a file without the slope axis held) does worse there:
    # it falls or misses the speed by more (with the 2026-12-14 policy it fell; the 1.0 m/s flat
    # knot's longer step of 2026-12-15 lets it walk, slowly)
    flat = _walk_table(out / "ip_tables.npz", 1.0, slope_deg=10.0)
    print("uphill 1.0 m/s: slope-axis", r["mean_speed"], "flat table", flat["mean_speed"],
          flat["fell"])
    assert flat["fell"] or flat["speed_error"] > r["speed_error"] + 0.02
