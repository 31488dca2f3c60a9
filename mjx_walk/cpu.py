"""The plain-MuJoCo CPU runner (``mujoco.mj_step``): the same controller, scenarios and metrics
as the MJX rollout, with no JAX at run time."""

from __future__ import annotations

import time
from typing import NamedTuple

import mujoco
import numpy as np

from mjx_walk import episode, metrics, variation
from mjx_walk import model as robot
from mjx_walk.scenario import Scenario

ACT_QVEL = np.array([3, 4, 5, 6, 7, 8])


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


class Descriptive:
    """The descriptive controller as a CPU agent: :mod:`mjx_walk.episode` with numpy params.

    An agent has ``start(mc, d, scn, duration) -> (state, acc)`` and
    ``act(mc, state, d, scn, dt) -> (obs, ctrl, state, info)``; the LIPM baseline is another.
    """

    name = "descriptive"

    def __init__(self, params: dict):
        self.p = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}

    def start(self, mc, d, scn, duration):
        self.pc = episode.policy_at(np, self.p, scn)  # the command is fixed for the episode
        return episode.start(np, self.pc, mc, d, scn, duration)

    def act(self, mc, cs, d, scn, dt, noise_step=None, ground=None):
        return episode.act(np, self.pc, mc, cs, d, scn, dt, noise_step=noise_step,
                           ground=ground)


class Runner:
    """Holds one compiled model and data; :meth:`run` plays one scenario."""

    def __init__(self, spec: robot.RobotSpec | None = None, terrain=None):
        """``terrain``: a :class:`mjx_walk.terrain.Terrain` (step terrain built into the model)
        or None (flat)."""
        from mjx_walk import terrain as T

        self.spec = spec or robot.RobotSpec()
        self.terrain = T.nonflat(terrain)
        self.m, self.ground = T.load_model(spec, self.terrain)
        self.d = mujoco.MjData(self.m)
        self.mc = robot.model_consts(self.m, self.spec)
        self.var = variation.CpuModelVariation(self.m)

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
        scn = Scenario(*[np.asarray(x) for x in scn])
        self.var.apply(scn.mass_scale, scn.friction)
        k_delay = int(scn.delay_steps)
        noisy = float(scn.obs_noise) != 0.0
        hist = variation.init_history(np) if k_delay else None
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = episode.initial_state(scn, self.spec)
        mujoco.mj_forward(m, d)
        cs, acc = agent.start(mc, d, scn, duration)
        dt = m.opt.timestep * episode.CTRL_SUBSTEPS
        n = int(round(duration / dt))
        rec = [] if trace else None
        t0 = time.perf_counter()
        kw = {} if self.ground is None else {"ground": self.ground}
        for i in range(n):
            if noisy:
                kw["noise_step"] = i
            obs, ctrl, cs, info = agent.act(mc, cs, d, scn, dt, **kw)
            if hist is not None:
                hist, applied = variation.delay(np, hist, np.asarray(ctrl, float), k_delay)
                d.ctrl[:] = applied
            else:
                d.ctrl[:] = ctrl
            d.xfrc_applied[:] = episode.external_forces(np, mc, scn, i * dt)
            for _ in range(episode.CTRL_SUBSTEPS):
                mujoco.mj_step(m, d)
            finite = bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
            acc = episode.record(np, acc, obs, d.ctrl.copy(), info, scn, (i + 1) * dt, dt,
                                 d.qvel[ACT_QVEL], diverged=not finite)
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

    out.update(terrain.record(runner.terrain))
    return out, tr
