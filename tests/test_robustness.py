"""Robustness machinery (issue 13): model and sensing variations in both runners, the basin
command, step terrain on both backends, bad flag values. Small: 1-5 s episodes, one MJX compile
per rollout kind (variations; terrain replay; terrain grid)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from mjx_walk import cli, scenario, variation
from mjx_walk.model import RobotSpec
from mjx_walk.policy_io import load_policy


@pytest.fixture(scope="module")
def policy():
    return load_policy(cli.DEFAULT_POLICY)[0]


def test_mass_scale_scales_total_mass_and_inertia_cpu(runner, policy):
    m = runner.m
    mass0, inertia0 = m.body_mass.copy(), m.body_inertia.copy()
    assert abs(mass0.sum() - 30.0) < 1e-9
    runner.run(policy, scenario.make(0.65, 0, None, "walking", 0, mass_scale=1.15,
                                     friction=0.6), 0.1)
    assert m.body_mass.sum() == pytest.approx(1.15 * 30.0, rel=1e-12)
    np.testing.assert_allclose(m.body_inertia, 1.15 * inertia0, rtol=1e-12)
    np.testing.assert_allclose(m.geom_friction[:, 0], 0.6)
    # the next run with nominal values restores the nominal model exactly
    runner.run(policy, scenario.make(0.65, 0, None, "walking", 0), 0.1)
    np.testing.assert_array_equal(m.body_mass, mass0)
    np.testing.assert_array_equal(m.body_inertia, inertia0)
    np.testing.assert_array_equal(m.geom_friction[:, 0], 1.0)


def test_mass_scale_in_the_dynamics(runner):
    """Physics, not bookkeeping: in the air, a 30 N horizontal force on the torso accelerates
    the CoM at 30 N / (F 30 kg)."""
    import mujoco

    m, d = runner.m, runner.d
    for f in (0.85, 1.2):
        runner.var.apply(f, 1.0)
        mujoco.mj_resetData(m, d)
        d.qpos[1] = 1.0  # 1 m up: no contact
        d.xfrc_applied[:] = 0.0
        d.xfrc_applied[runner.mc.torso_body_id, 0] = 30.0
        for _ in range(50):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # cvel of the current velocities
        mujoco.mj_subtreeVel(m, d)
        assert d.subtree_linvel[0, 0] == pytest.approx(50 * m.opt.timestep / f, rel=1e-6)
    d.xfrc_applied[:] = 0.0
    runner.var.apply(1.0, 1.0)


def test_mass_scale_and_friction_in_mjx_model(sim):
    mxv = variation.vary_mjx(sim.mx, 1.15, 0.5)
    assert float(mxv.body_mass.sum()) == pytest.approx(34.5, rel=1e-6)
    np.testing.assert_allclose(np.asarray(mxv.body_inertia), 1.15 * np.asarray(sim.mx.body_inertia),
                               rtol=1e-6)
    np.testing.assert_allclose(np.asarray(mxv.geom_friction)[:, 0], 0.5)
    np.testing.assert_allclose(np.asarray(mxv.geom_friction)[:, 1:],
                               np.asarray(sim.mx.geom_friction)[:, 1:])


def test_delay_shifts_applied_torques_by_whole_control_steps(runner, policy):
    assert variation.delay_steps(8.0) == 2 and variation.delay_steps(10.0) == 3
    assert variation.delay_steps(0.0) == 0 and variation.delay_steps(50.0) == 13
    for ms, k in ((8.0, 2), (20.0, 5), (50.0, 13)):  # 50 ms: the largest accepted
        _, _, tr = runner.run(policy, scenario.make(0.65, 0, None, "walking", 0, delay_ms=ms),
                              0.3, trace=True)
        assert np.abs(tr.ctrl).max() > 1.0
        np.testing.assert_array_equal(tr.applied[:k], 0.0)
        np.testing.assert_array_equal(tr.applied[k:], tr.ctrl[:-k])
        # and not by one step more or less
        assert np.abs(tr.applied[k + 1:] - tr.ctrl[:-k - 1]).max() > 1e-3
    _, _, tr = runner.run(policy, scenario.make(0.65, 0, None, "walking", 0), 0.1, trace=True)
    np.testing.assert_array_equal(tr.applied, tr.ctrl)


def test_delay_and_noise_same_in_numpy_and_jax():
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    h_np, h_j = variation.init_history(np), variation.init_history(jnp)
    for _ in range(6):
        c = rng.standard_normal(6)
        h_np, a_np = variation.delay(np, h_np, c, 3)
        h_j, a_j = variation.delay(jnp, h_j, jnp.asarray(c, jnp.float32), jnp.int32(3))
        np.testing.assert_allclose(np.asarray(a_j), a_np, atol=1e-6)
    z_np = variation.hash_normal(np, 7, 123, 12)
    z_j = variation.hash_normal(jnp, jnp.int32(7), jnp.int32(123), 12)
    np.testing.assert_allclose(np.asarray(z_j), z_np, atol=1e-5)
    big = np.concatenate([variation.hash_normal(np, s, k, 12) for s in range(5)
                          for k in range(400)])
    assert abs(big.mean()) < 0.03 and abs(big.std() - 1.0) < 0.03
    assert not np.allclose(variation.hash_normal(np, 7, 124, 12), z_np)


def test_mjx_variations_match_cpu(runner, policy):
    """Mass, friction and noise per environment in ONE compiled batch agree with plain MuJoCo;
    so does the latency policy's Smith predictor (``pred_smith``, controller_version 8) under
    its 8 ms delay (the second policy of the batch)."""
    from mjx_walk import rollout

    smith = load_policy("checkpoints/latency_8ms.npz")[0]
    cells = [scenario.make(0.65, 0, None, "walking", 0, mass_scale=1.15, friction=0.6),
             scenario.make(0.65, 0, None, "walking", 1, mass_scale=0.85, obs_noise=0.02),
             scenario.make(0.65, 0, None, "walking", 0, delay_ms=8),
             scenario.make(0.65, 0, None, "walking", 0)]
    pop = {k: np.stack([policy[k], smith[k]]) for k in policy}
    res = rollout.evaluate(pop, scenario.stack(cells), 1.0, vary=True)
    dist = [float(res["distance"][0, i]) for i in range(len(cells))]
    for i, c in enumerate(cells):
        out, _, _ = runner.run(policy, c, 1.0)
        # the delayed loop is unstable (float32 vs float64 differences grow), hence 1e-3 there
        assert dist[i] == pytest.approx(out["distance"], abs=1e-3 if i == 2 else 1e-4), i
        assert int(res["steps"][0, i]) == out["steps"]
    assert min(abs(dist[3] - d) for d in dist[:3]) > 1e-4  # every variation changed the run
    out, _, _ = runner.run(smith, cells[2], 1.0)
    assert float(res["distance"][1, 2]) == pytest.approx(out["distance"], abs=1e-4)
    assert int(res["steps"][1, 2]) == out["steps"] and not out["fell"]
    assert abs(float(res["distance"][1, 2]) - dist[2]) > 1e-3  # another policy, another run


def test_replay_json_records_variation(tmp_path):
    out = tmp_path / "r.json"
    rc = cli.main(["replay", "--duration", "1", "--start", "walking", "--mass-scale", "1.1",
                   "--friction", "0.7", "--delay-ms", "8", "--obs-noise", "0.01",
                   "--json", str(out)])
    assert rc == 0
    r = json.loads(out.read_text())
    assert (r["mass_scale"], r["friction"], r["delay_ms"], r["obs_noise"]) == (1.1, 0.7, 8.0,
                                                                              0.01)


def test_basin_2x2_writes_every_key(tmp_path):
    out, png = tmp_path / "b.json", tmp_path / "b.png"
    rc = cli.main(["basin", "--backend", "cpu", "--impulses", "-20:20:40", "--phases",
                   "0:0.5:0.5", "--after", "2", "--duration", "5", "--workers", "2",
                   "--json", str(out), "--plot", str(png)])
    assert rc == 0
    r = json.loads(out.read_text())
    assert {"speed_cmd", "slope_deg", "cells"} <= set(r)
    assert len(r["cells"]) == 4
    for c in r["cells"]:
        assert {"impulse_ns", "phase", "survived", "recovery_steps", "peak_speed",
                "ip_viable"} <= set(c)
        assert c["impulse_ns"] in (-20.0, 20.0) and c["phase"] in (0.0, 0.5)
        assert isinstance(c["survived"], bool) and isinstance(c["ip_viable"], bool)
        assert (c["peak_speed"] > 0.65) == (c["impulse_ns"] > 0)  # peak in the push's direction
    starts = sorted({c["push_start_s"] for c in r["cells"]})
    t_td, t_step = r["reference"]["touchdown_s"], r["reference"]["step_time_s"]
    assert t_td > 2.0 and 0.2 < t_step < 1.5
    np.testing.assert_allclose(starts, [t_td, t_td + 0.5 * t_step])
    assert png.stat().st_size > 1000


def test_back_step_catches_a_backward_push(runner, policy):
    """Issue 13: a 25 N s backward push early in a step at 0.65 m/s stops the pendulum before
    mid-stance (the IP model predicts a fall). With the back step the robot lands a foot more
    than 10 cm behind its last foothold and walks on at speed; the same policy with
    ``back_step`` 0 (what controller_version 3 did) falls."""
    from mjx_walk import basin, cpu

    spec = basin.BasinSpec(impulses=(-25.0,), phases=(0.1,))  # 12 s episodes, as the basin
    _, acc, _ = runner.run(policy, scenario.make(0.65, 0.0, None, "walking", 0), spec.duration)
    t_td, step_t = basin.reference_step(acc.td_time, int(np.asarray(acc.n_td)), spec.after)
    (scn,) = basin.scenarios(spec, t_td, step_t)
    on, _ = cpu.replay_json(runner, policy, scn, spec.duration, policy="shipped")
    off, _ = cpu.replay_json(runner, dict(policy, back_step=np.float64(0.0)), scn,
                             spec.duration, policy="no back step")
    assert off["fell"] and not on["fell"]
    assert (np.diff(on["footholds_x"]) < -0.1).sum() >= 1
    assert on["mean_speed"] > 0.55
    # the same controller in MJX (10 s: the replay program test_controller compiles) steps back
    # the same way
    from mjx_walk import rollout

    _, acc_m, _ = rollout.replay(policy, scn, 10.0)
    feet_m = np.asarray(acc_m.td_foot)[: int(acc_m.n_td)]
    n_cpu = int((np.asarray(on["touchdown_times_s"]) <= 10.0).sum())  # plain MuJoCo's first 10 s
    assert not bool(acc_m.fell) and (np.diff(feet_m) < -0.1).sum() >= 1
    assert abs(len(feet_m) - n_cpu) <= 2


def test_back_step_catches_a_standing_start_nudged_backward(runner, policy):
    """A standing start whose initial state drifts backward (seed 3: -0.1 m/s along the floor
    and a few hundredths of a radian at the joints) never takes its first step forward and fell
    backward at 1.8 s before the back step was allowed before the first touchdown (after
    ``START_BACK_T``): now it steps back and walks the 20 s at speed. A back step is still not
    called in a nominal start's first sway (seed 0 from rest steps forward only)."""
    from mjx_walk import controller, cpu

    assert controller.START_BACK_T > 0.0
    r, _ = cpu.replay_json(runner, policy, scenario.make(1.6, 0.0, None, "rest", 3), 20.0,
                           policy="shipped")
    assert not r["fell"] and abs(r["mean_speed"] - 1.6) <= 0.16
    assert r["footholds_x"][0] < -0.1  # its first step lands behind the standing feet (x ~ 0)
    r0, _ = cpu.replay_json(runner, policy, scenario.make(1.6, 0.0, None, "rest", 0), 10.0,
                            policy="shipped")
    assert not r0["fell"] and r0["footholds_x"][0] > 0.1 and (np.diff(r0["footholds_x"]) > 0).all()
    # the same controller in MJX (10 s: the replay program test_controller compiles) steps back
    # first too and does not fall
    from mjx_walk import rollout

    _, acc_m, _ = rollout.replay(policy, scenario.make(1.6, 0.0, None, "rest", 3), 10.0)
    assert not bool(acc_m.fell) and float(np.asarray(acc_m.td_foot)[0]) < -0.1


def test_ip_viability_shape():
    """The IP prediction: a small push is viable at every phase, a huge backward one early in
    the step is not (the pendulum falls back before mid-stance)."""
    from mjx_walk import basin

    p = basin.policy_at(load_policy(cli.DEFAULT_POLICY)[0], basin.BasinSpec())
    spec = basin.BasinSpec(impulses=(-80.0, -5.0, 5.0), phases=(0.0, 0.5))
    v = basin.ip_viable(p, spec, 0.74)
    assert v[1:].all() and not v[0, 0]


def test_terrain_geometry_where_the_spec_says():
    import mujoco

    from mjx_walk import cpu, terrain

    t = terrain.parse("steps:0.05@2,-0.03@4,-0.04@6.5")
    r = cpu.Runner(terrain=t)
    r.set_ground(0)
    m, d = r.m, r.d
    d.qpos[0] = -100.0  # the robot out of the way of the rays
    mujoco.mj_forward(m, d)
    prof = t.profile(0)
    # each step's face is a one-cell ramp (terrain.DX) ending at its X
    for x, h in ((0.0, 0.0), (1.97, 0.0), (1.99, 0.025), (2.01, 0.05), (3.97, 0.05),
                 (4.01, 0.02), (6.47, 0.02), (6.51, -0.02), (40.0, -0.02)):
        gid = np.zeros(1, np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, 0.0, 2.0]), np.array([0.0, 0.0, -1.0]), None,
                             1, -1, gid)
        assert 2.0 - dist == pytest.approx(h, abs=1e-6), x
        assert terrain.height(np, prof, x) == pytest.approx(h, abs=1e-9)
    assert t.spec == "steps:0.05@2,-0.03@4,-0.04@6.5"
    # stairs spell out their steps; random kinds draw one ground per start seed, reproducibly
    st = terrain.parse("stairs:0.04,0.5,3@1.5")
    assert st.steps == ((0.04, 1.5), (0.04, 2.0), (0.04, 2.5))
    assert st.spec == "stairs:0.04,0.5,3@1.5"
    for kind in ("kerbs:0.05", "rough:0.05,7"):
        k = terrain.parse(kind)
        a, b = k.profile(1), k.profile(2)
        np.testing.assert_array_equal(a, k.profile(1))
        assert np.abs(a - b).max() > 0.01
        assert np.abs(a).max() <= 0.1 + 1e-9 and np.all(a[terrain.GRID_X < 0.2] == 0.0)
    ks = terrain.parse("kerbs:0.05").steps_of(1)
    np.testing.assert_allclose(terrain.parse("kerbs:0.05").profile(1),
                               terrain.Terrain(ks).profile(0))


def test_body_clearance_measures_the_ground_under_each_capsules_lower_end():
    """On uneven ground a body's clearance is its lowest point's height above the ground under
    that point: tilted shanks whose lower ends stand before a 10 cm step that lies under their
    centres are clear of the ground, not 6 cm into it."""
    import mujoco

    from mjx_walk import cpu, descriptors, terrain

    r = cpu.Runner(terrain=terrain.parse("steps:0.1@1.05"))
    r.set_ground(0)
    m, d, mc = r.m, r.d, r.mc
    d.qpos[:] = 0.0
    d.qpos[0], d.qpos[1] = 1.0, -0.115
    d.qpos[[3, 4, 6, 7]] = 0.6, 1.2, 0.6, 1.2  # both hips flexed, knees bent
    mujoco.mj_forward(m, d)
    want = np.inf
    for i, g in enumerate(mc.body_geom_ids):
        c, a = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
        end = min((c + mc.body_geom_half[i] * a, c - mc.body_geom_half[i] * a),
                  key=lambda e: e[2])
        want = min(want, end[2] - mc.body_geom_radius[i] - terrain.height(np, r.ground, end[0]))
    shank = mc.body_geom_ids[3]
    assert d.geom_xpos[shank, 0] > 1.07  # its centre over the step, its lower end before it
    obs = descriptors.observe(np, mc, d, terrain.ground_z(np, r.ground))
    assert obs.body_clearance == pytest.approx(want, abs=1e-9)
    assert 0.02 < obs.body_clearance < 0.06


def test_terrain_walk_records_and_senses_the_ground(tmp_path):
    """Over a 3 cm platform at 1.2 m/s: the JSON records the terrain, touchdowns on the platform
    are sensed (the foothold sequence continues past it), the robot does not fall. (At 1.0 m/s
    the platform trips the 2026-12-15 policy: robustness.md's terrain table.)"""
    out = tmp_path / "t.json"
    assert cli.main(["replay", "--speed", "1.2", "--start", "walking", "--duration", "6",
                     "--terrain", "steps:0.03@2,-0.03@3.5", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["terrain"] == "steps:0.03@2,-0.03@3.5"
    assert r["terrain_steps"] == [{"height_m": 0.03, "at_m": 2.0}, {"height_m": -0.03, "at_m": 3.5}]
    assert not r["fell"]
    on = [x for x in r["footholds_x"] if 2.1 < x < 3.4]
    assert len(on) >= 2 and r["footholds_x"][-1] > 4.5


def test_terrain_mjx_replay_matches_cpu(policy):
    """A 3 cm step-up at 1 m, 0.65 m/s from a walking start, 4 s: the MJX replay (model with
    the terrain's geoms, ground sensed through ``ground``) agrees with plain MuJoCo, and the
    robot walked onto the step (footholds past it, the feet resting on its top)."""
    from mjx_walk import cpu, rollout, terrain

    t = terrain.parse("steps:0.03@1.0")
    scn = scenario.make(0.65, 0, None, "walking", 0)
    c, c_acc, tr = cpu.Runner(terrain=t).run(policy, scn, 4.0, trace=True)
    m, m_acc, _ = rollout.replay(policy, scn, 4.0, terrain=t)
    assert rollout._replay_fn(4.0, 5, False, True)[0].uneven  # the height-field model
    assert not c["fell"] and not bool(m["fell"])
    assert int(m["steps"]) == c["steps"]
    assert float(m["mean_speed"]) == pytest.approx(c["mean_speed"], rel=0.01)
    # MuJoCo's and MJX's height-field collisions pick their contacts under a foot differently
    # (plain MuJoCo: one per prism the sphere touches, 4-5; MJX: up to 4 of its own), so the
    # two walks agree to centimetres, not to the plane's micrometres (measured here: 3 mm in
    # distance, 7 mm in footholds after 4 s)
    assert float(m["distance"]) == pytest.approx(c["distance"], abs=1e-2)
    n = c["steps"]
    fc = np.asarray(c_acc.td_foot)[:n]
    np.testing.assert_allclose(np.asarray(m_acc.td_foot)[:n], fc, atol=2e-2)
    assert (fc > 1.05).sum() >= 2  # touchdowns on the step
    # the feet past the step stand on its top: the lowest heel/toe sphere centre (r = 0.02 m;
    # the soft contact lets it sink up to ~14 mm, as on the floor) is above the step's top
    g = tr.geom.reshape(-1, 3)  # every heel/toe sphere centre at every control step
    on = g[g[:, 0] > 1.1, 2]
    assert len(on) and 0.03 < on.min() < 0.05
    # the step changed the walk by more than the two runners differ on it (an MJX run that
    # ignored it would not match)
    flat, _, _ = cpu.Runner().run(policy, scn, 4.0)
    assert abs(float(m["distance"]) - c["distance"]) < 0.5 * abs(flat["distance"] - c["distance"])
    # every other kind runs in the same compiled program and agrees with plain MuJoCo too
    for spec in ("rough:0.05", "kerbs:0.05", "stairs:-0.04,0.6,4@1.2"):
        t = terrain.parse(spec)
        c, c_acc, _ = cpu.Runner(terrain=t).run(policy, scn, 4.0)
        m, m_acc, _ = rollout.replay(policy, scn, 4.0, terrain=t)
        assert bool(m["fell"]) == c["fell"] and abs(int(m["steps"]) - c["steps"]) <= 1, spec
        # measured here: 1-2 cm in distance, 2-4 cm in footholds after 4 s
        assert float(m["distance"]) == pytest.approx(c["distance"], abs=5e-2), spec
        n = min(c["steps"], int(m["steps"]))
        np.testing.assert_allclose(np.asarray(m_acc.td_foot)[:n], np.asarray(c_acc.td_foot)[:n],
                                   atol=8e-2, err_msg=spec)


def test_each_environment_of_a_batch_has_its_own_ground():
    """Two environments of ONE vmapped MJX call, the same standing robot on two grounds (1 and
    2.5 cm high under its feet): the feet's contact distances differ by the 1.5 cm, and
    plain MuJoCo with each profile written into its model gives the same distances."""
    import jax
    import mujoco
    from mujoco import mjx

    from mjx_walk import episode, rollout, terrain

    sim = rollout.Sim(uneven=True)
    scn = scenario.make(0.6, 0, None, "rest", 0)
    q, v = episode.initial_state(scn, sim.spec)
    # both grounds just above the standing feet (in contact, less than a sphere radius deep):
    # 1.0 and 2.5 cm from x = -0.5 m on
    profs = np.stack([np.where(terrain.GRID_X > -0.5, h, 0.0) for h in (0.010, 0.025)])
    d0 = mjx.make_data(sim.mx).replace(qpos=jax.numpy.asarray(q, jax.numpy.float32))

    @jax.jit
    @jax.vmap
    def dists(prof):
        d = mjx.forward(rollout.with_ground(sim.mx, prof), d0)
        return d._impl.contact.dist if hasattr(d, "_impl") else d.contact.dist

    got = np.asarray(dists(jax.numpy.asarray(profs, jax.numpy.float32)))
    assert got.shape[0] == 2
    lo = got.min(axis=1)
    assert lo[0] < 0.0 and lo[1] == pytest.approx(lo[0] - 0.015, abs=1e-3)
    m = terrain.load_model(None, True)
    d = mujoco.MjData(m)
    for i, prof in enumerate(profs):
        terrain.set_ground(m, prof)
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        assert d.ncon >= 2
        assert d.contact.dist[:d.ncon].min() == pytest.approx(lo[i], abs=1e-3)


def test_es_fitness_sees_each_scenarios_ground(policy):
    """An ES config with ``terrain`` (a tune stage's or train-es's): every scenario carries its
    own ground (the spec's profile; kerbs: the run's own draw) into the one compiled fitness,
    as an argument: a 10 cm kerb in the way scores below the same runs on flat ground."""
    import jax
    import jax.numpy as jnp

    from mjx_walk import terrain
    from mjx_walk.optim import es, problem

    cfg = es.validate(dict(es.PRESETS["quick"], popsize=2, generations=1, duration=1.5,
                           speeds=[1.2], seeds=2, tune=["st_knee"], terrain="kerbs:0.1,4"))
    prob = problem.Problem(cfg, policy)
    assert prob.sim.uneven
    (g,) = prob.data["ground"]
    seeds = np.asarray(prob.scn.seed)
    assert g.shape == (1, seeds.size, terrain.NCOL) and len(set(seeds.tolist())) == 2
    k = terrain.parse("kerbs:0.1,4")
    for i, sd in enumerate(seeds):
        np.testing.assert_allclose(np.asarray(g[0, i]), k.profile(int(sd)), atol=1e-6)
    with pytest.raises(ValueError, match="--terrain"):
        es.validate(dict(cfg, terrain="hills:1"))
    cfg = dict(cfg, terrain="steps:0.1@0.3")
    prob = problem.Problem(cfg, policy)
    f = jax.jit(problem.program(*prob._key))  # one program for both grounds
    z = jnp.zeros((1, 2, prob.dim), jnp.float32)
    kerb, _ = f(z, prob.data)
    flat, _ = f(z, dict(prob.data, ground=(jnp.zeros_like(prob.data["ground"][0]),)))
    assert float(flat[0, 0]) > float(kerb[0, 0]) + 0.1, (float(flat[0, 0]), float(kerb[0, 0]))
    assert f._cache_size() == 1


def test_terrain_mjx_grid_records_it(tmp_path):
    from mjx_walk import terrain

    out = tmp_path / "g.json"
    assert cli.main(["grid", "--backend", "mjx", "--speeds", "0.65", "--slopes", "0",
                     "--duration", "2", "--terrain", "steps:0.03@1.0", "--json", str(out)]) == 0
    (r,) = json.loads(out.read_text())
    assert r["backend"] == "mjx" and r["terrain"] == "steps:0.03@1"  # Terrain.spec
    assert r["terrain_steps"] == [{"height_m": 0.03, "at_m": 1.0}]
    assert not r["fell"] and r["steps"] >= 2
    # a random kind: each run its own draw, recorded (kerbs: that run's steps)
    assert cli.main(["grid", "--backend", "mjx", "--speeds", "0.65", "--slopes", "0",
                     "--seeds", "2", "--duration", "2", "--terrain", "kerbs:0.05,3",
                     "--json", str(out)]) == 0
    a, b = json.loads(out.read_text())
    assert a["terrain"] == b["terrain"] == "kerbs:0.05,3"
    want = [[{"height_m": h, "at_m": x} for h, x in terrain.parse("kerbs:0.05,3").steps_of(k)]
            for k in (0, 1)]
    assert [a["terrain_steps"], b["terrain_steps"]] == want and want[0] != want[1]


def test_grid_draw_seed_gives_each_run_its_draw_from_that_seed(tmp_path):
    def masses(*extra):
        out = tmp_path / "g.json"
        assert cli.main(["grid", "--backend", "cpu", "--workers", "1", "--speeds", "0.6",
                         "--slopes", "0:5:5", "--seeds", "2", "--duration", "0.1",
                         "--mass-scale", "0.85:1.15", "--json", str(out), *extra]) == 0
        return [r["mass_scale"] for r in json.loads(out.read_text())]

    default, held_out = masses(), masses("--draw-seed", "7")
    assert default == pytest.approx(np.random.default_rng(cli.DRAW_SEED).uniform(0.85, 1.15, 4))
    assert held_out == pytest.approx(np.random.default_rng(7).uniform(0.85, 1.15, 4))
    assert len(set(default + held_out)) == 8  # four runs, each its own draw, another per seed


@pytest.mark.parametrize("args,msg", [
    (["replay", "--terrain", "steps:0.2@2"], "|H| <= 0.1"),
    (["replay", "--terrain", "stairs"], "--terrain must be steps:"),
    (["replay", "--terrain", "steps:0.05@nan"], "non-finite"),
    (["replay", "--terrain", "steps:0.05@3,0.02@2"], "must increase"),
    (["replay", "--terrain", "steps:0.05", "--backend", "mjx"], "is not H@X"),
    (["grid", "--terrain", "steps:-0.2@2", "--backend", "mjx"], "|H| <= 0.1"),
    (["replay", "--terrain", "steps:0.05@2", "--controller", "lipm"], "--controller descriptive"),
    (["replay", "--terrain", "rough:0.5"], "rough size must be in"),
    (["replay", "--terrain", "kerbs:0.05,-1"], "seed must be a whole number"),
    (["replay", "--terrain", "stairs:0.05,0.1,3"], "RUN must be >= 0.2"),
    (["replay", "--terrain", "stairs:0.1,0.5,12"], "within +-0.9 m"),
    (["replay", "--terrain", "hills:0.1"], "--terrain must be steps:"),
    (["grid", "--terrain", "rough:0.05", "--duration", "40"], "the ground ends at 48 m"),
    (["replay", "--terrain", "kerbs:0.05", "--speed", "1.2", "--duration", "60"], "shorten"),
    (["replay", "--mass-scale", "3"], "--mass-scale must be in"),
    (["replay", "--friction", "nan"], "finite"),
    (["replay", "--delay-ms", "-4"], "--delay-ms must be in"),
    (["replay", "--obs-noise", "0.5"], "--obs-noise must be in"),
    (["replay", "--mass-scale", "0.9:1.1"], "one value"),
    (["grid", "--friction", "1.2:0.5"], "LO must be <= HI"),
    (["grid", "--mass-scale", "x"], "a number or LO:HI"),
    (["grid", "--draw-seed", "-1", "--backend", "cpu"], "--draw-seed must be >= 0"),
    (["basin", "--phases", "0:1.5:0.5"], "--phases must lie in"),
    (["basin", "--impulses", "a:b:c"], "could not convert"),
    (["basin", "--duration", "4"], "must exceed --after"),
    (["basin", "--push-duration", "0"], "--push-duration must be in"),
])
def test_bad_flag_values_exit_2(args, msg, capsys):
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and msg in err[0], err


def test_bad_flag_no_traceback_subprocess():
    p = subprocess.run([sys.executable, "-m", "mjx_walk.cli", "basin", "--friction", "inf"],
                       capture_output=True, text=True, timeout=120)
    lines = [ln for ln in p.stderr.strip().splitlines() if "warp" not in ln]
    assert p.returncode == 2 and len(lines) == 1 and "finite" in lines[0]
    assert "Traceback" not in p.stderr


def test_es_variation_draws_only_the_named_seeds_within_range():
    from mjx_walk.optim import es, problem

    cfg = es.resolve_config("robust_regions")
    cfg.update(speeds=[0.6, 1.2], slopes_deg=[-10, 0, 10])
    scn = problem.scenarios_of(es.validate(cfg))
    seed = np.asarray(scn.seed)
    on = np.isin(seed, cfg["variation"]["seeds"])
    assert on.any() and (~on).any()
    ms, mu = np.asarray(scn.mass_scale), np.asarray(scn.friction)
    dl, nz = np.asarray(scn.delay_steps), np.asarray(scn.obs_noise)
    assert np.all(ms[~on] == 1.0) and np.all(dl[~on] == 0) and np.all(nz[~on] == 0.0)
    assert np.all(mu[~on] == RobotSpec().friction)
    assert np.all((ms[on] >= 0.85) & (ms[on] <= 1.15)) and np.unique(ms[on]).size == on.sum()
    assert np.all((mu[on] >= 0.5) & (mu[on] <= 1.2))
    assert np.all((dl[on] >= 0) & (dl[on] <= 3)) and np.unique(dl[on]).size > 1  # 0-12 ms
    # The same draw every time (an ES fitness must not change between generations or resumes).
    again = problem.scenarios_of(cfg)
    assert np.array_equal(np.asarray(again.mass_scale), ms)
    # No variation entry: every scenario nominal.
    cfg2 = dict(cfg, variation=None)
    assert all(variation.is_nominal(scenario.index(problem.scenarios_of(cfg2), i))
               for i in range(seed.size))


@pytest.mark.parametrize("spec, msg", [
    ({"mass": [1, 1]}, "unknown keys"),
    ({"delay_ms": [0, 80]}, "delay_ms"),
    ({"friction": [1.2, 0.5]}, "friction"),
    ({"obs_noise": [0, float("nan")]}, "obs_noise"),
    ({"seeds": [7]}, "seeds"),
])
def test_es_variation_spec_rejects_bad_values(spec, msg):
    with pytest.raises(ValueError, match=msg):
        variation.validate_sample_spec(spec, 4)


def test_latency_policy_walks_the_combined_variation_over_the_grid():
    """The shipped latency policy (``checkpoints/latency_8ms.npz``) under the combined variation
    (``evaluate.VARIATIONS["all_four"]``: mass x U(0.85, 1.15), friction U(0.5, 1.2), 8 ms
    actuation delay, observation noise 0.02), one held-out draw per grid cell (draw seed 1,
    50 runs, 10 s from a walking start, in one MJX batch): at least 45 of 50 accepted as on the
    grid (measured: 50/50 on this CPU; 97.5 % of 4,000 held-out MJX runs on a GPU, so 45 leaves
    room for about four runs that flip with another machine's rounding). The same policy with its
    Smith term off (the second-order predictor alone) walks at most 25 of the same 50 (measured:
    10): the term is what carries the delay, not luck of the draw."""
    from mjx_walk import evaluate

    lat = load_policy("checkpoints/latency_8ms.npz")[0]
    assert (lat["pred_lead"] == 0.008).all() and (lat["pred_smith"] > 0).all()
    off = dict(lat, pred_smith=np.zeros_like(lat["pred_smith"]))
    pop = {k: np.stack([lat[k], off[k]]) for k in lat}
    sweep = evaluate.grid(variation="all_four", draw_seed=1, duration=10.0)
    on_runs, off_runs = evaluate.run_population(pop, sweep)
    assert len(on_runs) == 50 and {r["delay_ms"] for r in on_runs} == {8.0}
    assert len({r["mass_scale"] for r in on_runs}) == 50  # every run its own draw
    on, off = evaluate.summarize(on_runs), evaluate.summarize(off_runs)
    assert on["accepted"] >= 45, [(r["speed_cmd"], r["slope_deg"]) for r in on_runs
                                  if not r["accepted"]]
    assert off["accepted"] <= 25, off
