"""The simulation core against physics and against plain MuJoCo."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_walk import episode, rollout, scenario
from mjx_walk import model as robot

KP, KD = 400.0, 20.0


def _pd_stand(qpos, qvel, q0):
    return -KP * (qpos[3:] - q0[3:]) - KD * qvel[3:]


def _stand_state(slope_deg=0.0):
    return episode.initial_state(scenario.make(0.0, slope_deg))


def _cpu_stand(slope_deg, seconds):
    m = robot.load_model()
    d = mujoco.MjData(m)
    mc = robot.model_consts(m)
    scn = scenario.make(0.0, slope_deg)
    q0, v0 = _stand_state(slope_deg)
    d.qpos[:], d.qvel[:] = q0, v0
    mujoco.mj_forward(m, d)
    traj = []
    for _ in range(int(seconds / m.opt.timestep)):
        d.ctrl[:] = _pd_stand(d.qpos, d.qvel, q0)
        d.xfrc_applied[:] = episode.external_forces(np, mc, scn, d.time)
        mujoco.mj_step(m, d)
        traj.append(d.qpos.copy())
    return m, d, np.array(traj)


def test_mjx_matches_mj_step_pd_stance():
    """PD-held stance for 1 s: MJX (float32) and mj_step agree within 2 mm / 0.01 rad."""
    m, _, traj = _cpu_stand(0.0, 1.0)
    mx = mjx.put_model(m)
    q0, v0 = _stand_state()

    @jax.jit
    def run(q, v):
        d = mjx.make_data(mx).replace(qpos=q, qvel=v)

        def body(d, _):
            d = d.replace(ctrl=_pd_stand(d.qpos, d.qvel, jnp.asarray(q0, jnp.float32)))
            d = mjx.step(mx, d)
            return d, d.qpos

        return jax.lax.scan(body, d, None, length=traj.shape[0])[1]

    tj = np.asarray(run(jnp.asarray(q0, jnp.float32), jnp.asarray(v0, jnp.float32)))
    np.testing.assert_allclose(tj[:, :2], traj[:, :2], atol=2e-3)
    np.testing.assert_allclose(tj[:, 2:], traj[:, 2:], atol=1e-2)


@pytest.mark.parametrize("slope_deg", [-8.0, 6.0])
def test_slope_tangential_force(slope_deg):
    """Standing still on slope sigma: the ground's tangential force balances m g sin sigma."""
    m, d, _ = _cpu_stand(slope_deg, 1.5)
    f = np.zeros(6)
    total = np.zeros(3)
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f)
        frame = d.contact[i].frame.reshape(3, 3)
        total += frame.T @ f[:3]
    sigma = np.deg2rad(slope_deg)
    weight = m.body_mass.sum() * 9.81
    # gravity along +x is -m g sin(sigma): the floor pushes +m g sin(sigma) along x
    np.testing.assert_allclose(total[0], weight * np.sin(sigma), rtol=0.02, atol=2.0)
    np.testing.assert_allclose(total[2], weight * np.cos(sigma), rtol=0.02)
    assert np.abs(d.qvel).max() < 0.02


def test_push_changes_momentum_by_force_times_duration():
    """In the air (no contact), a 100 N x 0.2 s push adds 20 N s of forward momentum."""
    m = robot.load_model()
    d = mujoco.MjData(m)
    mc = robot.model_consts(m)
    scn = scenario.make(0.0, 0.0, push=(100.0, 0.2, 0.05))
    d.qpos[robot.Q_Z] = 2.0
    mujoco.mj_forward(m, d)
    mass = m.body_mass.sum()

    def com_vx():
        mujoco.mj_forward(m, d)
        return episode.descriptors.observe(np, mc, d).com_vel[0]

    v0 = com_vx()
    dt = m.opt.timestep
    for i in range(int(0.4 / dt)):
        d.xfrc_applied[:] = episode.external_forces(np, mc, scn, i * dt)
        mujoco.mj_step(m, d)
    assert d.qpos[robot.Q_Z] > 0.5  # still airborne
    np.testing.assert_allclose(mass * (com_vx() - v0), 20.0, rtol=0.02)


@pytest.fixture(scope="module")
def batch_fn(sim):
    return rollout.make_batch_rollout(sim, 1.0)


def _batch(sim, n=4):  # 4 runs, as test_seeds_differ_and_equal_seeds_agree: one compiled batch
    scn = scenario.stack([scenario.make(0.6 + 0.2 * i, 2.0 * i, None, "walking", i)
                          for i in range(n)])
    q, v = sim.initial_states(scn)
    return scn, q, v


def _call(fn, p, scn, q, v):
    pj = {k: jnp.asarray(a[None], jnp.float32) for k, a in p.items()}
    sj = scenario.Scenario(*[jnp.asarray(np.asarray(x)) for x in scn])
    return jax.tree_util.tree_map(np.asarray, fn(pj, sj, jnp.asarray(q, jnp.float32),
                                                 jnp.asarray(v, jnp.float32)))


def test_nan_environment_is_isolated(sim, batch_fn, default_params):
    """An environment whose physics blows up mid-episode (an absurd 1e9 N push from 0.5 s) is
    marked fallen at that time, and the others are bit-identical to a run without it."""
    scn, q, v = _batch(sim)
    ref = _call(batch_fn, default_params, scn, q, v)
    bad = scenario.Scenario(*[np.array(x) for x in scn])
    bad.push_force[1], bad.push_start[1], bad.push_duration[1] = 1e9, 0.5, 0.5
    out = _call(batch_fn, default_params, bad, q, v)
    assert bool(out["fell"][0, 1]) and not bool(ref["fell"][0, 1])
    assert 0.5 <= float(out["fall_time_s"][0, 1]) < 0.6
    for k in out:
        assert np.all(np.isfinite(out[k][0, 1].astype(float))), k
    for k in ref:
        np.testing.assert_array_equal(out[k][0, [0, 2, 3]], ref[k][0, [0, 2, 3]])


def test_seeds_differ_and_equal_seeds_agree(sim, batch_fn, default_params):
    """Seeds 1 and 2 perturb the start differently, so their episodes differ; the same seed
    twice gives bit-identical metrics; seed 0 is the noiseless nominal start."""
    cells = [scenario.make(0.8, 0.0, None, "walking", k) for k in (1, 2, 1, 0)]
    scn = scenario.stack(cells)
    q, v = sim.initial_states(scn)
    out = _call(batch_fn, default_params, scn, q, v)
    assert not np.array_equal(q[0], q[1]) and np.array_equal(q[0], q[2])
    for k in out:
        np.testing.assert_array_equal(out[k][0, 0], out[k][0, 2])
    assert out["distance"][0, 0] != out["distance"][0, 1]
    assert out["distance"][0, 0] != out["distance"][0, 3]
    nominal, _ = episode.initial_state(cells[3])
    np.testing.assert_array_equal(nominal, episode.initial_state(
        scenario.make(0.8, 0.0, None, "walking", 0))[0])
