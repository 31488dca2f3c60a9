"""WalkEnv driven by the ecosystem's own clients, unmodified and with their defaults (issue 42):
MuJoCo Playground's ``wrapper.wrap_for_brax_training`` (default auto-reset, no ``full_reset``;
a ``randomization_fn``) and ``brax.training.agents.ppo.train``; and the env's own delay and
observation-noise config.

One command far from the edge of the base policy's basin (0.65 m/s on the flat, walking start,
no push) and a handful of environments. The nominal run (:func:`nominal`) is one compiled program
and the reference of the others: the randomised and varied run (:func:`varied`) is a second one
on the same reset keys, so each test compares against it without compiling the nominal env again.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco_playground import wrapper  # the `test` extra installs it (package `playground`)

from mjx_walk import env as E
from mjx_walk import variation

N_ENVS = 6
EPISODE = 100  # control steps (0.4 s) per episode slot
N_EPISODES = 3
OVERRIDES = {"speeds": [0.65], "slopes_deg": [0.0], "push.prob": 0.0}
# The roles of the environments in the varied run (index into the batch).
NOMINAL, HEAVY, SLIPPERY, DELAYED, NOISY, NOMINAL2 = range(N_ENVS)
HEAVY_SCALE = 1.5  # every body's mass times this
SLIPPERY_MU = 0.05  # sliding friction of every geom (nominal 1.0)
DELAY_STEPS = 2  # control periods (8 ms)
NOISE_STD = 0.02  # rad


def _keys():
    return jax.random.split(jax.random.PRNGKey(7), N_ENVS)


def _rollout(w, keys, n_steps: int, edit_reset=None):
    """Reset the wrapped env and step it ``n_steps`` times with action 0 (the base policy), in
    one scan (one compiled step). Returns (reset state, per-step trace); the trace's
    ``restart`` is ``WalkEnv._restart_if_reset`` of the state each step starts from (what the
    step makes of the info the wrapper left)."""
    env = w.unwrapped

    def body(s, _):
        restart = jax.vmap(env._restart_if_reset)(s)
        s = w.step(s, jnp.zeros((N_ENVS, env.action_size)))
        return s, {"done": s.done, "truncation": s.info["truncation"], "i": s.info["i"],
                   "time": s.data.time, "qpos": s.data.qpos, "ctrl": s.data.ctrl,
                   "cs": s.info["cs"], "obs": s.obs,
                   "restart": {k: restart[k] for k in ("i", "cs", "v_lp")}}

    s0 = w.reset(keys)
    if edit_reset is not None:
        s0 = edit_reset(s0)
    return s0, jax.lax.scan(body, s0, None, length=n_steps)[1]


def _run(w, n_steps: int, edit_reset=None):
    """:func:`_rollout` jitted, on the fixed reset keys; numpy results."""
    out = jax.jit(functools.partial(_rollout, w, n_steps=n_steps, edit_reset=edit_reset))(_keys())
    return jax.tree_util.tree_map(np.asarray, out)


@pytest.fixture(scope="module")
def env():
    return E.WalkEnv(config_overrides=OVERRIDES)


@pytest.fixture(scope="module")
def nominal(env):
    """The nominal env in Playground's wrapper with its defaults, N_EPISODES episode slots."""
    w = wrapper.wrap_for_brax_training(env, episode_length=EPISODE)
    return _run(w, EPISODE * N_EPISODES)


def randomize(model, rng):
    """A Playground ``randomization_fn``: per-environment body masses and geom friction (the
    batch size from ``rng``); the HEAVY and SLIPPERY environments get the varied values, the
    others the model's."""
    n = rng.shape[0]
    idx = jnp.arange(n)
    scale = jnp.where(idx == HEAVY, HEAVY_SCALE, 1.0)
    mu = jnp.where((idx == SLIPPERY)[:, None], SLIPPERY_MU, model.geom_friction[None, :, 0])
    body_mass = model.body_mass[None, :] * scale[:, None]
    friction = jnp.broadcast_to(model.geom_friction, (n,) + model.geom_friction.shape)
    friction = friction.at[:, :, 0].set(jnp.broadcast_to(mu, friction.shape[:2]))
    in_axes = jax.tree_util.tree_map(lambda x: None, model)
    in_axes = in_axes.tree_replace({"body_mass": 0, "geom_friction": 0})
    return model.tree_replace({"body_mass": body_mass, "geom_friction": friction}), in_axes


@pytest.fixture(scope="module")
def varied_env():
    cfg = E.default_config()
    with cfg.unlocked():
        cfg.delay_ms = [0.0, 8.0]
        cfg.obs_noise = [0.0, NOISE_STD]
    return E.WalkEnv(cfg, OVERRIDES)


@pytest.fixture(scope="module")
def varied(varied_env):
    """The env with its delay and noise machinery on, through the wrapper with
    :func:`randomize`, on the nominal run's reset keys; each environment's delay and noise set
    after reset (the episode's scenario is ``info["scn"]``): only DELAYED and NOISY vary."""
    w = wrapper.wrap_for_brax_training(varied_env, episode_length=EPISODE,
                                       randomization_fn=functools.partial(randomize,
                                                                          rng=_keys()))

    def set_variation(s):
        idx = jnp.arange(N_ENVS)
        scn = s.info["scn"]._replace(
            delay_steps=jnp.where(idx == DELAYED, DELAY_STEPS, 0).astype(jnp.int32),
            obs_noise=jnp.where(idx == NOISY, NOISE_STD, 0.0).astype(jnp.float32))
        return s.replace(info=dict(s.info, scn=scn))

    return w, _run(w, 2 * EPISODE, set_variation)


def _take(tree, index):
    return jax.tree_util.tree_map(lambda x: x[index], tree)


def _close(a, b, tol=1e-5):
    return all(np.allclose(x, y, rtol=tol, atol=tol)
               for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b),
                               strict=True))


def test_playground_default_auto_reset_starts_every_episode_clean(nominal):
    """Playground's auto-reset (no full_reset) keeps info; the env restarts the controller
    itself: the state the next step starts from has the clock at 0 and reset's controller
    state; every episode slot then replays the first one (same first data, action 0), and the
    base policy falls in none of them."""
    s0, tr = nominal
    L, K = EPISODE, N_EPISODES
    later = np.arange(1, K) * L  # trace index of the first step of each later slot
    # The wrapper put the first data back at each slot's end (time 0) and kept the info...
    np.testing.assert_array_equal(tr["time"][later - 1], 0.0)
    # ...and the step after it starts from reset's clock, controller state and speed filter.
    for k in later:
        np.testing.assert_array_equal(tr["restart"]["i"][k], 0)
        assert _close(_take(tr["restart"]["cs"], k), s0.info["cs"], 1e-6)
        np.testing.assert_allclose(tr["restart"]["v_lp"][k], s0.info["v_lp"], atol=1e-6)
    # Clock: 1..L in every slot (it ran on to L + 1, 2 L + 1, ... before the fix).
    np.testing.assert_array_equal(tr["i"], np.tile(np.arange(1, L + 1), K)[:, None]
                                  * np.ones(N_ENVS, int))
    # Done only at the slot ends, and there by truncation: no falls.
    ends = (np.arange(1, K * L + 1) % L == 0)
    np.testing.assert_array_equal(tr["done"], np.broadcast_to(ends[:, None], tr["done"].shape))
    np.testing.assert_array_equal(tr["truncation"][ends], 1.0)
    # Each later slot replays the first: controller state and trajectory (the last step of a
    # slot shows the wrapper's restored first data, so compare steps 1 .. L - 1).
    for k in range(1, K):
        sl0, slk = slice(0, L - 1), slice(k * L, (k + 1) * L - 1)
        np.testing.assert_allclose(tr["qpos"][slk], tr["qpos"][sl0], atol=1e-5)
        assert _close(_take(tr["cs"], slk), _take(tr["cs"], sl0))
    # It walked: the torso moved forward about 0.65 m/s x 0.4 s in each slot.
    dx = tr["qpos"][L - 2, :, 0] - np.asarray(s0.data.qpos)[:, 0]
    assert np.all((dx > 0.15) & (dx < 0.4)), dx


def test_brax_ppo_trains_through_the_playground_wrapper_with_evals(env):
    """``ppo.train(environment=env, wrap_env_fn=wrapper.wrap_for_brax_training)`` as
    Playground's train script calls it, evaluations on: it used to crash at the first
    evaluation (the step dropped the ``reward`` metric Brax's EvalWrapper adds). One evaluation
    (after training): on jax >= 0.10 Brax's evaluator compiles again for its second call (the
    state it donates then carries the training state's device mesh), 30 s on a 2-core CPU that
    tests Brax, not this env."""
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    from mjx_walk import brax_compat

    brax_compat.install()
    evals = []
    _, params, metrics = ppo.train(
        environment=env, wrap_env_fn=wrapper.wrap_for_brax_training,
        num_timesteps=32, episode_length=8, action_repeat=1, num_envs=4, batch_size=4,
        num_minibatches=1, unroll_length=4, num_updates_per_batch=1, num_evals=1,
        num_eval_envs=4, seed=0,
        network_factory=functools.partial(ppo_networks.make_ppo_networks,
                                          policy_hidden_layer_sizes=(8,),
                                          value_hidden_layer_sizes=(8,)),
        progress_fn=lambda step, m: evals.append(m))
    assert len(evals) == 1  # the evaluation after training
    for m in evals:
        assert np.isfinite(float(m["eval/episode_reward"]))
        assert np.isfinite(float(m["eval/episode_reward/alive"]))
    assert all(np.isfinite(np.asarray(v)).all() for v in metrics.values())
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree_util.tree_leaves(params))


def test_randomization_fn_sets_per_env_model_fields_that_act(varied, nominal):
    """A Playground ``randomization_fn`` (per-env body masses and friction) reaches the physics:
    the fields differ across the wrapper's environments, the heavy and slippery environments
    leave the nominal trajectory within a few steps, and the ones given the model's own values
    stay on it."""
    w, (_, tr) = varied
    model_v = w._mjx_model_v
    mass = np.asarray(model_v.body_mass)
    mu = np.asarray(model_v.geom_friction)[:, :, 0]
    assert mass.shape[0] == N_ENVS and mu.shape[0] == N_ENVS
    np.testing.assert_allclose(mass[HEAVY], HEAVY_SCALE * mass[NOMINAL], rtol=1e-6)
    np.testing.assert_allclose(mu[SLIPPERY], SLIPPERY_MU)
    assert not np.allclose(mu[SLIPPERY], mu[NOMINAL])
    ref = nominal[1]["qpos"]
    n = 25  # control steps (0.1 s)
    for k in (NOMINAL, NOMINAL2):
        np.testing.assert_allclose(tr["qpos"][:n, k], ref[:n, k], atol=1e-5)
    for k in (HEAVY, SLIPPERY):
        assert np.abs(tr["qpos"][:n, k] - ref[:n, k]).max() > 1e-3, k


def test_delay_and_noise_from_the_config_act_and_zero_is_nominal(varied, nominal, varied_env):
    """Config ``delay_ms`` / ``obs_noise`` draw per-episode variations within their ranges
    (the default [0, 0] draws none); a delayed environment applies the command of
    DELAY_STEPS periods ago (zero torque before), a noisy one leaves the nominal trajectory, and
    an environment with zero delay and noise in the varied env is the nominal env exactly."""
    _, (s0, tr) = varied
    ref = nominal[1]
    # Zero delay and noise (nominal model fields): the nominal env, to the bit.
    for k in (NOMINAL, NOMINAL2):
        np.testing.assert_array_equal(tr["ctrl"][:, k], ref["ctrl"][:2 * EPISODE, k])
        np.testing.assert_array_equal(tr["qpos"][:, k], ref["qpos"][:2 * EPISODE, k])
    # Delay: zero torque for the first DELAY_STEPS periods, then a commanded torque.
    np.testing.assert_array_equal(tr["ctrl"][:DELAY_STEPS, DELAYED], 0.0)
    assert np.abs(ref["ctrl"][:DELAY_STEPS, DELAYED]).max() > 0.1
    assert np.abs(tr["ctrl"][DELAY_STEPS, DELAYED]).max() > 0.1
    assert np.abs(tr["qpos"][:, DELAYED] - ref["qpos"][:2 * EPISODE, DELAYED]).max() > 1e-3
    # Noise: the controller sees noisy joints, so its torques differ from the first step on.
    assert np.abs(tr["ctrl"][0, NOISY] - ref["ctrl"][0, NOISY]).max() > 1e-3
    # The config's ranges, drawn per episode by reset (no physics: the sampler alone).
    draws = jax.jit(jax.vmap(varied_env.sample_scenario))(
        jax.random.split(jax.random.PRNGKey(1), 256))
    d = np.asarray(draws.delay_steps)
    assert set(np.unique(d)) == set(range(variation.delay_steps(8.0) + 1))
    s = np.asarray(draws.obs_noise)
    assert s.min() >= 0.0 and s.max() <= NOISE_STD and s.std() > 0.2 * NOISE_STD
    assert "hist" in s0.info


def test_default_config_draws_no_delay_or_noise(env):
    """The default ``delay_ms`` and ``obs_noise`` ([0, 0]) draw none and compile the nominal
    step (no torque history in the state)."""
    draws = jax.jit(jax.vmap(env.sample_scenario))(jax.random.split(jax.random.PRNGKey(1), 64))
    assert not np.asarray(draws.delay_steps).any() and not np.asarray(draws.obs_noise).any()
    assert "hist" not in jax.eval_shape(env.reset, jax.random.PRNGKey(0)).info


def test_playground_surface(env):
    """The MjxEnv attributes a Playground user reads (no physics)."""
    from ml_collections import config_dict

    assert isinstance(E.default_config(), config_dict.ConfigDict)
    assert env.unwrapped is env
    assert env.mj_model.opt.timestep == pytest.approx(env.sim_dt)
    assert env.n_substeps * env.sim_dt == pytest.approx(env.dt)
    assert env.ctrl_dt == env.dt == pytest.approx(env.config.ctrl_dt)
    assert env.mjx_model is env._mjx_model
    import mujoco

    assert mujoco.MjModel.from_xml_path(env.xml_path).nbody == env.mj_model.nbody
    assert list(env.config.speeds) == [0.65] and env.config.push.prob == 0.0
    assert list(E.default_config().speeds) != [0.65]  # overrides did not touch the default
    w = wrapper.wrap_for_brax_training(env, episode_length=10)
    assert w.mjx_model is env.mjx_model and w.unwrapped is env
    assert w.observation_size == env.observation_size and w.action_size == env.action_size
