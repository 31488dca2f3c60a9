"""The plain-MuJoCo CPU runner (``mujoco.mj_step``): the same controller, scenarios and metrics
as the MJX rollout, with no JAX at run time."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import mujoco
import numpy as np

from mjx_walk import episode, metrics, variation
from mjx_walk import model as robot
from mjx_walk.arrays import fnp, scalars
from mjx_walk.scenario import Scenario

ACT_QVEL = np.array([3, 4, 5, 6, 7, 8])


def _all_finite(a: np.ndarray) -> bool:
    """``np.isfinite(a).all()`` of a small float array, on its Python floats (~4x faster)."""
    return all(map(math.isfinite, a.tolist()))


class Trace(NamedTuple):
    """Time series of one CPU episode (every control step), for plots and snapshots."""

    t: np.ndarray
    com: np.ndarray  # (T, 2)
    pitch: np.ndarray
    v_fw: np.ndarray
    xpos: np.ndarray  # (T, nbody, 3) body origins
    geom: np.ndarray  # (T, 4, 3) heel/toe sphere centres
    stance: np.ndarray
    ctrl: np.ndarray  # (T, 6) commanded torques
    applied: np.ndarray | None = None  # (T, 6) torques that acted (the delayed command)


class DataView:
    """The ``MjData`` arrays the descriptors read, fetched once: each ``d.qpos``-style access
    builds a new numpy view of the same buffer (~0.2-0.5 us, ten a control step), and the
    buffers stay put for the life of the ``MjData``. Any other attribute comes from ``d``."""

    FIELDS = ("qpos", "qvel", "xpos", "xipos", "cvel", "subtree_com", "geom_xpos", "geom_xmat")

    def __init__(self, d: mujoco.MjData):
        self.d = d
        for k in self.FIELDS:
            setattr(self, k, getattr(d, k))

    def __getattr__(self, name: str):
        return getattr(self.d, name)


class Descriptive:
    """The descriptive controller as a CPU agent: :mod:`mjx_walk.episode` with numpy params.

    An agent has ``start(mc, d, scn, duration) -> (state, acc)`` and
    ``act(mc, state, d, scn, dt) -> (obs, ctrl, state, info)``; the LIPM baseline is another.
    """

    name = "descriptive"

    def __init__(self, params: dict):
        self.p = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
        self._view: DataView | None = None

    def start(self, mc, d, scn, duration):
        # The command is fixed for the episode: the tables are resolved once, to scalars.
        self.pc = scalars(episode.policy_at(np, self.p, scn))
        return episode.start(fnp, self.pc, mc, d, scn, duration)

    def act(self, mc, cs, d, scn, dt, noise_step=None, ground=None):
        view = self._view
        if view is None or view.d is not d:
            view = self._view = DataView(d)
        return episode.act(fnp, self.pc, mc, cs, view, scn, dt, noise_step=noise_step,
                           ground=ground)


class Runner:
    """Holds one compiled model and data; :meth:`run` plays one scenario."""

    def __init__(self, spec: robot.RobotSpec | None = None, terrain=None, solver=()):
        """``terrain``: a :class:`mjx_walk.terrain.Terrain` (the floor a height field, each
        run on the terrain's ground for its start seed) or None (the flat floor); ``solver``:
        MuJoCo solver overrides (:func:`mjx_walk.model.parse_solver`)."""
        from mjx_walk import terrain as T

        self.spec = spec or robot.RobotSpec()
        self.terrain = T.nonflat(terrain)
        self.solver = tuple(solver)
        self.m = robot.apply_solver(T.load_model(spec, self.terrain is not None), self.solver)
        self._ground_seed, self.ground = None, None
        self.d = mujoco.MjData(self.m)
        self.mc = robot.model_consts(self.m, self.spec)
        self.var = variation.CpuModelVariation(self.m)

    def set_ground(self, seed: int) -> None:
        """Write the terrain's ground for a run of start seed ``seed`` into the model (kept
        while the seed, or a non-random terrain, stays the same)."""
        if self.terrain is None:
            return
        key = int(seed) if self.terrain.random else 0
        if key != self._ground_seed:
            from mjx_walk import terrain as T

            self.ground = self.terrain.profile(key)
            T.set_ground(self.m, self.ground)
            self._ground_seed = key

    def run(self, agent, scn: Scenario, duration: float, *, trace: bool = False,
            render_fn=None):
        """Play ``scn`` for ``duration`` seconds with ``agent`` (a parameter dict means the
        descriptive controller). Returns (summary dict, Acc, Trace | None).

        The scenario's variations (:mod:`mjx_walk.variation`) apply as in the MJX rollout:
        mass scale and friction written into the model (undone by the next run), actuation
        delay through the same torque history, observation noise from the same hash."""
        m, d, mc = self.m, self.d, self.mc
        if isinstance(agent, dict):
            agent = Descriptive(agent)
        scn = Scenario(**scalars(scn._asdict()))
        self.var.apply(scn.mass_scale, scn.friction)
        self.set_ground(int(scn.seed))
        k_delay = int(scn.delay_steps)
        noisy = float(scn.obs_noise) != 0.0
        hist = variation.init_history(fnp) if k_delay else None
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = episode.initial_state(scn, self.spec)
        mujoco.mj_forward(m, d)
        cs, acc = agent.start(mc, d, scn, duration)
        dt = m.opt.timestep * episode.CTRL_SUBSTEPS
        n = int(round(duration / dt))
        rec = [] if trace else None
        t0 = time.perf_counter()
        kw = {} if self.ground is None else {"ground": self.ground}
        # The applied forces change only with the push: both tables once, one picked a step.
        forces = {on: episode.external_forces(fnp, mc, scn, None, on=np.bool_(on))
                  for on in (False, True)}
        # MjData's arrays once (each d.<field> access builds a new view of the same buffer)
        qpos, qvel, d_ctrl, d_xfrc = d.qpos, d.qvel, d.ctrl, d.xfrc_applied
        substeps = episode.CTRL_SUBSTEPS
        for i in range(n):
            if noisy:
                kw["noise_step"] = i
            obs, ctrl, cs, info = agent.act(mc, cs, d, scn, dt, **kw)
            if hist is not None:
                hist, applied = variation.delay(fnp, hist, np.asarray(ctrl, float), k_delay)
                d_ctrl[:] = applied
            else:
                d_ctrl[:] = ctrl
            d_xfrc[:] = forces[bool(episode.push_on(fnp, scn, i * dt))]
            mujoco.mj_step(m, d, substeps)
            finite = _all_finite(qpos) and _all_finite(qvel)
            acc = episode.record(fnp, acc, obs, d_ctrl.copy(), info, scn, (i + 1) * dt, dt,
                                 qvel[ACT_QVEL], mc, diverged=not finite)
            if rec is not None:
                from mjx_walk.descriptors import forward_speed
                v_fw = float(forward_speed(np, obs, scn.slope))
                rec.append(((i + 1) * dt, obs.com.copy(), float(obs.pitch), v_fw,
                            d.xpos.copy(), d.geom_xpos[mc.foot_geom_ids.reshape(-1)].copy(),
                            int(cs.stance), np.array(ctrl, float), d.ctrl.copy()))
                if render_fn is not None:
                    render_fn(m, d, i)
            if bool(acc.fell):
                break
        wall = time.perf_counter() - t0
        acc = metrics.Acc(*[np.asarray(a) for a in acc])  # numpy arrays, whatever fnp gave
        summary = episode.summarize(np, acc, scn, mc)
        summary["wall_s"] = wall
        tr = None
        if rec:
            cols = list(zip(*rec, strict=True))
            tr = Trace(*[np.asarray(c) for c in cols])
        return summary, acc, tr


def replay_json(runner: Runner, agent, scn: Scenario, duration: float, *,
                policy: str, controller: str = "descriptive", trace: bool = False,
                render_fn=None):
    """Run one scenario and build the interface.md ``replay`` JSON object."""
    summary, acc, tr = runner.run(agent, scn, duration, trace=trace, render_fn=render_fn)
    out = metrics.to_json(summary, acc, scn, duration=duration, backend="cpu",
                          controller=controller, policy=policy, wall_s=summary["wall_s"])
    from mjx_walk import terrain

    out.update(terrain.record(runner.terrain, int(np.asarray(scn.seed))))
    return out, tr
