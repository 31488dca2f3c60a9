"""The command line: JSON keys of replay, bad input exits 2 with one line, grid on 2 x 2."""

import json
import subprocess
import sys

import pytest

from mjx_walk import cli

REPLAY_KEYS = {"speed_cmd", "slope_deg", "duration_s", "backend", "controller", "policy", "fell",
               "fall_time_s", "steps", "touchdown_times_s", "footholds_x", "step_speeds",
               "mean_speed", "steps_to_speed", "push", "cost_of_transport",
               "mean_stance_knee_deg", "sim_s", "wall_s"}


def test_replay_json_plot_snapshots(tmp_path):
    out = tmp_path / "r.json"
    rc = cli.main(["replay", "--duration", "6", "--speed", "1.0", "--push=-60,0.2,3",
                   "--json", str(out), "--plot", str(tmp_path / "p.png"),
                   "--snapshots", str(tmp_path / "s.png")])
    assert rc == 0
    r = json.loads(out.read_text())
    assert REPLAY_KEYS <= set(r)
    assert r["backend"] == "cpu" and r["push"]["force_n"] == -60.0
    assert set(r["push"]) >= {"force_n", "duration_s", "start_s", "peak_speed", "recovery_steps"}
    assert len(r["touchdown_times_s"]) == r["steps"] == len(r["footholds_x"])
    # and the robot walked through the backward push: no fall, >= 8 steps forward in 6 s
    assert not r["fell"] and r["steps"] >= 8 and r["footholds_x"][-1] > 3.0
    assert r["push"]["peak_speed"] < 0.9  # the backward push slowed it below the 1 m/s command
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert (tmp_path / "s.png").stat().st_size > 1000


@pytest.mark.parametrize("args,msg", [
    (["replay", "--speed", "nan"], "finite"),
    (["replay", "--speed", "9"], "--speed must be in"),
    (["replay", "--slope", "45"], "--slope must be in"),
    (["replay", "--push", "100,0.2"], "--push must be"),
    (["replay", "--backend", "gpu"], "invalid choice"),
    (["replay", "--policy", "/nonexistent.npz"], "does not exist"),
    (["replay", "--bogus"], "unrecognized arguments"),
    (["grid", "--speeds", "1:0:0.1"], "START <= STOP"),
    (["grid", "--speeds", "0:0.4:0.2"], "must be > 0"),
    (["grid", "--seeds", "0"], "--seeds must be"),
    (["grid", "--start", "sideways"], "invalid choice"),
    (["train-es", "--out", "x", "--config", "/nonexistent.json"], "--config"),
])
def test_bad_input_exit_2_one_line(args, msg):
    p = subprocess.run([sys.executable, "-m", "mjx_walk.cli", *args], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.strip().splitlines() if "warp" not in ln]
    assert len(lines) == 1 and msg in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_malformed_policy_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04garbage")
    p = subprocess.run([sys.executable, "-m", "mjx_walk.cli", "replay", "--policy", str(bad)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "not a valid .npz" in p.stderr and "Traceback" not in p.stderr


def test_grid_2x2_cpu(tmp_path, capsys):
    out = tmp_path / "g.json"
    rc = cli.main(["grid", "--backend", "cpu", "--workers", "2", "--speeds", "0.8:1.2:0.4",
                   "--slopes=-5:0:5", "--duration", "3", "--start", "both", "--seeds", "2",
                   "--json", str(out), "--plot", str(tmp_path / "g.png")])
    assert rc == 0
    runs = json.loads(out.read_text())
    assert len(runs) == 16  # 2 speeds x 2 slopes x 2 starts x 2 seeds
    assert {(c["speed_cmd"], c["slope_deg"], c["start"], c["seed"]) for c in runs} == {
        (v, s, st, k) for v in (0.8, 1.2) for s in (-5.0, 0.0) for st in ("rest", "walking")
        for k in (0, 1)}
    for c in runs:  # and the robot walked: 3 s, no fall, the gait keys present
        assert not c["fell"] and c["steps"] >= 3 and c["cadence_steps_per_s"] > 0
        assert c["accepted"] in (True, False)
    assert "runs walk within 10 %" in capsys.readouterr().out
    assert (tmp_path / "g.png").stat().st_size > 1000


def test_video_without_gl_is_a_clear_message(tmp_path):
    """With GL turned off, --video is bad input: exit 2, one line that points to --gif, no
    traceback, nothing written (tests/test_video.py covers the case where it works)."""
    import os

    out = tmp_path / "v.mp4"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "disable"
    p = subprocess.run([sys.executable, "-m", "mjx_walk.cli", "replay", "--duration", "0.2",
                        "--video", str(out)], capture_output=True, text=True, timeout=300,
                       env=env)
    lines = [ln for ln in p.stderr.strip().splitlines() if "warp" not in ln]
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "--video needs OpenGL" in lines[0] and "--gif" in lines[0], lines[0]
    assert "Traceback" not in p.stderr and not out.exists()


def test_export_ip_tables_per_slope(tmp_path, capsys, slope_table_files):
    """``export --ip-tables A,B,C`` stacks one train-ip table per slope knot into the policy's
    slope axis; one file goes on every slope; files out of knot order exit 2."""
    import numpy as np

    from mjx_walk import params as P
    from mjx_walk import policy_io

    files = [str(f) for f in slope_table_files(0)]
    out = tmp_path / "p.npz"
    assert cli.main(["export", "--ip-tables", ",".join(files), "--out", str(out)]) == 0
    p, meta, _ = policy_io.load_policy(out)
    assert p["ip_mode"] == 1.0 and p["ip_theta_table"].shape == P.IP_TABLE_SHAPE
    assert meta["controller_version"] == policy_io.CONTROLLER_VERSION == 8
    for j, f in enumerate(files):
        np.testing.assert_array_equal(p["ip_theta_table"][:, j], np.load(f)["theta_table"])
    assert cli.main(["export", "--ip-tables", files[1], "--out", str(out)]) == 0
    p, _, _ = policy_io.load_policy(out)
    np.testing.assert_array_equal(p["ip_push_table"][:, 2], np.load(files[1])["push_table"])
    capsys.readouterr()
    assert cli.main(["export", "--ip-tables", ",".join(files[::-1]), "--out", str(out)]) == 2
    assert "--ip-tables" in capsys.readouterr().err


def test_cli_turns_the_persistent_compile_cache_on(monkeypatch, tmp_path):
    """A fresh ``mjx-walk`` process loads programs compiled before (issue 43): the CLI points
    JAX's persistent cache at ``$MJX_WALK_JAX_CACHE`` (default ``~/.cache/mjx_walk/jax``) unless
    ``JAX_COMPILATION_CACHE_DIR`` is set or the variable is ``0``."""
    import os

    import jax

    before = jax.config.jax_compilation_cache_dir
    try:
        monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
        monkeypatch.setenv("MJX_WALK_JAX_CACHE", "0")
        cli._persistent_compile_cache()
        assert "JAX_COMPILATION_CACHE_DIR" not in os.environ
        monkeypatch.setenv("MJX_WALK_JAX_CACHE", str(tmp_path / "cache"))
        cli._persistent_compile_cache()
        assert os.environ["JAX_COMPILATION_CACHE_DIR"] == str(tmp_path / "cache")
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "cache")
        monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "/elsewhere")
        cli._persistent_compile_cache()  # a cache the caller set wins
        assert os.environ["JAX_COMPILATION_CACHE_DIR"] == "/elsewhere"
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_grid_solver_overrides_reach_both_runners_and_are_recorded(tmp_path):
    """``grid --solver`` (issue 43's levers) changes how the physics is solved, not the robot:
    the runs record it, the CPU runner's and the MJX Sim's models carry it, the policy still
    loads; bad values exit 2."""
    import json

    from mjx_walk import cpu, model, rollout

    out = tmp_path / "g.json"
    assert cli.main(["grid", "--backend", "cpu", "--workers", "1", "--speeds", "0.6",
                     "--slopes", "0", "--duration", "0.5",
                     "--solver", "iterations=1,ls_iterations=4,cone=elliptic",
                     "--json", str(out)]) == 0
    (r,) = json.loads(out.read_text())
    assert r["solver"] == {"cone": "elliptic", "iterations": 1, "ls_iterations": 4}
    solver = model.parse_solver("iterations=2,integrator=implicitfast,impratio=4")
    m = cpu.Runner(solver=solver).m
    assert (m.opt.iterations, m.opt.integrator, m.opt.impratio) == (2, 3, 4.0)
    sim = rollout.Sim(solver=solver)
    assert (int(sim.mx.opt.iterations), int(sim.mx.opt.integrator)) == (2, 3)
    assert cpu.Runner().m.opt.iterations == model.RobotSpec().iterations  # nominal untouched
    for bad in ("iterations=0", "ls_iterations=2.5", "foo=1", "cone=round", "integrator=x"):
        assert cli.main(["grid", "--solver", bad]) == 2


def test_a_policy_runs_under_the_solver_it_was_tuned_with(tmp_path):
    """A policy file that records a solver (``tune --solver``) runs under it in ``grid`` and
    ``replay`` (CPU and MJX) unless ``--solver`` says otherwise (``''``: the nominal settings);
    tune and ES configs carry it into their Sim; a bad one exits 2."""
    import json

    from mjx_walk import policy_io, rollout
    from mjx_walk.optim import es, problem, tune

    params = policy_io.load_policy(policy_io.SHIPPED)[0]
    pol = tmp_path / "fast.npz"
    policy_io.save_policy(pol, params, {"solver": "iterations=2,ls_iterations=4"})
    flags = ["--speeds", "0.6", "--slopes", "0", "--duration", "0.3", "--backend", "cpu",
             "--workers", "1", "--policy", str(pol)]
    for extra, want in (([], {"iterations": 2, "ls_iterations": 4}),
                        (["--solver", "iterations=1,ls_iterations=4"],
                         {"iterations": 1, "ls_iterations": 4}),
                        (["--solver", ""], None)):
        (r,) = cli.grid_runs(flags + extra)
        assert r.get("solver") == want
    out = tmp_path / "r.json"
    assert cli.main(["replay", "--policy", str(pol), "--duration", "0.3", "--backend", "cpu",
                     "--json", str(out)]) == 0
    assert json.loads(out.read_text())["solver"] == {"iterations": 2, "ls_iterations": 4}
    sim = rollout._replay_fn(0.3, 5, False, False, None, (("iterations", 2),))[0]  # MJX replay's
    assert int(sim.m.opt.iterations) == 2
    bad = tmp_path / "bad.npz"
    policy_io.save_policy(bad, params, {"solver": "iterations=zero"})
    assert cli.main(["grid", "--policy", str(bad), "--duration", "0.3"]) == 2
    assert cli.main(["tune", "--out", str(tmp_path / "t"), "--solver", "cone=round"]) == 2
    assert not (tmp_path / "t").exists()
    cfg = dict(tune.resolve_config("refine"), solver="iterations=2,ls_iterations=4")
    ctx = tune.Context(tune.validate(cfg), tmp_path)
    ec = es.validate(dict(tune._es_config(ctx, cfg["stages"][0]), regions="knot",
                          knots=[[0.4, 10.0]]))
    sim = problem.Problem(ec).sim
    assert (int(sim.m.opt.iterations), int(sim.m.opt.ls_iterations)) == (2, 4)
    with pytest.raises(ValueError, match="solver"):
        es.validate(dict(ec, solver="iterations=-1"))


def test_tune_starts_from_a_policy_of_the_robot_it_tunes(tmp_path, monkeypatch):
    """``tune --robot R --base P``: P may be a policy of robot R (its own earlier tune) or of
    the shipped robot (a warm start); another robot's policy exits 2."""
    from mjx_walk import policy_io
    from mjx_walk.optim import tune

    got = []
    monkeypatch.setattr(tune, "tune", lambda out, **kw: got.append(kw) or
                        {"finished": True, "policy": None, "stages": []})
    ll = "models/robots/long_legs.json"
    for base in ("checkpoints/robots/long_legs.npz", str(policy_io.SHIPPED)):
        assert cli.main(["tune", "--out", str(tmp_path / "t"), "--robot", ll,
                         "--base", base, "--config", "cpu_refine"]) == 0
    assert len(got) == 2 and all(kw["base"] is not None for kw in got)
    assert cli.main(["tune", "--out", str(tmp_path / "t"), "--robot", ll,
                     "--base", "checkpoints/robots/heavy.npz"]) == 2


@pytest.mark.parametrize("cmd", ["train-es", "train-ppo", "train-ip"])
def test_resume_into_another_runs_folder_exits_2_and_keeps_it(cmd, tmp_path):
    """Every train-* command refuses ``--resume`` into a folder of another config or seed
    (run_folder.write_config) with exit 2 and one line, before it trains or writes anything."""
    out = tmp_path / "run"
    out.mkdir()
    saved = '{"config": {"another": "run"}, "seed": 5}'
    (out / "config.json").write_text(saved)
    assert cli.main([cmd, "--quick", "--out", str(out), "--resume"]) == 2
    assert (out / "config.json").read_text() == saved
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]
