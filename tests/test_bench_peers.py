"""Tests for mjx_walk.bench_peers at tiny sizes (seconds on a CPU; walker2d compile ~20 s)."""

from __future__ import annotations

import json
import os

import pytest

from mjx_walk import bench_peers

# Planar two-leg toy walker: free-ish root (x, z, pitch) and two hinge legs with sphere feet.
PLANAR_XML = """
<mujoco model="planar_toy">
  <option timestep="0.002"/>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1"/>
    <body name="torso" pos="0 0 0.6">
      <joint name="rootx" type="slide" axis="1 0 0"/>
      <joint name="rootz" type="slide" axis="0 0 1"/>
      <joint name="rooty" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="-0.1 0 0 0.1 0 0" size="0.05"/>
      <body name="left" pos="0 0.05 0">
        <joint name="lhip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
        <geom type="sphere" pos="0 0 -0.45" size="0.05"/>
      </body>
      <body name="right" pos="0 -0.05 0">
        <joint name="rhip" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03"/>
        <geom type="sphere" pos="0 0 -0.45" size="0.05"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="lhip" ctrlrange="-1 1" gear="20"/>
    <motor joint="rhip" ctrlrange="-1 1" gear="20"/>
  </actuator>
</mujoco>
"""

KEYS = {
    "name",
    "backend",
    "batch",
    "steps",
    "n_frames",
    "physics_steps",
    "physics_steps_per_s",
    "wall_s",
    "compile_s",
    "warmup_s",
    "nthread",
    "device",
    "peak_bytes_in_use",
    "timestep_s",
    "sim_time_s",
    "versions",
}


def _check_common(row: dict, batch: int, steps: int) -> None:
    assert KEYS <= row.keys()
    json.dumps(row)  # plain, serialisable
    assert row["batch"] == batch and row["steps"] == steps
    assert row["physics_steps"] == batch * steps * row["n_frames"]
    assert row["wall_s"] > 0 and row["warmup_s"] > 0
    assert row["physics_steps_per_s"] > 0
    assert row["versions"]["mujoco"]
    # Every counted physics step advanced simulated time by one timestep.
    expected_t = steps * row["n_frames"] * row["timestep_s"]
    assert row["sim_time_s"] == pytest.approx(expected_t, rel=1e-4)


def test_rollout_rate_is_measured_not_made_up() -> None:
    """The reported rate agrees with a stopwatch around the whole call: the timed wall time
    lies within the call's, and 10x the steps takes longer than 1x."""
    import time

    t0 = time.perf_counter()
    (row,) = bench_peers.bench_mujoco_rollout(PLANAR_XML, [8], steps=2000, nthread=1)
    outer = time.perf_counter() - t0
    assert 0 < row["wall_s"] <= outer
    (big,) = bench_peers.bench_mujoco_rollout(PLANAR_XML, [8], steps=20000, nthread=1)
    assert big["wall_s"] > row["wall_s"]
    assert big["physics_steps"] == 10 * row["physics_steps"]


def test_rollout_default_threads() -> None:
    rows = bench_peers.bench_mujoco_rollout(PLANAR_XML, [4, 8], steps=50)
    assert [r["batch"] for r in rows] == [4, 8]
    for r, b in zip(rows, [4, 8], strict=True):
        _check_common(r, b, 50)
        assert r["name"] == "mujoco_rollout" and r["n_frames"] == 1
        assert r["nthread"] == os.cpu_count()
        assert r["compile_s"] is None


def test_rollout_single_thread_and_segments(monkeypatch: pytest.MonkeyPatch) -> None:
    # Force a tiny state buffer so the run is split into chained segments (last one shorter).
    monkeypatch.setattr(bench_peers, "_ROLLOUT_BUFFER_BYTES", 8 * 4 * 64 * 7)
    (row,) = bench_peers.bench_mujoco_rollout(PLANAR_XML, [4], steps=45, nthread=1)
    _check_common(row, 4, 45)
    assert row["nthread"] == 1
    assert row["segment_steps"] < 45


def test_rollout_brax_walker2d_xml() -> None:
    (row,) = bench_peers.bench_mujoco_rollout(bench_peers.brax_walker2d_xml(), [4], steps=20)
    _check_common(row, 4, 20)


def test_brax_walker2d_counts_frame_skip() -> None:
    batch, steps = 4, 5
    (row,) = bench_peers.bench_brax_walker2d([batch], steps)
    _check_common(row, batch, steps)
    assert row["name"] == "brax_walker2d"
    assert row["n_frames"] == 4  # brax 0.14.2 walker2d default frame skip
    assert row["physics_steps"] == batch * steps * 4
    assert row["env_steps_per_s"] * 4 == pytest.approx(row["physics_steps_per_s"])
    assert row["compile_s"] > 0
    assert row["peak_bytes_in_use"] is None or row["peak_bytes_in_use"] > 0


def test_cli_prints_json_lines(capsys: pytest.CaptureFixture[str]) -> None:
    assert bench_peers.main(["--which", "rollout", "--batch", "4,8", "--steps", "10"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    rows = [json.loads(line) for line in lines]
    assert [r["batch"] for r in rows] == [4, 8]


def test_bench_plot_draws_each_kind_of_row_against_batch(tmp_path) -> None:
    """``bench --plot``'s figure: one line per kind of row from measured rows (a lever's row is
    left out); a --plot or --json path that is a directory exits 2 before anything runs."""
    from mjx_walk import cli, plots

    rows = bench_peers.bench_mujoco_rollout(PLANAR_XML, [4, 8], steps=50, nthread=1)
    fake = [dict(rows[0], name="mjx_physics_only", lever="iterations 1, ls 4")]
    out = tmp_path / "bench.png"
    plots.bench_curves(rows + fake, out, title="test")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    lines = []
    orig = plt.subplots
    try:  # the axes the figure was drawn on: one line (mujoco_rollout), two points
        plt.subplots = lambda *a, **k: (fig, ax)
        plots.bench_curves(rows + fake, tmp_path / "again.png")
        lines = ax.get_lines()
    finally:
        plt.subplots = orig
    assert len(lines) == 1 and list(lines[0].get_xdata()) == [4, 8]
    for flag in ("--plot", "--json"):
        assert cli.main(["bench", "--batch", "2", flag, str(tmp_path)]) == 2


def test_cpu_runner_row_is_the_median_of_its_episodes_beside_raw_mj_step():
    """`bench --cpu-runner`'s row (no JAX): the walls are the medians of `repeats` episodes,
    the range spans them, and the raw `mj_step` replay of the same trajectory is a fraction of
    the runner's wall (the controller costs something on top of the physics)."""
    from mjx_walk import bench

    r = bench.cpu_runner_throughput(1.0, repeats=3)
    assert r["repeats"] == 3 and r["physics_steps"] == 500  # 1 s of 2 ms steps, no fall
    lo, hi = r["realtime_factor_range"]
    assert lo <= r["realtime_factor"] <= hi
    assert r["realtime_factor"] == pytest.approx(1.0 / r["wall_s"])
    assert 0.0 < r["physics_fraction"] < 1.0
    assert r["mj_step_realtime_factor"] > r["realtime_factor"]
    info = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
    assert ("family" in r["cpu"]) == ("cpu family" in info)  # x86: the family is named
