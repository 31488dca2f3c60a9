"""``mjx-walk tune``: the quick chain (2 speeds x 1 slope: a knot sweep, then validation) on the
CPU beats its start on its own validation, a run stopped mid-stage and resumed ends with the same
policy, and robot files change the model or exit 2. The quick run compiles two rollouts once per
session (the sweep's regions layout and the padded score/validation batch)."""

import json

import numpy as np
import pytest

from mjx_walk import cli, model
from mjx_walk.optim import tune
from mjx_walk.policy_io import load_policy


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "quick"
    assert cli.main(["tune", "--quick", "--out", str(out)]) == 0
    return out


def test_quick_tune_beats_its_start_on_its_own_validation(quick_run):
    """From the hand-set defaults (no run of the quick grid accepted) the sweep finds a
    straight-knee gait at 0.6 m/s: at least 3 of the 8 grid runs (both starts, 2 seeds) are
    accepted more than the start's (measured here: 0 -> 4), and the fresh runs near that cell do
    no worse."""
    v = json.loads((quick_run / "validation.json").read_text())
    assert v["grid"]["runs"] == 8 and v["heldout"]["runs"] == 4
    assert v["grid"]["accepted"] >= v["base"]["grid"]["accepted"] + 3, v
    assert v["heldout"]["accepted"] >= v["base"]["heldout"]["accepted"]
    recs = [json.loads(x) for x in (quick_run / "stages.jsonl").read_text().splitlines()]
    assert [r["stage"] for r in recs] == ["sweep_gait", "validate"]
    for r in recs:
        assert r["env_steps"] > 0 and r["wall_s"] > 0 and r["device"].startswith("cpu")
        assert set(r["score_before"]) == {"runs", "accepted", "within_speed", "no_fall"}
    assert recs[0]["score_after"]["accepted"] > recs[0]["score_before"]["accepted"]
    p, meta, _ = load_policy(quick_run / "policy.npz")
    assert meta["tune"]["base"] == "defaults" and len(meta["tune"]["stages"]) == 2
    base = load_policy(quick_run / "base.npz")[0]
    moved = [k for k in p if not np.array_equal(p[k], base[k])]
    assert moved and set(moved) <= {"step_angle", "sw_knee", "st_knee"}


def test_tune_stopped_mid_stage_resumes_to_the_same_result(quick_run, tmp_path):
    """A time budget stops the sweep after its first chunk (one knot); ``--resume`` finishes the
    chain: the same policy, bit for bit, and the same validation counts as the run that never
    stopped."""
    out = tmp_path / "stopped"
    cfg = tune.resolve_config(None, quick=True)
    r = tune.tune(out, config=cfg, time_budget_s=1e-3, progress=False)
    assert not r["finished"] and not (out / "policy.npz").exists()
    assert len(json.loads((out / "stages" / "sweep_gait" / "picks.json").read_text())) == 1
    assert cli.main(["tune", "--quick", "--out", str(out), "--resume"]) == 0
    a, b = load_policy(quick_run / "policy.npz")[0], load_policy(out / "policy.npz")[0]
    assert all(np.array_equal(a[k], b[k]) for k in a)
    va, vb = (json.loads((d / "validation.json").read_text()) for d in (quick_run, out))
    assert va["grid"]["accepted"] == vb["grid"]["accepted"]
    assert va["heldout"]["accepted"] == vb["heldout"]["accepted"]
    # another config into the same folder is refused, not mixed in; --resume alone takes the
    # folder's own config (the finished chain: nothing left to run)
    assert cli.main(["tune", "--out", str(out), "--resume", "--config", "paper"]) == 2
    assert cli.main(["tune", "--out", str(out), "--resume"]) == 0


def test_robot_overrides_change_the_model_and_its_constants():
    heavy = model.spec_from_overrides({"total_mass": 36.0})
    long_legs = model.spec_from_overrides({"thigh_length": 0.425, "shank_length": 0.425,
                                           "ankle_torque": 60.0})
    base = model.RobotSpec()
    m0, mh, ml = (model.load_model(s) for s in (None, heavy, long_legs))
    assert m0.body_mass.sum() == pytest.approx(30.0)
    assert mh.body_mass.sum() == pytest.approx(36.0)
    trunk = m0.body("torso").id
    assert mh.body_mass[trunk] - m0.body_mass[trunk] == pytest.approx(6.0)  # all in the trunk
    assert len({model.model_hash(s) for s in (base, heavy, long_legs)}) == 3
    assert long_legs.leg_length == pytest.approx(base.leg_length + 0.11)
    assert long_legs.ip_leg_length > base.ip_leg_length + 0.05
    assert long_legs.torque_limits[2] == 60.0 and heavy.torque_limits == base.torque_limits
    assert model.model_consts(mh, heavy).total_mass == pytest.approx(36.0)


@pytest.mark.parametrize("text,msg", [
    ('{"tail_length": 1.0}', "unknown fields"),
    ('{"total_mass": "heavy"}', "must be a number"),
    ('{"total_mass": -3}', "must be > 0"),
    ('[1, 2]', "JSON object"),
    ('{"total_mass": 36', "not a readable JSON"),
])
def test_bad_robot_files_exit_2(tmp_path, capsys, text, msg):
    f = tmp_path / "robot.json"
    f.write_text(text)
    assert cli.main(["tune", "--quick", "--robot", str(f), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()  # nothing written before the input is checked


def test_non_finite_robot_value_is_refused():
    with pytest.raises(ValueError, match="finite"):
        model.spec_from_overrides({"total_mass": float("nan")})


def test_bad_tune_configs_exit_2(tmp_path, capsys):
    for cfg in ({"stages": [{"name": "a", "kind": "dance"}]},
                {"grid": {"speeds": [0.0], "slopes_deg": [0.0]}},
                {"stages": [{"name": "a", "kind": "knot_sweep", "values": {"vel_gain": [1]},
                             "starts": ["walking"], "seeds": 1, "duration": 2.0}]}):
        f = tmp_path / "c.json"
        f.write_text(json.dumps(cfg))
        assert cli.main(["tune", "--config", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "--config" in capsys.readouterr().err


def test_ip_tables_stage_learns_per_slope_knot_for_the_robots_ip(tmp_path, monkeypatch):
    """The ip_tables stage: one train-ip run per slope knot around the policy's own gait there,
    on the IP of the robot's leg and mass; its tables (RL or DP) become the policy's slope axis
    (ip_mode 1); knots already trained are not retrained, and a spent budget stops before one.
    train-ip itself (PPO vs the DP optimum) is tested in test_ip_rl; here it is replaced by a
    stand-in that writes what train-ip writes."""
    from types import SimpleNamespace

    from mjx_walk import params as P
    from mjx_walk.optim import ip_rl

    calls = []

    def fake_train_ip(run, *, config, seed, resume, progress):
        run.mkdir(parents=True, exist_ok=True)
        s = config["target_gait"]["slope_deg"]
        k = len(calls)
        calls.append(config)
        np.savez(run / "ip_tables.npz", theta_table=np.full(P.IP_TABLE_SHAPE_V2, 0.1 + k),
                 push_table=np.full(P.IP_TABLE_SHAPE_V2, 1.0 + k),
                 dp_theta_table=np.full(P.IP_TABLE_SHAPE_V2, 0.5 + k),
                 dp_push_table=np.full(P.IP_TABLE_SHAPE_V2, 5.0 + k), slope_deg=np.float64(s))
        (run / "report.json").write_text(json.dumps({"ratio": 0.95, "env_steps": 1000}))

    monkeypatch.setattr(ip_rl, "train_ip", fake_train_ip)
    heavy = model.spec_from_overrides({"total_mass": 36.0})
    ctx = tune.Context(tune.resolve_config("quick"), tmp_path, sim=SimpleNamespace(spec=heavy),
                       progress=False)
    params = P.default_params()
    st = {"name": "ip", "kind": "ip_tables", "quick": True, "ip_rl": {"segments": 2}}
    # a budget already spent: nothing trained, the stage not finished
    assert not tune.stage_ip_tables(ctx, params, st, tmp_path / "ip", 0.0).finished and not calls
    res = tune.stage_ip_tables(ctx, params, st, tmp_path / "ip", None)
    assert res.finished and len(calls) == P.NS
    assert [c["target_gait"]["slope_deg"] for c in calls] == list(P.SLOPE_KNOTS_DEG)
    for c in calls:
        assert c["ip"]["leg"] == heavy.ip_leg_length and c["ip"]["mass"] == 36.0
        assert c["segments"] == 2  # the stage's train-ip overrides
        np.testing.assert_array_equal(c["target_gait"]["step_angle"], params["step_angle"])
    out = res.params
    assert float(out["ip_mode"]) == 1.0 and out["ip_theta_table"].shape == P.IP_TABLE_SHAPE
    for j in range(P.NS):  # knot j's RL table on slope axis j
        np.testing.assert_array_equal(out["ip_theta_table"][:, j, :], 0.1 + j)
        np.testing.assert_array_equal(out["ip_push_table"][:, j, :], 1.0 + j)
    assert res.info["rl_over_dp_return"] == [0.95] * P.NS
    dp = tune.stage_ip_tables(ctx, params, dict(st, method="dp"), tmp_path / "ip", None)
    assert len(calls) == P.NS  # trained once: the runs are read back
    np.testing.assert_array_equal(dp.params["ip_theta_table"][:, 2, :], 0.5 + 2)
