"""The batched MJX rollout: the descriptive controller in a pure, jittable ``lax.scan``, vmapped
over policy parameters x scenarios, reduced to per-episode metrics on device.

* Pushes and the slope act through ``xfrc_applied`` (:func:`mjx_walk.episode.external_forces`),
  so each environment of one batch has its own slope and push with no recompilation.
* A fallen environment is frozen (its state stops changing); a step that produces a non-finite
  state is discarded and the environment marked fallen, so a diverged environment never
  contaminates the others (vmapped environments share no arithmetic).
* The controller and metric code are the same functions the CPU runner calls, under jax.numpy.
* Uneven ground (:mod:`mjx_walk.terrain`) is data: a :class:`Sim` built ``uneven`` has a
  height-field floor whose heights each environment carries (its own profile, written into its
  model inside the vmap), so one compiled rollout runs a batch of different grounds; the flat
  floor (no terrain) compiles exactly the rollout without it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_walk import episode, variation
from mjx_walk import model as robot
from mjx_walk import terrain as T
from mjx_walk.scenario import Scenario


class Sim:
    """The compiled robot on device: mjx.Model, index tables, initial states.

    ``terrain``: a non-flat :class:`mjx_walk.terrain.Terrain` (or ``uneven=True``) makes the
    floor a height field: the batch rollout then takes one ground profile per environment
    (:meth:`grounds` draws them from ``terrain``), sensed as in :class:`mjx_walk.cpu.Runner`;
    None (or no steps) is the flat floor and today's model and compiled rollout."""

    def __init__(self, spec: robot.RobotSpec | None = None, terrain: T.Terrain | None = None,
                 *, uneven: bool = False, solver: tuple = ()):
        self.spec = spec or robot.RobotSpec()
        self.terrain = T.nonflat(terrain)
        self.uneven = bool(uneven) or self.terrain is not None
        self.solver = tuple(solver)  # MuJoCo solver overrides (model.parse_solver)
        self.m = robot.apply_solver(T.load_model(spec, self.uneven), self.solver)
        self.mx = mjx.put_model(self.m)
        self.mc = robot.model_consts(self.m, self.spec)

    def grounds(self, scn: Scenario, terrain: T.Terrain | None = None) -> np.ndarray:
        """(S, NCOL) ground profiles of a scenario batch on ``terrain`` (default this Sim's),
        each run's from its start seed (:func:`mjx_walk.terrain.profiles`)."""
        return T.profiles(terrain or self.terrain, np.asarray(scn.seed).reshape(-1))

    def initial_states(self, scn: Scenario) -> tuple[np.ndarray, np.ndarray]:
        """(S, 9) qpos and qvel for a scenario batch (computed on the host, as on CPU)."""
        n = np.asarray(scn.speed).shape[0]
        qs = [episode.initial_state(Scenario(*[np.asarray(x)[i] for x in scn]), self.spec)
              for i in range(n)]
        return np.stack([q for q, _ in qs]), np.stack([v for _, v in qs])


def _select(pred, a, b):
    return jax.tree_util.tree_map(lambda x, y: jnp.where(pred, x, y), a, b)


def _freeze(pred, d_old, d_new):
    """``d_new`` where ``pred`` is false; else the old state. Only what the next step integrates
    from is restored (positions, velocities, the solver's warm start): the derived fields of a
    step from the frozen state describe that state already, and the metrics are masked once
    fallen. Selecting the whole ``mjx.Data`` every control step cost 7 % of the rollout."""
    return d_new.replace(
        qpos=jnp.where(pred, d_old.qpos, d_new.qpos),
        qvel=jnp.where(pred, d_old.qvel, d_new.qvel),
        qacc_warmstart=jnp.where(pred, d_old.qacc_warmstart, d_new.qacc_warmstart))


def control_step(mx: mjx.Model, mc: robot.ModelConsts, p: dict, cs, d: mjx.Data, scn: Scenario,
                 t, dt: float, *, hist=None, step=None, ground=None):
    """One control period of ONE environment: observe, run the controller, apply slope gravity
    and the push, integrate ``episode.CTRL_SUBSTEPS`` physics steps. The rollout's scan and the
    Playground-style environment both call this (one source for the closed loop).

    ``p``: parameter values at the command (:func:`mjx_walk.episode.policy_at`); ``t``: time at
    the start of the period, s. Returns (obs, ctrl, cs_next, info, d_next, finite) where
    ``finite`` is false if the physics produced a non-finite state.

    Variations (:mod:`mjx_walk.variation`; ``mx`` already carries the scenario's mass scale and
    friction, :func:`mjx_walk.variation.vary_mjx`): ``step`` (control-step index) turns on the
    scenario's observation noise; ``hist`` ((MAX_DELAY_STEPS + 1, 6) torque history,
    :func:`mjx_walk.variation.init_history`) turns on its actuation delay, and then the result
    has a 7th element, the next history. ``ctrl`` is the command; ``d_next.ctrl`` what acted.
    ``ground``: the environment's ground profile (:mod:`mjx_walk.terrain`, a jax array) for
    :func:`mjx_walk.episode.act` (``mx`` must carry it: :func:`with_ground`).
    """
    obs, ctrl, cs2, info = episode.act(jnp, p, mc, cs, d, scn, dt, noise_step=step,
                                       ground=ground)
    applied = ctrl
    if hist is not None:
        hist, applied = variation.delay(jnp, hist, ctrl, scn.delay_steps)
    d2 = substeps(mx, d.replace(ctrl=applied,
                                xfrc_applied=episode.external_forces(jnp, mc, scn, t)))
    finite = jnp.isfinite(d2.qpos).all() & jnp.isfinite(d2.qvel).all()
    if hist is not None:
        return obs, ctrl, cs2, info, d2, finite, hist
    return obs, ctrl, cs2, info, d2, finite


def substeps(mx: mjx.Model, d: mjx.Data) -> mjx.Data:
    """The ``episode.CTRL_SUBSTEPS`` physics steps of one control period, as a loop, not
    unrolled: one ``mjx.step`` in the program (a CPU compile 35 % shorter)."""
    return jax.lax.fori_loop(0, episode.CTRL_SUBSTEPS, lambda _, dd: mjx.step(mx, dd), d)


def start_data(mx: mjx.Model, qpos, qvel) -> mjx.Data:
    """An episode's first ``mjx.Data``: the state (qpos, qvel) with its kinematics and body
    velocities (what the descriptors read), not a whole ``mjx.forward``. The first
    ``mjx.step`` computes everything else from qpos and qvel again (forward leaves
    ``qacc_warmstart`` at zero either way), so the trajectory is the same to the bit, and the
    program holds one copy of the collision and the constraint solver (the step's), not two:
    forward alone is a 5.2 s CPU compile, this 2.2 s."""
    d = mjx.make_data(mx).replace(qpos=qpos, qvel=qvel)
    d = mjx.kinematics(mx, d)
    d = mjx.com_pos(mx, d)
    return mjx.com_vel(mx, d)


def with_ground(mx: mjx.Model, prof) -> mjx.Model:
    """``mx`` (a height-field model) with the ground profile ``prof`` (traceable: inside the
    vmapped episode each environment gets its own ground)."""
    return mx.replace(hfield_data=T.hfield_data(jnp.asarray(prof, jnp.float32)))


def episode_fn(sim: Sim, duration: float, *, log_every: int = 0, vary: bool = False
               ) -> Callable:
    """``f(params, scn, qpos0, qvel0[, ground]) -> (summary, acc[, log])`` for ONE environment
    (vmap it); an uneven :class:`Sim` takes the environment's ground profile (NCOL,).

    ``log_every > 0`` also returns the CoM x and forward speed every ``log_every`` control steps.
    ``vary=True`` applies the scenario's model and sensing variations (mass scale, friction,
    delay, observation noise: :mod:`mjx_walk.variation`), each environment its own; with the
    default False they are ignored (mass scale still scales the slope force) and the compiled
    rollout is today's. An uneven :class:`Sim` senses its ground every control step.
    """
    mx0, mc = sim.mx, sim.mc
    dt = float(sim.m.opt.timestep) * episode.CTRL_SUBSTEPS
    n = int(round(duration / dt))

    def run(p, scn, qpos0, qvel0, prof=None):
        if sim.uneven:
            ground = jnp.asarray(prof, jnp.float32)
            mx = with_ground(mx0, ground)
        else:
            ground, mx = None, mx0
        mxv = variation.vary_mjx(mx, scn.mass_scale, scn.friction) if vary else mx
        d = start_data(mxv, qpos0, qvel0)
        p = episode.policy_at(jnp, p, scn)  # tables -> values, once per episode
        cs, acc = episode.start(jnp, p, mc, d, scn, duration)
        hist0 = variation.init_history(jnp, d.ctrl) if vary else None

        def body(carry, i):
            d, cs, acc, hist = carry
            t_now = i * dt
            if vary:
                obs, ctrl, cs2, info, d2, finite, hist2 = control_step(
                    mxv, mc, p, cs, d, scn, t_now, dt, hist=hist, step=i, ground=ground)
                ctrl = d2.ctrl  # what acted (delayed), for the work and torque metrics
                hist2 = _select(acc.fell, hist, hist2)
            else:
                obs, ctrl, cs2, info, d2, finite = control_step(mx, mc, p, cs, d, scn, t_now, dt,
                                                                ground=ground)
                hist2 = hist
            acc2 = episode.record(jnp, acc, obs, ctrl, info, scn, t_now + dt, dt,
                                  d2.qvel[3:9], mc, diverged=~finite)
            keep = acc2.fell
            d_next = _freeze(keep, d, d2)
            cs_next = _select(keep, cs, cs2)
            out = (obs.com[0], obs.com_vel[0]) if log_every else None
            return (d_next, cs_next, acc2, hist2), out

        (d, cs, acc, _), logs = jax.lax.scan(body, (d, cs, acc, hist0), jnp.arange(n))
        summary = episode.summarize(jnp, acc, scn, mc)
        if log_every:
            return summary, acc, jax.tree_util.tree_map(lambda x: x[::log_every], logs)
        return summary, acc

    return run


def make_batch_rollout(sim: Sim, duration: float, *, regions: bool = False,
                       jit: bool = True, vary: bool = False) -> Callable:
    """``f(params_P, scn_S, qpos_S, qvel_S[, ground_S]) -> summary`` with (P, S) leading axes
    (jitted; an uneven :class:`Sim`: ``ground_S`` (S, NCOL), each environment's profile).

    ``params_P``: parameter dict whose arrays have a leading population axis P;
    ``scn_S`` (:class:`Scenario` of arrays) and initial states have a leading scenario axis S.
    ``regions=True``: one more leading axis R on everything, (R, P) params and (R, S) scenarios:
    the candidates of region r run on region r's scenarios only -> (R, P, S) metrics.
    ``vary=True``: each scenario's model and sensing variations apply (:func:`episode_fn`).
    """
    f = episode_fn(sim, duration, vary=vary)
    one = jax.vmap(lambda p, *a: f(p, *a)[0])

    def fn(params, *a):
        # ONE vmap over every candidate x (region x) scenario pair, candidate-major (so a
        # population axis split over devices stays split), not a vmap per axis: JAX batches a
        # scan's body to a fixed point once per vmap level, and that tracing was half of a CPU
        # compile. The candidates' parameters are broadcast over the scenarios.
        if regions:  # (R, P, ...) -> (P, R, ...)
            params = jax.tree_util.tree_map(lambda x: jnp.swapaxes(x, 0, 1), params)
        n_p = jax.tree_util.tree_leaves(params)[0].shape[0]
        lead_s = jax.tree_util.tree_leaves(a)[0].shape[:2 if regions else 1]  # (R,) S
        k = len(lead_s)

        def params_of(x):  # (P, (R,) rest) -> (P (R) S, rest)
            x = jnp.broadcast_to(jnp.expand_dims(x, k), (n_p,) + lead_s + x.shape[k:])
            return x.reshape((-1,) + x.shape[k + 1:])

        def scenarios_of(x):  # ((R,) S, rest) -> (P (R) S, rest)
            return jnp.broadcast_to(x, (n_p,) + x.shape).reshape((-1,) + x.shape[k:])

        out = one(jax.tree_util.tree_map(params_of, params),
                  *jax.tree_util.tree_map(scenarios_of, a))

        def back(y):  # (P (R) S, ...) -> ((R,) P, S, ...)
            y = y.reshape((n_p,) + lead_s + y.shape[1:])
            return jnp.swapaxes(y, 0, 1) if regions else y

        return jax.tree_util.tree_map(back, out)

    return jax.jit(fn) if jit else fn


@functools.lru_cache(maxsize=16)
def shared_sim(spec: robot.RobotSpec | None = None, uneven: bool = False,
               solver: tuple = ()) -> Sim:
    """The process's one :class:`Sim` of a robot (None: the shipped one), floor kind and solver
    overrides: this module's cached rollouts and :func:`mjx_walk.evaluate.sim_of` all build on
    it, so a model is compiled once per process and the programs traced for it are reused."""
    return Sim(spec, uneven=uneven, solver=tuple(solver))


@functools.lru_cache(maxsize=4)
def _cached(duration: float, vary: bool = False, uneven: bool = False):
    sim = shared_sim(None, uneven)
    return sim, make_batch_rollout(sim, duration, vary=vary)


def evaluate(params_P: dict, scn: Scenario, duration: float, *, sim: Sim | None = None,
             fn: Callable | None = None, vary: bool = False,
             terrain: T.Terrain | None = None, grounds: np.ndarray | None = None) -> dict:
    """Evaluate a population of parameter sets on a scenario batch; numpy (P, S) metrics.
    ``vary=True`` applies the scenarios' model and sensing variations. ``terrain``: each run on
    its own profile of it (:meth:`Sim.grounds`; ``grounds`` (S, NCOL): those profiles given),
    all in one uneven compiled rollout; with ``sim`` and ``fn``, ``terrain`` defaults to the
    Sim's."""
    uneven = T.nonflat(terrain) is not None or grounds is not None
    if sim is None or fn is None:
        sim, fn = _cached(float(duration), bool(vary), uneven)
    q, v = sim.initial_states(scn)
    scn_j = Scenario(*[jnp.asarray(np.asarray(x)) for x in scn])
    p_j = {k: jnp.asarray(np.asarray(a), dtype=jnp.float32) for k, a in params_P.items()}
    args = [p_j, scn_j, jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32)]
    if sim.uneven:
        g = sim.grounds(scn, T.nonflat(terrain)) if grounds is None else grounds
        args.append(jnp.asarray(g, jnp.float32))
    elif uneven:
        raise ValueError("a terrain needs an uneven Sim (Sim(terrain=...) or uneven=True)")
    out = fn(*args)
    return jax.tree_util.tree_map(np.asarray, out)


@functools.lru_cache(maxsize=4)
def _touchdown_fn(duration: float, vary: bool, spec: robot.RobotSpec | None):
    sim = shared_sim(spec)
    f = episode_fn(sim, duration, vary=vary)

    def one(p, s, q, v):
        acc = f(p, s, q, v)[1]
        return acc.td_time, acc.n_td

    return sim, jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0)))


def touchdowns(params: dict, scns: list[Scenario], duration: float, *, vary: bool = False,
               spec: robot.RobotSpec | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Touchdown times (S, ``metrics.MAX_STEPS``; s) and counts (S,) of one policy's episodes
    on the scenarios ``scns``, in ONE batched MJX call (the push-recovery references of
    :func:`mjx_walk.basin.measure_many`)."""
    from mjx_walk import scenario as S

    sim, fn = _touchdown_fn(float(duration), bool(vary), spec)
    batch = S.stack(list(scns))
    q, v = sim.initial_states(batch)
    p = {k: jnp.asarray(a, jnp.float32) for k, a in params.items()}
    s = Scenario(*[jnp.asarray(np.asarray(x)) for x in batch])
    td, n = fn(p, s, jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32))
    return np.asarray(td, np.float64), np.asarray(n)


@functools.lru_cache(maxsize=4)
def _replay_fn(duration: float, log_every: int, vary: bool = False, uneven: bool = False,
               spec: robot.RobotSpec | None = None, solver: tuple = ()):
    sim = shared_sim(spec, uneven, solver)
    return sim, jax.jit(episode_fn(sim, duration, log_every=log_every, vary=vary))


class _Logs:
    """A CPU-trace-like view of the MJX replay log (for :func:`mjx_walk.plots`)."""

    def __init__(self, t, com_x, v):
        self.t, self.com, self.v_fw = t, com_x, v


def replay(params: dict, scn: Scenario, duration: float, log_every: int = 5, *,
           vary: bool = False, terrain: T.Terrain | None = None,
           spec: robot.RobotSpec | None = None, solver: tuple = ()):
    """One scenario through MJX: (summary, acc, logs) as numpy (``vary``: apply its model and
    sensing variations; ``terrain``: on its ground for this run's seed; ``spec``: the robot,
    default the shipped one; ``solver``: MuJoCo solver overrides, model.parse_solver)."""
    terrain = T.nonflat(terrain)
    sim, fn = _replay_fn(float(duration), log_every, bool(vary), terrain is not None, spec,
                         tuple(solver))
    q, v = sim.initial_states(Scenario(*[np.asarray(x)[None] for x in scn]))
    p = {k: jnp.asarray(a, jnp.float32) for k, a in params.items()}
    s = Scenario(*[jnp.asarray(np.asarray(x)) for x in scn])
    args = [p, s, jnp.asarray(q[0], jnp.float32), jnp.asarray(v[0], jnp.float32)]
    if terrain is not None:
        args.append(jnp.asarray(terrain.profile(int(np.asarray(scn.seed))), jnp.float32))
    summary, acc, (cx, vx) = fn(*args)
    summary = jax.tree_util.tree_map(np.asarray, summary)
    acc = jax.tree_util.tree_map(np.asarray, acc)
    dt = float(sim.m.opt.timestep) * episode.CTRL_SUBSTEPS * log_every
    cx = np.asarray(cx)
    return summary, acc, _Logs(dt * np.arange(len(cx)), cx, np.asarray(vx))
