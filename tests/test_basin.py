"""The push sweep over a grid (``basin --speeds ... --slopes ...``): every cell of every command
in one batch, the same cells as one command's basin, the paper push's counts."""

import json

import numpy as np

from mjx_walk import basin, cli, report


def test_grid_push_sweep_writes_every_cell_and_matches_single_basins(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    plot = tmp_path / "sweep.png"
    assert cli.main(["basin", "--policy", "checkpoints/default.npz", "--speeds", "0.6:1.0:0.4",
                     "--slopes", "0", "--impulses=-20:20:40", "--phases", "0:0.5:0.5",
                     "--backend", "cpu", "--duration", "8", "--after", "3", "--workers", "1",
                     "--json", str(out), "--plot", str(plot)]) == 0
    assert "the 20 N s push" in capsys.readouterr().out
    r = json.loads(out.read_text())
    assert [(b["speed_cmd"], b["slope_deg"]) for b in r["commands"]] == [(0.6, 0.0), (1.0, 0.0)]
    for b in r["commands"]:
        assert len(b["cells"]) == 2 * 2  # impulses x phases
        assert {c["impulse_ns"] for c in b["cells"]} == {-20.0, 20.0}
    sm = r["summary"]
    assert sm["forward"]["cells"] == sm["backward"]["cells"] == 4  # 2 commands x 2 phases
    assert sm["forward"]["recovered"] <= sm["forward"]["survived"] <= 4
    for d in ("forward", "backward"):
        assert sm[d]["walker_recovered"] <= sm[d]["recovered"]
        want = sum(basin.walker_recovered(c, b["speed_cmd"], b["reference"]["step_time_s"])
                   for b in r["commands"] for c in b["cells"]
                   if np.sign(c["impulse_ns"]) == (1 if d == "forward" else -1))
        assert sm[d]["walker_recovered"] == want
    assert all(c["max_step_time_s"] > 0 for b in r["commands"] for c in b["cells"]
               if c["survived"])
    assert plot.stat().st_size > 1000
    # the sweep's 1.0 m/s command is exactly that command's own basin (plain MuJoCo)
    from mjx_walk import policy_io

    params = policy_io.load_policy("checkpoints/default.npz").params
    one = basin.measure(params, basin.BasinSpec(speed=1.0, slope_deg=0.0, impulses=(-20.0, 20.0),
                                                phases=(0.0, 0.5), duration=8.0, after=3.0),
                        backend="cpu", policy="checkpoints/default.npz", workers=1)
    keys = ("survived", "recovery_steps", "peak_speed", "push_start_s")
    # (the sweep's JSON rounds its floats to 1e-4)
    assert [[c[k] for k in keys] for c in report.rounded(one["cells"])] == \
        [[c[k] for k in keys] for c in r["commands"][1]["cells"]]
    # a command without a reference step (no two touchdowns after 1.9 s of 2 s) is reported
    bs = basin.measure_many(params, [basin.BasinSpec(speed=1.0, impulses=(20.0,), phases=(0.0,),
                                                     duration=2.0, after=1.9)],
                            backend="cpu", workers=1, strict=False)
    assert bs[0]["cells"] == [] and "touchdowns" in bs[0]["error"]
    assert np.isfinite(one["summary"]["survived_fraction"])


def test_push_step_metrics_match_the_touchdown_lists_and_define_a_walkers_recovery():
    """A run's push record holds the slowest step and the longest step that end after the push
    starts, as its own touchdown lists give them; a walker's recovery (issue 44) is: no fall,
    back within 10 % within 4 steps, no such step slower than half the command nor longer
    than 1.5 nominal step times."""
    import pytest

    from mjx_walk import cpu, policy_io, scenario

    params = policy_io.load_policy("checkpoints/default.npz").params
    scn = scenario.make(0.65, 0.0, (100.0, 0.2, 5.0), "walking", 0)  # the paper's push
    out, _ = cpu.replay_json(cpu.Runner(), params, scn, 10.0, policy="default")
    t, v = np.array(out["touchdown_times_s"]), np.array(out["step_speeds"])
    after = t > 5.0
    assert after.sum() >= 3
    dt = t - np.concatenate([[0.0], t[:-1]])
    assert out["push"]["min_step_speed"] == pytest.approx(v[after].min(), abs=1e-9)
    assert out["push"]["max_step_time_s"] == pytest.approx(dt[after].max(), abs=1e-9)
    cell = {"survived": True, "recovery_steps": 2, "min_step_speed": 0.4,
            "max_step_time_s": 0.6}
    assert basin.walker_recovered(cell, 0.65, 0.5)
    assert not basin.walker_recovered(dict(cell, min_step_speed=0.3), 0.65, 0.5)
    assert not basin.walker_recovered(dict(cell, max_step_time_s=0.8), 0.65, 0.5)
    assert not basin.walker_recovered(dict(cell, recovery_steps=5), 0.65, 0.5)
    assert not basin.walker_recovered(dict(cell, survived=False), 0.65, 0.5)
