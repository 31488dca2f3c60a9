"""PPO on the full robot (issue 11): the Playground-style env, Brax PPO, export and CPU replay.

Tiny batches and short episodes; one environment per module (fixtures) so each program compiles
once per session.
"""

import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_walk import env as E
from mjx_walk import episode, policy_io, residual, rollout, scenario
from mjx_walk.optim import ppo


@pytest.fixture(scope="module")
def cfg():
    c = ppo.default_config(quick=True)
    c["env"]["episode_length"] = 300
    return c


@pytest.fixture(scope="module")
def walk_env(cfg):
    return ppo.make_env(cfg, track_metrics=True)


def _random_params(cfg, seed=1, gain=0.3):
    """Brax PPO parameters with a non-zero last layer and a non-trivial normaliser."""
    norm, pol, val = ppo.initial_params(cfg, seed)
    layers = dict(pol["params"])
    last = sorted(layers, key=lambda s: int(s.split("_")[-1]))[-1]
    k = jax.random.normal(jax.random.PRNGKey(seed), layers[last]["kernel"].shape) * gain
    layers[last] = {"kernel": k, "bias": layers[last]["bias"] + gain / 3}
    norm = norm.replace(mean=jnp.linspace(-0.5, 0.5, residual.OBS_SIZE),
                        std=jnp.linspace(0.5, 2.0, residual.OBS_SIZE))
    return norm, {"params": layers}, val


def test_env_step_is_pure_and_jits_once_for_mixed_commands(walk_env):
    """A batch of 4 environments with different commands, slopes and pushes runs through ONE
    compiled step; stepping the same state twice gives the same result and leaves it as it
    was; the reward is the sum of its logged terms."""
    reset = jax.jit(jax.vmap(walk_env.reset))
    step = jax.jit(jax.vmap(walk_env.step))
    s0 = reset(jax.random.split(jax.random.PRNGKey(3), 4))
    cmds = {(float(v), float(sl)) for v, sl in zip(s0.info["scn"].speed, s0.info["scn"].slope,
                                                   strict=True)}
    assert len(cmds) >= 2, "the batch should mix commands"
    q_before = np.asarray(s0.data.qpos).copy()
    a = jnp.tile(jnp.asarray([0.5, -0.3, 0.2, -1.0]), (4, 1))
    s1 = step(s0, a)
    s1b = step(s0, a)
    s2 = step(s1, -a)
    jax.block_until_ready(s2.obs)
    assert step._cache_size() == 1
    np.testing.assert_array_equal(np.asarray(s1.data.qpos), np.asarray(s1b.data.qpos))
    np.testing.assert_array_equal(np.asarray(s1.obs), np.asarray(s1b.obs))
    np.testing.assert_array_equal(np.asarray(s0.data.qpos), q_before)
    assert not np.array_equal(np.asarray(s1.data.qpos), q_before)
    assert s1.obs.shape == (4, residual.OBS_SIZE) and np.isfinite(np.asarray(s1.obs)).all()
    dt = walk_env.dt
    sc = walk_env.config.reward_config.scales
    r = dt * sum(sc[k] * s1.metrics[f"reward/{k}"] for k in ("alive", "speed", "knee", "power",
                                                              "action"))
    r = r + sc["fall"] * s1.metrics["reward/fall"]
    np.testing.assert_allclose(np.asarray(s1.reward), np.asarray(r), rtol=1e-5, atol=1e-7)


def test_zero_residual_reproduces_the_es_rollout(walk_env):
    """Action 0 in the env = the base policy through rollout.episode_fn (the ES rollout) on the
    same pushed, sloped scenario: the same touchdowns at the same control steps and the same
    trajectory to float32 rounding (two XLA programs of the same arithmetic)."""
    n = int(walk_env.config.episode_length)
    scn = scenario.make(1.4, -5.0, (60.0, 0.2, 0.3), "walking", 0)
    q, v = episode.initial_state(scn)
    scn_j = E.as_jax(scn)
    qj, vj = jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32)

    @jax.jit
    def run_env(scn, q, v):
        s = walk_env.reset_to(scn, q, v)
        s, _ = jax.lax.scan(lambda s, _: (walk_env.step(s, jnp.zeros(4)), None), s, None,
                            length=n)
        return s.info["acc"], s.data.qpos

    acc_e, q_e = run_env(scn_j, qj, vj)
    p = {k: jnp.asarray(a, jnp.float32) for k, a in walk_env.base_params.items()}
    f = jax.jit(rollout.episode_fn(walk_env.sim, n * walk_env.dt))
    _, acc_r = f(p, scn_j, qj, vj)
    assert int(acc_r.n_td) >= 2 and not bool(acc_r.fell)
    for name in ("n_td", "td_time", "fell", "knee_n", "t"):
        np.testing.assert_array_equal(np.asarray(getattr(acc_e, name)),
                                      np.asarray(getattr(acc_r, name)), err_msg=name)
    for name in ("td_foot", "com_x", "work", "knee_sum", "peak_speed"):
        np.testing.assert_allclose(np.asarray(getattr(acc_e, name)),
                                   np.asarray(getattr(acc_r, name)), rtol=1e-5, atol=1e-5,
                                   err_msg=name)
    # initial states: the env's jax version of episode.initial_state
    qe, ve = E.initial_qpos_qvel(walk_env.sim.spec, scn_j.speed, scn_j.slope, scn_j.walking,
                                 jax.random.PRNGKey(0), 0.0)
    np.testing.assert_allclose(np.asarray(qe), q, atol=1e-6)
    np.testing.assert_allclose(np.asarray(ve), v, atol=1e-6)


def test_residual_is_bounded_and_zero_is_identity(walk_env):
    p = episode.policy_at(np, walk_env.base_params, scenario.make(1.0, 0.0))
    lo, hi = residual.bounds()
    scale = np.asarray(residual.DEFAULT_SCALE)
    same = residual.apply(np, p, np.zeros(4), scale, lo, hi)
    assert all(np.array_equal(same[k], p[k]) for k in p)
    big = residual.apply(np, p, np.full(4, 7.0), scale, lo, hi)
    for i, k in enumerate(residual.RESIDUAL_NAMES):
        assert np.isclose(big[k] - p[k], min(scale[i], hi[i] - p[k]))


def test_exported_mlp_in_numpy_equals_brax(cfg, tmp_path):
    """The policy file's MLP evaluated in numpy (float64) gives Brax's deterministic action."""
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import networks as ppo_networks

    params = _random_params(cfg)
    nets = ppo.network_factory(cfg)(residual.OBS_SIZE, residual.ACTION_SIZE,
                                    preprocess_observations_fn=running_statistics.normalize)
    policy = ppo_networks.make_inference_fn(nets)(params, deterministic=True)
    x = np.random.default_rng(0).normal(size=(64, residual.OBS_SIZE)).astype(np.float32) * 2
    a_brax = np.asarray(policy(jnp.asarray(x), jax.random.PRNGKey(0))[0])
    path = tmp_path / "mlp.npz"
    ppo.save_mlp_policy(path, ppo.base_params(cfg), params, cfg, {"test": True})
    base, meta, kind = policy_io.load_policy(path)
    assert kind == "descriptive+mlp"
    mlp = residual.MLP(meta["mlp"])
    a_np = mlp(x.astype(np.float64))
    assert np.abs(a_brax).max() > 0.05  # a policy that really acts
    np.testing.assert_allclose(a_np, a_brax, atol=1e-5)
    with np.load(path, allow_pickle=False) as z:  # plain arrays only
        assert str(z["controller"]) == "descriptive+mlp" and "mlp_w0" in z.files


def test_untrained_policy_is_the_base_policy(cfg):
    w = ppo.policy_weights(ppo.initial_params(cfg, 0))
    x = np.random.default_rng(1).normal(size=(16, residual.OBS_SIZE))
    a = residual.mlp_forward(np, w["w"], x, "swish", w["mean"], w["std"])
    assert np.array_equal(a, np.zeros_like(a))


def test_cpu_replay_of_exported_policy_needs_no_jax_and_matches_mjx(cfg, tmp_path):
    """An exported descriptive+mlp file replays in plain MuJoCo with jax unimportable, and the
    MJX replay of the same file agrees with it as the ES policy's replays do (both walk, mean
    speed within 5 %, touchdowns +-2)."""
    path = tmp_path / "mlp.npz"
    ppo.save_mlp_policy(path, policy_io.load_policy(policy_io.SHIPPED)[0],
                        _random_params(cfg, gain=0.05), cfg, {"test": True})
    code = textwrap.dedent(f"""
        import sys, json
        sys.modules["jax"] = None  # any import of jax now fails
        from mjx_walk import cpu, policy_io, residual, scenario
        params, meta, kind = policy_io.load_policy({str(path)!r})
        agent = residual.CpuAgent(params, residual.MLP(meta["mlp"]))
        s, _, _ = cpu.Runner().run(agent, scenario.make(0.8, 0.0, None, "walking", 0), 4.0)
        assert "jax" not in sys.modules or sys.modules["jax"] is None
        print(json.dumps({{"fell": bool(s["fell"]), "v": float(s["mean_speed"]),
                          "steps": int(s["steps"]), "a": float(abs(agent.last_action).max())}}))
    """)
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    import json

    c = json.loads(out.stdout.strip().splitlines()[-1])
    assert c["a"] > 0.01  # the residual really acted
    base, meta, _ = policy_io.load_policy(path)
    m, _, _ = E.replay(base, meta["mlp"], scenario.make(0.8, 0.0, None, "walking", 0), 4.0)
    assert not c["fell"] and not bool(m["fell"])
    assert abs(float(m["mean_speed"]) - c["v"]) <= 0.05 * c["v"]
    assert abs(int(m["steps"]) - c["steps"]) <= 2


def test_quick_ppo_improves_its_eval_return(tmp_path):
    """Ten segments of the --quick preset (the hand-set policy where it walks much too fast,
    0.4 and 0.6 m/s at 10 deg downhill): the deterministic evaluation return of the best
    trained policy beats the untrained one (which IS the base policy: its improvement is 0) by
    0.05, and its speed error is 0.02 lower. One training run's curve depends on the CPU's
    floating-point rounding as much as on its seed (the first segments can make it worse), so
    the margins are set from several curves: on the 2-core AMD EPYC of CPU family 26, seeds
    0 / 1 / 2 reached 3.352 -> 3.478 / 3.685 / 3.701 (speed error 0.593 -> 0.551 / 0.451 /
    0.444) within 10 segments; seed 0 had gained only 0.019 after 5 segments there (on an older
    AMD EPYC, 3.500 after 5)."""
    c = ppo.default_config(quick=True)
    c["segments"] = 10
    r = ppo.train_ppo(tmp_path / "run", config=c, seed=0, progress=False)
    rows = r["rows"]
    best = max(rows[1:], key=lambda x: x["eval_return"])
    curve = [(x["iteration"], x["eval_return"], x["speed_error"]) for x in rows]
    assert r["fitness_best"] - r["fitness_first"] > 0.05, curve
    assert best["speed_error"] < rows[0]["speed_error"] - 0.02, curve
    assert (tmp_path / "run" / "policy.npz").exists()
    assert (tmp_path / "run" / "config.json").exists()


def test_grid_of_an_mlp_policy_runs_its_residual(cfg, tmp_path, capsys):
    """`grid` of a descriptive+mlp file runs the file's MLP on top of its descriptive policy (it
    used to drop the MLP and grade the base policy); the MJX grid, which has no residual
    network, refuses with exit 2."""
    import json

    from mjx_walk import cli, cpu

    path = tmp_path / "mlp.npz"
    ppo.save_mlp_policy(path, policy_io.load_policy(policy_io.SHIPPED)[0],
                        _random_params(cfg, gain=0.05), cfg, {"test": True})
    out = tmp_path / "grid.json"
    assert cli.main(["grid", "--backend", "cpu", "--workers", "1", "--speeds", "0.8",
                     "--slopes", "0", "--duration", "3", "--policy", str(path),
                     "--json", str(out)]) == 0
    r = json.loads(out.read_text())[0]
    assert r["controller"] == "descriptive+mlp"
    base, meta, _ = policy_io.load_policy(path)
    scn = scenario.make(0.8, 0.0, None, "walking", 0)
    want, _ = cpu.replay_json(cpu.Runner(), residual.CpuAgent(base, residual.MLP(meta["mlp"])),
                              scn, 3.0, policy=str(path))
    plain, _ = cpu.replay_json(cpu.Runner(), base, scn, 3.0, policy=str(path))
    assert r["mean_speed"] == want["mean_speed"] and r["distance_m"] == want["distance_m"]
    assert r["distance_m"] != plain["distance_m"]  # the residual changed the walk
    capsys.readouterr()
    assert cli.main(["grid", "--backend", "mjx", "--speeds", "0.8", "--slopes", "0",
                     "--duration", "1", "--policy", str(path)]) == 2
    assert "cpu only" in capsys.readouterr().err
