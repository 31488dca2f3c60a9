"""The full robot as an MJX environment in the MuJoCo Playground / Brax shape.

``WalkEnv(config)`` has a pure ``reset(rng) -> State`` and ``step(state, action) -> State`` with
``State(data, obs, reward, done, metrics, info)`` (``data`` is the ``mjx.Data``), and
:func:`default_config` returns a locked ``ConfigDict`` (``ctrl_dt``, ``sim_dt``,
``episode_length``, ``reward_config.scales``, ...).

* One step is ONE control period of the descriptive controller (250 Hz):
  :func:`mjx_walk.rollout.control_step`, the same function the ES rollout scans, so controller
  and physics are one source. The action (4,) in [-1, 1] adds bounded residuals to the torso
  pitch, stance-knee and swing-knee touchdown targets and the stance-ankle torque of the base
  policy (:func:`mjx_walk.residual.apply`); action 0 is the base policy exactly.
* Every episode samples its command (speed x slope from the grid), and a push of random size,
  direction and timing; the slope acts as per-environment gravity (``xfrc_applied``), so one
  compiled step serves a batch of mixed commands.
* The observation is the descriptor state (:func:`mjx_walk.residual.features`).
* Reward terms are small named functions (``_reward_*`` / ``_cost_*``), each logged as
  ``metrics["reward/<term>"]``; ``reward = ctrl_dt * sum(scale * term)`` plus the fall penalty.
* A fallen environment is done; inside an action repeat it stays frozen. With
  ``track_metrics`` the episode metrics of :mod:`mjx_walk.metrics` ride in ``info["acc"]``
  (the replay JSON of interface.md comes from them).

:func:`wrap_for_training` is the Brax training wrapper (vmap, episode, auto-reset) with an
auto-reset that draws a NEW command and push for every finished episode (Brax's own resets to the
first state of each slot); pass it to ``ppo.train(wrap_env_fn=...)``.

MuJoCo Playground's clients drive it unmodified (interface.md): ``WalkEnv`` has the ``MjxEnv``
surface (``mj_model``, ``mjx_model``, ``xml_path``, ``dt``/``ctrl_dt``, ``sim_dt``,
``n_substeps``, ``unwrapped``, ``__init__(config, config_overrides)``), so
``mujoco_playground.wrapper.wrap_for_brax_training`` and ``brax.training.agents.ppo.train`` take
it as they take a Playground env:

* Playground's default auto-reset (no ``full_reset``) puts back the first state's ``data`` and
  ``obs`` but keeps ``info``. ``data.time`` is 0 only at an episode's start, so a step that
  finds ``data.time == 0`` with a clock ``info["i"] > 0`` knows the wrapper restarted the
  episode and starts the controller, clock, speed filter, delay history and metric accumulators
  afresh from that data (:meth:`WalkEnv._episode_start`, the one function ``reset`` uses too).
* ``step`` updates ``state.metrics`` in place of rebuilding it, so keys that wrappers add
  (Brax's ``EvalWrapper`` adds ``reward``) survive a step.
* Every physics call reads ``self._mjx_model``, the attribute Playground's
  ``BraxDomainRandomizationVmapWrapper`` swaps for each environment's model, so a
  ``randomization_fn(model, rng) -> (model, in_axes)`` acts (friction, masses, ...).
* ``delay_ms`` and ``obs_noise`` in the config draw an actuation delay and an observation noise
  per episode (the machinery of :mod:`mjx_walk.variation`, as the ES rollout's ``vary=True``).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper
from flax import struct
from ml_collections import config_dict

from mjx_walk import descriptors, episode, residual, rollout, variation
from mjx_walk import model as robot
from mjx_walk.scenario import Scenario


def default_config() -> config_dict.ConfigDict:
    """The environment's configuration (a locked ConfigDict; SI units, slopes in degrees).

    Keys: ``ctrl_dt``/``sim_dt`` (s, fixed by the model), ``episode_length`` (control steps),
    ``action_repeat``, ``speeds`` (m/s) and ``slopes_deg`` (the command grid, sampled uniformly
    per episode), ``walking_start`` (probability of a walking start, else from rest),
    ``init_noise`` (rad, rad/s: initial-state noise), ``push`` (``prob``, force range N, duration
    range s, start range s; the sign is random), ``residual_scale`` (4,), ``speed_tau`` (s: the
    low-pass of the forward speed the speed reward sees), ``reward_config`` (``scales`` per term,
    ``speed_sigma`` m/s), ``track_metrics``, ``delay_ms`` ([low, high] ms: the actuation delay
    of an episode, uniform over the whole 4 ms control periods between
    :func:`mjx_walk.variation.delay_steps` of low and high) and ``obs_noise`` ([low, high] rad:
    the std of the noise on the joint angles the controller sees, uniform per episode; rates get
    10x in rad/s, :func:`mjx_walk.variation.noisy`). ``[0, 0]`` (the default) for both compiles
    the nominal environment.
    """
    dt = float(robot.load_model().opt.timestep)
    cfg = config_dict.create(
        ctrl_dt=dt * episode.CTRL_SUBSTEPS,
        sim_dt=dt,
        episode_length=1000,
        action_repeat=1,
        speeds=[round(0.2 * i, 2) for i in range(1, 11)],
        slopes_deg=[-10.0, -5.0, 0.0, 5.0, 10.0],
        walking_start=1.0,
        init_noise=0.01,
        push=config_dict.create(prob=0.5, force=[20.0, 80.0], duration=[0.1, 0.2],
                                start=[1.0, 3.0]),
        residual_scale=list(residual.DEFAULT_SCALE),
        speed_tau=0.5,
        reward_config=config_dict.create(
            scales=config_dict.create(alive=1.0, speed=1.0, knee=-2.0, power=-0.3,
                                      action=-0.1, fall=-5.0),
            speed_sigma=0.4,  # m/s: wide enough that a 0.3 m/s error still has a gradient
        ),
        track_metrics=False,
        delay_ms=[0.0, 0.0],
        obs_noise=[0.0, 0.0],
    )
    cfg.lock()
    return cfg


@struct.dataclass
class State:
    """Environment state, MuJoCo Playground style (batched: leading env axis on every leaf)."""

    data: Any  # mjx.Data
    obs: jax.Array  # (8,) residual.features
    reward: jax.Array  # ()
    done: jax.Array  # () 0/1
    metrics: dict[str, jax.Array]
    info: dict[str, Any]


def as_jax(scn: Scenario, n: int | None = None) -> Scenario:
    """A scenario (or a batch of ``n``) as jax arrays: floats float32, flags bool, integers
    int32; fields left at their defaults are broadcast to the batch."""
    out = []
    for x in scn:
        a = jnp.asarray(x)
        a = (a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating)
             else a if a.dtype == jnp.bool_ else a.astype(jnp.int32))
        out.append(a if n is None or a.ndim else jnp.broadcast_to(a, (n,)))
    return Scenario(*out)


def initial_qpos_qvel(spec: robot.RobotSpec, speed, slope, walking, noise_key, noise):
    """:func:`mjx_walk.episode.nominal_state` in jax.numpy: (9,) qpos, (9,) qvel for one
    scenario, plus Gaussian noise of std ``noise`` (the same per-coordinate weights as the
    seeds' noise) from ``noise_key``."""
    qpos, qvel = episode.nominal_state(jnp, speed, slope, walking, spec)
    k1, k2 = jax.random.split(noise_key)
    qpos = qpos.at[3:].add(noise * jax.random.normal(k1, (6,)))
    wts = jnp.asarray(episode.INIT_QVEL_NOISE_WEIGHTS)
    qvel = qvel + noise * jax.random.normal(k2, (9,)) * wts
    return qpos, qvel


class WalkEnv(Env):
    """The 9-DoF sagittal biped with the descriptive controller in the loop; the action is the
    residual policy's (:mod:`mjx_walk.residual`).

    Args:
      config: :func:`default_config` (or a modified copy; it is copied, not changed).
      config_overrides: flattened keys to override, as Playground's ``MjxEnv`` takes them
        (``{"push.prob": 0.0, "speeds": [0.65]}``).
      base_params: the base descriptive policy (format-2 dict); default the shipped policy.
      spec: the robot (:class:`mjx_walk.model.RobotSpec`; default the shipped one).
    """

    def __init__(self, config: config_dict.ConfigDict | None = None,
                 config_overrides: dict[str, Any] | None = None, *,
                 base_params: dict | None = None, spec: robot.RobotSpec | None = None):
        cfg = (config or default_config()).copy_and_resolve_references()
        cfg.lock()
        if config_overrides:
            cfg.update_from_flattened_dict(config_overrides)
        self._config = cfg
        self.sim = rollout.Sim(spec)
        # Playground's domain-randomisation wrapper swaps this attribute for each environment's
        # model inside its vmap: every physics call below must read it, never self.sim.mx.
        self._mjx_model = self.sim.mx
        self._mc = self.sim.mc
        self._sim_dt = float(self.sim.m.opt.timestep)
        self._dt = self._sim_dt * episode.CTRL_SUBSTEPS
        if abs(self._dt - float(cfg.ctrl_dt)) > 1e-12:
            raise ValueError(f"ctrl_dt {cfg.ctrl_dt} differs from the model's {self._dt}")
        if abs(self._sim_dt - float(cfg.sim_dt)) > 1e-12:
            raise ValueError(f"sim_dt {cfg.sim_dt} differs from the model's {self._sim_dt}")
        var = variation.validate_sample_spec(
            {"delay_ms": list(cfg.delay_ms), "obs_noise": list(cfg.obs_noise)}, 1)
        self._delay_steps = tuple(variation.delay_steps(x) for x in var["delay_ms"])
        self._obs_noise = tuple(var["obs_noise"])
        # Python flags, fixed per env: a nominal config compiles exactly the nominal step.
        self._delay_on = self._delay_steps[1] > 0
        self._noise_on = self._obs_noise[1] > 0.0
        if base_params is None:
            from mjx_walk import policy_io

            base_params = policy_io.load_policy(policy_io.SHIPPED)[0]
        self.base_params = {k: np.asarray(v, np.float64) for k, v in base_params.items()}
        self._base = {k: jnp.asarray(v, jnp.float32) for k, v in self.base_params.items()}
        self._scale = jnp.asarray(cfg.residual_scale, jnp.float32)
        lo, hi = residual.bounds()
        self._lo, self._hi = jnp.asarray(lo, jnp.float32), jnp.asarray(hi, jnp.float32)
        self._speeds = jnp.asarray(cfg.speeds, jnp.float32)
        self._slopes = jnp.asarray(np.deg2rad(cfg.slopes_deg), jnp.float32)
        self._duration = float(cfg.episode_length) * self._dt
        self._scales = {k: float(v) for k, v in cfg.reward_config.scales.items()}

    # --- Brax Env interface ------------------------------------------------------------------

    @property
    def observation_size(self) -> int:
        return residual.OBS_SIZE

    @property
    def action_size(self) -> int:
        return residual.ACTION_SIZE

    @property
    def backend(self) -> str:
        return "mjx"

    @property
    def dt(self) -> float:
        """Control period (one env step), s."""
        return self._dt

    @property
    def ctrl_dt(self) -> float:
        """Control period (one env step), s (Playground's name for :attr:`dt`)."""
        return self._dt

    @property
    def sim_dt(self) -> float:
        """Physics time step, s."""
        return self._sim_dt

    @property
    def n_substeps(self) -> int:
        """Physics steps per env step."""
        return episode.CTRL_SUBSTEPS

    @property
    def config(self) -> config_dict.ConfigDict:
        return self._config

    # --- MuJoCo Playground MjxEnv surface ----------------------------------------------------

    @property
    def mj_model(self):
        """The compiled ``mujoco.MjModel`` (flat floor)."""
        return self.sim.m

    @property
    def mjx_model(self):
        """The ``mjx.Model`` the physics runs on (per environment under a randomisation
        wrapper, which replaces ``_mjx_model``)."""
        return self._mjx_model

    @property
    def xml_path(self) -> str:
        """The MJCF file of :attr:`mj_model` (the shipped robot XML)."""
        return str(robot.MODEL_XML)

    # --- sampling ----------------------------------------------------------------------------

    def sample_scenario(self, rng: jax.Array) -> Scenario:
        """A random command (grid speed x grid slope), start and push for one episode, and its
        actuation delay, observation noise and noise seed (config ``delay_ms``, ``obs_noise``)."""
        cfg = self._config
        ks = jax.random.split(rng, 8)
        # The variation draws come from a key of their own, so the command and push streams
        # are those of the env before it had variations (same rng, same episodes).
        kv = jax.random.split(jax.random.fold_in(rng, 1), 3)
        speed = jax.random.choice(ks[0], self._speeds)
        slope = jax.random.choice(ks[1], self._slopes)
        walking = jax.random.uniform(ks[2]) < cfg.walking_start
        pushed = jax.random.uniform(ks[3]) < cfg.push.prob
        mag = jax.random.uniform(ks[4], minval=cfg.push.force[0], maxval=cfg.push.force[1])
        sign = jnp.where(jax.random.uniform(ks[5]) < 0.5, -1.0, 1.0)
        dur = jax.random.uniform(ks[6], minval=cfg.push.duration[0], maxval=cfg.push.duration[1])
        start = jax.random.uniform(ks[7], minval=cfg.push.start[0], maxval=cfg.push.start[1])
        delay = jax.random.randint(kv[0], (), self._delay_steps[0], self._delay_steps[1] + 1)
        noise = jax.random.uniform(kv[1], minval=self._obs_noise[0], maxval=self._obs_noise[1])
        seed = jax.random.randint(kv[2], (), 0, np.iinfo(np.int32).max)  # the noise hash's
        return as_jax(Scenario(speed=speed, slope=slope,
                               push_force=jnp.where(pushed, sign * mag, 0.0), push_start=start,
                               push_duration=dur, walking=walking, seed=seed,
                               delay_steps=delay, obs_noise=noise))

    def reset(self, rng: jax.Array) -> State:
        """A new episode: random command, push and initial-state noise."""
        rng, k_scn, k_noise = jax.random.split(rng, 3)
        scn = self.sample_scenario(k_scn)
        q, v = initial_qpos_qvel(self.sim.spec, scn.speed, scn.slope, scn.walking, k_noise,
                                 float(self._config.init_noise))
        return self.reset_to(scn, q, v, rng)

    def reset_to(self, scn: Scenario, qpos0, qvel0, rng: jax.Array | None = None) -> State:
        """The episode of one given scenario from the initial state (qpos0, qvel0) (9,) each;
        ``rng`` seeds the episodes that auto-reset after it."""
        rng = jax.random.PRNGKey(0) if rng is None else rng
        scn = as_jax(scn)
        d = rollout.start_data(self._mjx_model, jnp.asarray(qpos0, jnp.float32),
                               jnp.asarray(qvel0, jnp.float32))
        p = episode.policy_at(jnp, self._base, scn)
        info = {"rng": rng, "p": p, "scn": scn} | self._episode_start(p, scn, d)
        zero = jnp.zeros(())
        metrics = {f"reward/{k}": zero for k in self._scales} | {"speed_error": zero}
        o = descriptors.observe(jnp, self._mc, d)
        return State(data=d, obs=self._features(o, info["cs"], p, scn), reward=zero, done=zero,
                     metrics=metrics, info=info)

    def _episode_start(self, p: dict, scn: Scenario, d) -> dict[str, Any]:
        """The ``info`` entries that start an episode from data ``d`` (after forward
        kinematics, ``data.time`` 0): controller state ``cs``, control-step clock ``i``, speed
        filter ``v_lp`` (m/s), and where enabled the delay's torque history ``hist`` and the
        metric accumulators ``acc``. :meth:`reset_to` and a wrapper's restart in :meth:`step`
        both take them from here."""
        cs, acc = episode.start(jnp, p, self._mc, d, scn, self._duration)
        o = descriptors.observe(jnp, self._mc, d)
        out = {"cs": cs, "i": jnp.asarray(0, jnp.int32), "v_lp": o.com_vel[0]}
        if self._delay_on:
            out["hist"] = variation.init_history(jnp, d.ctrl)
        if self._config.track_metrics:
            out["acc"] = acc
        # No weak types: the state after reset must have the types of the state after a step,
        # or every jitted consumer (Brax's training epoch) compiles twice.
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x, x.dtype), out)

    def _features(self, o, cs, p, scn):
        return residual.features(jnp, o, cs, p, scn.speed, scn.slope, self._mc.leg_length,
                                 self._mc.total_mass)

    # --- reward terms (per control step; the step sums scale * term * ctrl_dt) ---------------

    def _reward_alive(self, fell):
        return 1.0 - fell

    def _reward_speed(self, v_lp, v_des):
        """Tracking of the commanded speed by the low-passed forward CoM speed (m/s)."""
        sig = float(self._config.reward_config.speed_sigma)
        return jnp.exp(-jnp.square((v_lp - v_des) / sig))

    def _cost_knee(self, stance_knee):
        """Stance-knee flexion squared (rad^2): the paper's straight-legged gait."""
        return jnp.square(stance_knee)

    def _cost_power(self, ctrl, qd_act, v_des):
        """Positive joint power over m g v_des: the instantaneous cost of transport."""
        pw = jnp.maximum(ctrl * qd_act, 0.0).sum()
        return pw / (self._mc.total_mass * self._mc.gravity * jnp.maximum(v_des, 0.2))

    def _cost_action(self, a):
        """Mean squared residual (action units)."""
        return jnp.mean(jnp.square(a))

    # --- step --------------------------------------------------------------------------------

    def step(self, state: State, action: jax.Array) -> State:
        """One control period with the residual ``action`` (4,) in [-1, 1]."""
        info = self._restart_if_reset(state)
        scn, cs = info["scn"], info["cs"]
        dt = self._dt
        a = jnp.clip(action, -1.0, 1.0)
        done0 = state.done > 0.5  # fell earlier in this action repeat: stay frozen
        p = residual.apply(jnp, info["p"], a, self._scale, self._lo, self._hi)
        t = info["i"].astype(jnp.float32) * dt
        mx = self._mjx_model
        kw = {}
        if self._noise_on:
            kw["step"] = info["i"]
        if self._delay_on:
            kw["hist"] = info["hist"]
        out = rollout.control_step(mx, self._mc, p, cs, state.data,
                                   self._physics_scenario(mx, scn), t, dt, **kw)
        obs_d, _, cs2, ci, d2, finite = out[:6]
        ctrl = d2.ctrl  # what acted (the delayed command), for the power cost and metrics
        keep = done0 | ~finite
        d = rollout._freeze(keep, state.data, d2)
        cs_next = jax.tree_util.tree_map(lambda x, y: jnp.where(keep, x, y), cs, cs2)
        if self._delay_on:
            info = dict(info, hist=jnp.where(keep, info["hist"], out[6]))
        o = descriptors.observe(jnp, self._mc, d)
        fell = (descriptors.fallen(jnp, o, scn.slope, self._mc) | ~finite).astype(jnp.float32)
        v_lp = info["v_lp"] + (dt / float(self._config.speed_tau)) * (o.com_vel[0] - info["v_lp"])
        live = 1.0 - done0.astype(jnp.float32)
        terms = {
            "alive": self._reward_alive(fell),
            "speed": self._reward_speed(v_lp, scn.speed) * (1.0 - fell),
            "knee": self._cost_knee(ci.stance_knee),
            "power": self._cost_power(ctrl, d2.qvel[3:9], scn.speed),
            "action": self._cost_action(a),
        }
        terms = {k: jnp.where(jnp.isfinite(v), v, 0.0) * live for k, v in terms.items()}
        reward = dt * sum(self._scales[k] * v for k, v in terms.items())
        reward = reward + self._scales["fall"] * fell * live
        # Update, never rebuild: wrappers add keys of their own (Brax's EvalWrapper: "reward"),
        # and a scan over steps needs the same metrics keys in and out.
        metrics = dict(state.metrics)
        metrics.update({f"reward/{k}": v for k, v in terms.items()})
        metrics.update({"reward/fall": fell * live,
                        "speed_error": jnp.abs(v_lp - scn.speed) * live})
        info = dict(info, cs=cs_next, i=info["i"] + 1, v_lp=v_lp)
        if "acc" in info:
            info["acc"] = episode.record(jnp, info["acc"], obs_d, ctrl, ci, scn, t + dt, dt,
                                         d2.qvel[3:9], self._mc,
                                         diverged=~finite)
        done = jnp.maximum(fell, done0.astype(jnp.float32))
        return state.replace(data=d, obs=self._features(o, cs_next, info["p"], scn),
                             reward=reward, done=done, metrics=metrics, info=info)

    def _restart_if_reset(self, state: State) -> dict[str, Any]:
        """``state.info``, with the episode started afresh where an auto-reset wrapper put the
        first state's data back but kept the old episode's info (Playground's default
        auto-reset): ``data.time`` is 0 only at an episode's start, the clock ``i`` is not."""
        info = state.info
        restarted = (state.data.time < 0.5 * self._sim_dt) & (info["i"] > 0)
        fresh = self._episode_start(info["p"], info["scn"], state.data)
        old = {k: info[k] for k in fresh}
        return dict(info) | jax.tree_util.tree_map(
            lambda x, y: jnp.where(restarted, x, y), fresh, old)

    def _physics_scenario(self, mx, scn: Scenario) -> Scenario:
        """``scn`` with ``mass_scale`` per body (nbody,), the model's masses over the nominal
        ones: the slope's gravity force (:func:`mjx_walk.episode.external_forces`) then acts
        on the masses a randomisation wrapper put in ``mx``. Exactly ``scn.mass_scale`` (times
        m / m = 1) on the nominal model. The controller is not told (nominal ``mc``)."""
        nominal = jnp.asarray(self._mc.body_mass, jnp.float32)
        ratio = jnp.where(nominal > 0.0, mx.body_mass / jnp.where(nominal > 0.0, nominal, 1.0),
                          1.0)
        return scn._replace(mass_scale=scn.mass_scale * ratio)


class ResampleAutoReset(Wrapper):
    """Auto-reset for a batched :class:`WalkEnv` that starts every finished episode with a new
    command, push and noise (from ``info["rng"]``); Brax's ``AutoResetWrapper`` would restart it
    from the same first state. The reset runs (batched) only in steps where some env is done."""

    def reset(self, rng: jax.Array) -> State:
        return self.env.reset(rng)

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]),
                              state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self.env.step(state, action)
        base = self.env.unwrapped

        def fresh(s: State) -> State:
            new = jax.vmap(base.reset)(s.info["rng"])

            def sel(x, y):
                m = jnp.reshape(s.done > 0.5, (x.shape[0],) + (1,) * (x.ndim - 1))
                return jnp.where(m, x, y)

            info = dict(s.info)
            for k in new.info:
                info[k] = jax.tree_util.tree_map(sel, new.info[k], s.info[k])
            return s.replace(data=jax.tree_util.tree_map(sel, new.data, s.data),
                             obs=sel(new.obs, s.obs), info=info)

        return jax.lax.cond(jnp.any(state.done > 0.5), fresh, lambda s: s, state)


def wrap_for_training(env: WalkEnv, episode_length: int = 1000, action_repeat: int = 1,
                      randomization_fn: Any = None) -> Wrapper:
    """Brax's training wrapper stack (``ppo.train(wrap_env_fn=...)``): vmap, episode length and
    action repeat (Brax's ``EpisodeWrapper``), then :class:`ResampleAutoReset`."""
    if randomization_fn is not None:
        raise ValueError("WalkEnv randomises per episode in reset; no randomization_fn")
    return ResampleAutoReset(EpisodeWrapper(VmapWrapper(env), episode_length, action_repeat))


def grid_scenarios(speeds, slopes_deg, *, walking: bool = True, push_force: float = 0.0,
                   push_start: float = 2.0, push_duration: float = 0.2) -> Scenario:
    """A fixed evaluation batch: every (speed m/s, slope deg) pair, cell-major (jax arrays)."""
    v, s = np.meshgrid(np.asarray(speeds, float), np.deg2rad(np.asarray(slopes_deg, float)),
                       indexing="ij")
    n = v.size
    return as_jax(Scenario(speed=v.ravel(), slope=s.ravel(), push_force=np.full(n, push_force),
                           push_start=np.full(n, push_start),
                           push_duration=np.full(n, push_duration),
                           walking=np.full(n, walking), seed=np.zeros(n, np.int64)), n)


def replay(params: dict, mlp_arrays: dict, scn: Scenario, duration: float,
           log_every: int = 5):
    """One scenario with a ``descriptive+mlp`` policy (base ``params``, the file's ``mlp_*``
    arrays) through MJX: ``(summary, acc, logs)`` as numpy, like :func:`mjx_walk.rollout.replay`
    (same initial state, seed noise included)."""
    mlp = residual.MLP(mlp_arrays)
    cfg = default_config()
    dt = cfg.ctrl_dt
    n = int(round(duration / dt))
    with cfg.unlocked():
        cfg.episode_length = n
        cfg.track_metrics = True
        cfg.residual_scale = [float(x) for x in mlp.scale]
    env = WalkEnv(cfg, base_params=params)
    q, v = env.sim.initial_states(Scenario(*[np.asarray(x)[None] for x in scn]))
    pp = {"w": [(jnp.asarray(w, jnp.float32), jnp.asarray(b, jnp.float32))
                for w, b in mlp.weights],
          "mean": jnp.asarray(mlp.obs_mean, jnp.float32),
          "std": jnp.asarray(mlp.obs_std, jnp.float32)}

    @jax.jit
    def run(pp, scn, q, v):
        def body(s, _):
            a = residual.mlp_forward(jnp, pp["w"], s.obs, mlp.activation, pp["mean"], pp["std"])
            s2 = env.step(s, a)
            return s2, (s.data.subtree_com[env.sim.mc.torso_body_id, 0],
                        descriptors.observe(jnp, env.sim.mc, s.data).com_vel[0])

        s, logs = jax.lax.scan(body, env.reset_to(scn, q, v), None, length=n)
        summ = episode.summarize(jnp, s.info["acc"], s.info["scn"], env.sim.mc)
        return summ, s.info["acc"], jax.tree_util.tree_map(lambda x: x[::log_every], logs)

    summary, acc, (cx, vx) = run(pp, as_jax(scn), jnp.asarray(q[0]), jnp.asarray(v[0]))
    summary = jax.tree_util.tree_map(np.asarray, summary)
    acc = jax.tree_util.tree_map(np.asarray, acc)
    cx = np.asarray(cx)
    return summary, acc, rollout._Logs(dt * log_every * np.arange(len(cx)), cx, np.asarray(vx))


def make_eval_fn(env: WalkEnv, n_steps: int | None = None):
    """``f(policy_params, scn_S, qpos_S, qvel_S) -> (returns (S,), final State)``, jitted: each
    scenario for ``n_steps`` control steps (default ``episode_length``) with the deterministic
    MLP action (:func:`mjx_walk.residual.mlp_forward`, swish, of ``policy_params = {"w":
    [(W, b), ...], "mean": (8,), "std": (8,)}``), no auto-reset (a fallen env stays frozen and
    earns nothing). :func:`zero_policy` gives the base policy."""
    n = int(n_steps or env.config.episode_length)
    act_name = "swish"

    def one(pp, scn, q, v):
        s0 = env.reset_to(scn, q, v)

        def body(s, _):
            a = residual.mlp_forward(jnp, pp["w"], s.obs, act_name, pp["mean"], pp["std"])
            s2 = env.step(s, a)
            return s2, s2.reward

        s, r = jax.lax.scan(body, s0, None, length=n)
        return r.sum(), s

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))


def zero_policy(hidden: tuple[int, ...] = (64, 64)) -> dict:
    """MLP weights whose action is 0 everywhere (the base policy), as :func:`make_eval_fn` takes."""
    sizes = [residual.OBS_SIZE, *hidden, 2 * residual.ACTION_SIZE]
    w = [(jnp.zeros((a, b)), jnp.zeros(b)) for a, b in zip(sizes[:-1], sizes[1:], strict=True)]
    return {"w": w, "mean": jnp.zeros(residual.OBS_SIZE), "std": jnp.ones(residual.OBS_SIZE)}


def initial_states(env: WalkEnv, scn: Scenario) -> tuple[jax.Array, jax.Array]:
    """(S, 9) noise-free initial qpos, qvel of a scenario batch (:func:`initial_qpos_qvel`)."""
    f = jax.vmap(lambda v, s, w: initial_qpos_qvel(env.sim.spec, v, s, w,
                                                   jax.random.PRNGKey(0), 0.0))
    return f(scn.speed, scn.slope, scn.walking)


__all__ = ["State", "WalkEnv", "as_jax", "default_config", "wrap_for_training", "make_eval_fn",
           "replay",
           "grid_scenarios", "zero_policy", "initial_states"]
