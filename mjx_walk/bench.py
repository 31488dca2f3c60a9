"""Throughput of the closed-loop descriptive-controller rollout (``mjx-walk bench``), each
batch size beside MJX physics alone on recorded walking states (``mjx_physics_only``).

Each measurement is one JSON-ready dict: batch size, physics steps per second (environments x
physics steps / wall time of a compiled call), compile time, device and peak device memory.
Peers (plain MuJoCo ``mujoco.rollout`` open loop on all CPU threads, Brax walker2d under random
actions) come from :mod:`mjx_walk.bench_peers`; the CPU runner is timed on one thread.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator

import numpy as np

from mjx_walk import host, scenario
from mjx_walk import model as robot
from mjx_walk import params as P


def _device_info() -> dict:
    import jax

    d = jax.devices()[0]
    mem = None
    try:
        stats = d.memory_stats() or {}
        mem = stats.get("peak_bytes_in_use")
    except Exception:  # CPU devices have no memory stats
        mem = None
    return {"device": host.device_description(), "peak_bytes": mem, "jax": jax.__version__}


def _policy(spec: robot.RobotSpec | None) -> dict:
    """The parameters a benchmark walks with: the shipped policy on the shipped robot, the
    hand-set defaults on another."""
    from mjx_walk import policy_io

    return (policy_io.load_policy(policy_io.SHIPPED)[0] if spec is None
            else P.default_params())


def rollout_throughput(batch: int, duration: float, spec: robot.RobotSpec | None = None,
                       repeats: int = 2, terrain=None, solver: tuple = ()) -> dict:
    """Closed-loop MJX rollout of ``batch`` environments (one parameter set, :func:`_policy`;
    a grid of speeds and slopes cycled over the batch) for ``duration`` simulated seconds;
    ``terrain`` (a :class:`mjx_walk.terrain.Terrain`): each environment on its own ground of it
    (random kinds: environment i draws seed i), the height-field model; ``solver``: MuJoCo
    solver overrides (:func:`mjx_walk.model.parse_solver`)."""
    import jax
    import jax.numpy as jnp

    from mjx_walk import rollout
    from mjx_walk import terrain as T

    sim = rollout.Sim(spec, terrain=terrain, solver=solver)
    fn = rollout.make_batch_rollout(sim, duration)
    speeds = np.linspace(0.4, 1.6, 7)
    slopes = np.linspace(-5, 5, 5)
    cells = [scenario.make(speeds[i % 7], slopes[(i // 7) % 5], None, "walking", 0)
             for i in range(min(batch, 35))]
    reps = [cells[i % len(cells)] for i in range(batch)]
    scn = scenario.stack(reps)
    q, v = sim.initial_states(scn)
    args = ({k: jnp.asarray(np.asarray(a)[None], jnp.float32) for k, a in _policy(spec).items()},
            scenario.Scenario(*[jnp.asarray(np.asarray(x)) for x in scn]),
            jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32))
    if sim.uneven:
        args += (jnp.asarray(T.profiles(sim.terrain, np.arange(batch)), jnp.float32),)
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    steps = int(round(duration / float(sim.m.opt.timestep)))
    fell = float(np.mean(np.asarray(out["fell"])))
    s = spec or robot.RobotSpec()
    rec = {"name": "mjx_walk_closed_loop", "batch": batch, "physics_steps": steps,
           "physics_steps_per_s": batch * steps / best, "wall_s": best, "compile_s": compile_s,
           "realtime_factor": batch * duration / best, "fell_fraction": fell,
           "iterations": int(sim.m.opt.iterations),
           "ls_iterations": int(sim.m.opt.ls_iterations),  # as solved (--solver included)
           "model_hash": robot.model_hash(s)}
    if sim.uneven:
        rec["terrain"] = sim.terrain.spec
    if solver:
        rec["solver"] = dict(solver)
    rec.update(_device_info())
    return rec


def recorded_walk(duration: float, spec: robot.RobotSpec | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """States of a walk to run the physics alone from: the shipped policy (the hand-set one on
    another robot) walking at 0.65 m/s on the level from a walking start, ``duration`` s in
    plain MuJoCo; the torques that acted, replayed open loop from the same start (the same
    trajectory), give ``(qpos, qvel, ctrl)`` before each control step, ``(T, nq)``, ``(T, nv)``,
    ``(T, nu)``."""
    import mujoco

    from mjx_walk import cpu, episode
    from mjx_walk.arrays import fnp, scalars

    runner = cpu.Runner(spec)
    params = _policy(spec)
    scn = scenario.make(0.65, 0.0, None, "walking")
    _, _, tr = runner.run(params, scn, duration, trace=True)
    m, d, mc = runner.m, runner.d, runner.mc
    sc = scenario.Scenario(**scalars(scn._asdict()))
    f = np.array(episode.external_forces(fnp, mc, sc, None, on=np.bool_(False)))
    mujoco.mj_resetData(m, d)
    d.qpos[:], d.qvel[:] = episode.initial_state(sc, runner.spec)
    mujoco.mj_forward(m, d)
    qs, vs = [], []
    for u in tr.applied:
        qs.append(d.qpos.copy())
        vs.append(d.qvel.copy())
        d.ctrl[:] = u
        d.xfrc_applied[:] = f
        mujoco.mj_step(m, d, episode.CTRL_SUBSTEPS)
    return np.asarray(qs), np.asarray(vs), np.asarray(tr.applied)


def physics_only_throughput(batch: int, duration: float, spec: robot.RobotSpec | None = None,
                            repeats: int = 2, solver: tuple = ()) -> dict:
    """The fair reference of a closed-loop row: MJX physics alone (``mjx.step`` x
    ``ctrl_substeps`` per control step, ``duration`` s of control steps scanned, batched like
    the closed loop) from states of a recorded walk (:func:`recorded_walk`, environment b
    starting at its state b mod T), each environment replaying the walk's torques from there
    open loop: no controller, no descriptors, no metrics."""
    import jax
    import jax.numpy as jnp

    from mjx_walk import episode, rollout

    sim = rollout.Sim(spec, solver=solver)
    qs, vs, us = recorded_walk(max(duration, 1.0), spec)
    n_rec = len(us)
    n = int(round(duration / (float(sim.m.opt.timestep) * episode.CTRL_SUBSTEPS)))
    start = np.arange(batch) % n_rec
    mx = sim.mx
    u_all = jnp.asarray(us, jnp.float32)

    def one(q, v, i0):
        d = rollout.start_data(mx, q, v)  # as the closed loop starts

        def body(d, k):
            d = d.replace(ctrl=u_all[(i0 + k) % n_rec])
            return rollout.substeps(mx, d), None  # as the closed loop runs them

        d, _ = jax.lax.scan(body, d, jnp.arange(n))
        return d.qpos

    fn = jax.jit(jax.vmap(one))
    args = (jnp.asarray(qs[start], jnp.float32), jnp.asarray(vs[start], jnp.float32),
            jnp.asarray(start, jnp.int32))
    t0 = time.perf_counter()
    compiled = fn.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    steps = n * episode.CTRL_SUBSTEPS
    rec = {"name": "mjx_physics_only", "batch": batch, "physics_steps": steps,
           "physics_steps_per_s": batch * steps / best, "wall_s": best, "compile_s": compile_s,
           "finite_fraction": float(np.mean(np.isfinite(np.asarray(out)).all(axis=-1))),
           "model_hash": robot.model_hash(spec or robot.RobotSpec())}
    if solver:
        rec["solver"] = dict(solver)
    rec.update(_device_info())
    return rec


CPU_RUNNER_REPEATS = 5  # episodes timed, each beside its raw mj_step replay


def cpu_runner_throughput(duration: float, spec: robot.RobotSpec | None = None,
                          repeats: int = CPU_RUNNER_REPEATS) -> dict:
    """The plain-MuJoCo CPU runner (numpy controller), one thread, one episode (1 m/s, level,
    walking start), beside raw ``mj_step`` of the same model on the same trajectory: the
    episode's applied torques and forces replayed open loop (``mj_step_*`` keys), so
    ``physics_fraction`` (raw physics wall / runner wall) shows what the controller, the
    descriptors and the metrics cost on top of the physics. Both on this process's one thread,
    timed back to back ``repeats`` times (a loaded machine slows both alike); the row's walls
    are the medians, ``realtime_factor_range`` the slowest and fastest episode (one 10 s
    episode is a third of a second of wall, and its time varies by +-30 % from run to run on a
    shared 2-core machine)."""
    import mujoco

    from mjx_walk import cpu, episode

    runner = cpu.Runner(spec)
    params = P.default_params()
    scn = scenario.make(1.0, 0.0, None, "walking")
    runner.run(params, scn, min(duration, 0.5))  # warm the caches and the imports
    replay = _mj_step_inputs(runner, params, scn, duration)  # the same trajectory every time
    walls, raws = [], []
    for _ in range(max(int(repeats), 1)):
        t0 = time.perf_counter()
        summary, _, _ = runner.run(params, scn, duration)
        walls.append(time.perf_counter() - t0)
        raws.append(_mj_step_replay(runner, *replay))
    wall, raw_wall = float(np.median(walls)), float(np.median(raws))
    sim_s = float(summary["sim_s"])
    steps = int(round(sim_s / runner.m.opt.timestep))
    return {"name": "cpu_runner_one_thread", "batch": 1, "physics_steps": steps,
            "physics_steps_per_s": steps / wall, "wall_s": wall,
            "realtime_factor": sim_s / wall, "repeats": len(walls),
            "realtime_factor_range": [sim_s / max(walls), sim_s / min(walls)],
            "mj_step_wall_s": raw_wall, "mj_step_physics_steps_per_s": steps / raw_wall,
            "mj_step_realtime_factor": sim_s / raw_wall, "physics_fraction": raw_wall / wall,
            "ctrl_substeps": episode.CTRL_SUBSTEPS, "cpu": host.cpu_model(), "threads": 1,
            "mujoco": mujoco.__version__}


def _mj_step_inputs(runner, params: dict, scn, duration: float):
    """What :func:`_mj_step_replay` replays: the episode's scenario (scalars), its applied
    torques (the runner's trace) and the external forces of each control step."""
    from mjx_walk import episode
    from mjx_walk.arrays import fnp, scalars

    _, _, tr = runner.run(params, scn, duration, trace=True)
    s = scenario.Scenario(**scalars(scn._asdict()))
    dt = runner.m.opt.timestep * episode.CTRL_SUBSTEPS
    forces = [np.array(episode.external_forces(fnp, runner.mc, s, i * dt))
              for i in range(len(tr.t))]
    return s, tr.applied, forces


def _mj_step_replay(runner, s, applied, forces) -> float:
    """Wall time (s) of the episode's physics alone (:func:`_mj_step_inputs`): its applied
    torques and external forces written each control step, ``mj_step`` for each physics step,
    from the same initial state (the same trajectory, deterministic, so the same contacts)."""
    import mujoco

    from mjx_walk import episode

    m, d = runner.m, runner.d
    mujoco.mj_resetData(m, d)
    d.qpos[:], d.qvel[:] = episode.initial_state(s, runner.spec)
    mujoco.mj_forward(m, d)
    t0 = time.perf_counter()
    for u, f in zip(applied, forces, strict=True):
        d.ctrl[:] = u
        d.xfrc_applied[:] = f
        mujoco.mj_step(m, d, episode.CTRL_SUBSTEPS)
    return time.perf_counter() - t0


def run(sizes: list[int], duration: float, *, peers: bool = False,
        cpu_runner: bool = False, levers: bool = False,
        peer_sizes: list[int] | None = None, lever_size: int | None = None,
        spec: robot.RobotSpec | None = None, physics: bool = True,
        terrain=None, solver: tuple = ()) -> Iterator[dict]:
    """Yield one measurement dict per batch size (and per peer / lever when asked);
    ``physics``: after each closed-loop row its physics-only reference
    (:func:`physics_only_throughput`, with ``closed_loop_ratio``); ``spec``: the robot
    (``--robot``; default the shipped one); ``terrain``: after each closed-loop row on the flat
    floor, the same batch with every environment on its own ground of it (``--terrain``);
    ``solver``: MuJoCo solver overrides of the closed-loop and physics-only rows (``--solver``).
    """
    base = spec or robot.RobotSpec()

    def reference(closed: dict, b: int, solver: tuple) -> dict:
        ref = physics_only_throughput(b, duration, spec, solver=solver)
        ref["closed_loop_ratio"] = closed["physics_steps_per_s"] / ref["physics_steps_per_s"]
        return ref

    for b in sizes:
        closed = rollout_throughput(b, duration, spec, solver=solver)
        yield closed
        if terrain is not None:
            yield rollout_throughput(b, duration, spec, terrain=terrain, solver=solver)
        if physics:
            yield reference(closed, b, solver)
    if levers:  # each of model.SOLVER_LEVERS at one batch, closed loop then physics alone
        b = lever_size or max(sizes)
        for name, text in robot.SOLVER_LEVERS.items():
            lever = robot.parse_solver(text)
            closed = dict(rollout_throughput(b, duration, spec, solver=lever), lever=name)
            yield closed
            if physics:
                yield dict(reference(closed, b, lever), lever=name)
    if cpu_runner:
        yield cpu_runner_throughput(min(duration, 10.0), spec)
    if peers:
        from mjx_walk import bench_peers

        steps = int(round(duration / 0.002))
        xml = robot.build_mjcf(base)
        ps = peer_sizes or sizes
        yield from bench_peers.bench_mujoco_rollout(xml, ps, steps, nthread=os.cpu_count())
        yield from bench_peers.bench_brax_walker2d(ps, max(1, steps // 4))
