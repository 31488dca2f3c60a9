"""The shipped policy over the grid (issue 10, item 7): corners of the paper's grid and 0.65 m/s
on flat ground, replayed in plain MuJoCo from rest for 10 s, meet the grid's acceptance bounds (no
fall, speed within 10 % over the last 5 s, stance knee <= 10 deg, cadence <= 2.5 steps/s): all
four corners, 1.0 m/s at +10 deg (where the gait once shuffled), 1.4 m/s at +10 deg (0.94-0.96 m/s,
too slow, before the GPU-tuned 1.4 m/s row of 2026-12-15 d) and 2.0 m/s at +5 deg; and between
the speed knots 1.5 m/s at +2.5 and +7.5 deg (1.06 and 0.80 m/s, too slow, with the 2026-12-15 d
policy, whose 1.4 m/s row walked short quick steps that the 1.6 m/s row's long ones did not blend
with; the 1.4 m/s row of 2026-12-17 walks in the 1.6 m/s row's manner), 1.3 m/s at +10 deg
(0.64 m/s, too slow, with the (h) policy, before the push-off got a slope axis and pushed harder
uphill only, 2026-12-18 (i); 1.3 m/s at +2.5 deg, held here from 2026-12-17 to (h), walks
0.95 m/s with (i): docs/history.md, po_slope; in 20 s from a walking
start with (j)'s speed trim: the last test), and 0.4 m/s at -7.5 deg (0.449 m/s, 12 % fast,
before the 0.4 m/s, -10 deg knot cell was tuned on 2026-12-17)."""

import pytest

from mjx_walk import cpu, metrics, policy_io, scenario

CELLS = [(0.2, -10.0), (0.2, 10.0), (0.65, 0.0), (1.0, 10.0), (1.4, 10.0), (2.0, -10.0),
         (2.0, 5.0), (2.0, 10.0), (1.5, 2.5), (1.5, 7.5), (1.3, 10.0), (0.4, -7.5)]


@pytest.fixture(scope="module")
def shipped():
    return policy_io.load_policy(policy_io.SHIPPED)[0]


@pytest.mark.parametrize("speed,slope", CELLS)
def test_shipped_policy_walks_the_corners_from_rest(runner, shipped, speed, slope):
    r, _ = cpu.replay_json(runner, shipped, scenario.make(speed, slope, None, "rest", 0), 10.0,
                           policy="shipped")
    assert metrics.acceptance(r), {k: r[k] for k in (
        "fell", "fall_time_s", "mean_speed", "mean_stance_knee_deg", "cadence_steps_per_s")}


def test_shipped_policy_60s_same_in_mjx_and_plain_mujoco(runner, shipped):
    """60 s at 0.65 m/s from rest with the shipped policy: plain MuJoCo (float64, numpy
    controller) and MJX (float32, jax controller) both walk the whole minute at the same speed
    (1 %) with the same number of steps (+-2)."""
    from mjx_walk import rollout

    scn = scenario.make(0.65, 0.0, None, "rest", 0)
    c, _, _ = runner.run(shipped, scn, 60.0)
    m, _, _ = rollout.replay(shipped, scn, 60.0)
    assert not bool(c["fell"]) and not bool(m["fell"])
    assert abs(float(m["mean_speed"]) - float(c["mean_speed"])) <= 0.01 * float(c["mean_speed"])
    assert abs(int(m["steps"]) - int(c["steps"])) <= 2
    assert int(c["steps"]) >= 60  # it really walked the minute


def test_shipped_policy_step_length_rises_with_speed_on_flat_ground(runner, shipped):
    """Issue 10, item 1: on flat ground the step length rises with the commanded speed, over the
    whole grid (0.2-2.0 m/s, walking start, seed 0; mean step length over the last 5 s of 12 s,
    every run accepted, so a gait that misses its speed cannot pass on step length). Before the
    2.0 m/s flat knot's step angle was raised (0.192 -> 0.22 rad), 2.0 m/s stepped shorter
    (0.93 m) than 1.8 m/s (0.98 m) and this failed."""
    lengths = []
    for v in [round(0.2 * i, 1) for i in range(1, 11)]:
        r, _ = cpu.replay_json(runner, shipped, scenario.make(v, 0.0, None, "walking", 0), 12.0,
                               policy="shipped")
        assert metrics.acceptance(r), (v, r["fell"], r["mean_speed"])
        lengths.append(r["mean_step_length_m"])
    assert all(b > a for a, b in zip(lengths, lengths[1:], strict=False)), lengths


def test_shipped_policy_walks_2ms_uphill_20s_from_a_perturbed_walking_start(runner, shipped):
    """2.0 m/s at +10 deg, walking start, seed 6 (its initial-state perturbation), 20 s: accepted
    (the grid's hardest corner from a perturbed start; an earlier policy fell here at 18.6 s)."""
    r, _ = cpu.replay_json(runner, shipped, scenario.make(2.0, 10.0, None, "walking", 6), 20.0,
                           policy="shipped")
    assert metrics.acceptance(r), {k: r[k] for k in (
        "fell", "fall_time_s", "mean_speed", "mean_stance_knee_deg", "cadence_steps_per_s")}


def test_speed_trim_brings_1_3ms_at_2_5deg_to_speed(runner, shipped):
    """Off the grid, 1.3 m/s at +2.5 deg from a walking start, 20 s: the shipped policy's speed
    trim (controller_version 7, on the level-ground column: gain 0.15 here) walks it within
    10 %; the same policy with the trim off walks 0.97 m/s, as (i) did (25 % slow: the gait
    between the 1.2 and 1.4 m/s knots settles slow, and only the foot placement aimed above the
    command lifts it; docs/history.md, speed_trim)."""
    scn = scenario.make(1.3, 2.5, None, "walking", 0)
    on, _ = cpu.replay_json(runner, shipped, scn, 20.0, policy="shipped")
    trim = shipped["speed_trim"].copy()
    trim[..., 0] = 0.0
    off, _ = cpu.replay_json(runner, dict(shipped, speed_trim=trim), scn, 20.0, policy="off")
    assert shipped["speed_trim"][..., 0].any()
    assert metrics.acceptance(on), (on["fell"], on["mean_speed"], on["cadence_steps_per_s"])
    assert not off["fell"] and off["mean_speed"] < 0.9 * 1.3  # far below (about 0.97 m/s)


FAST_CELLS = [(0.2, 10.0), (0.4, 10.0), (0.6, 0.0), (1.4, 10.0), (1.8, -5.0), (1.8, 10.0),
              (2.0, -10.0), (2.0, 10.0)]


@pytest.fixture(scope="module")
def fast():
    from mjx_walk import model

    params, meta, _ = policy_io.load_policy("checkpoints/fast.npz")
    solver = model.parse_solver(meta["solver"])
    assert dict(solver) == {"iterations": 2, "ls_iterations": 4}
    return params, cpu.Runner(solver=solver)


@pytest.mark.parametrize("speed,slope", FAST_CELLS)
def test_fast_policy_walks_under_its_cheaper_solver(fast, speed, slope):
    """``checkpoints/fast.npz`` (the shipped policy refined by ``mjx-walk tune --config refine
    --solver iterations=2,ls_iterations=4``) records its solver and, in plain MuJoCo under it,
    meets the grid's acceptance from rest in 20 s: at 0.4 m/s, +10 deg and 1.8 m/s, -5 deg,
    where the shipped policy under that solver walks too slowly from rest (0.34 and 0.97 m/s in
    both runners), at the knots the refine stage tuned (1.8 m/s at +10 deg, 2.0 m/s at -10
    deg) and at corners of the grid (each within 5 % of the command when measured)."""
    params, runner = fast
    r, _ = cpu.replay_json(runner, params, scenario.make(speed, slope, None, "rest", 0), 20.0,
                           policy="fast")
    assert metrics.acceptance(r), {k: r[k] for k in (
        "fell", "fall_time_s", "mean_speed", "mean_stance_knee_deg", "cadence_steps_per_s")}
