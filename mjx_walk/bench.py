"""Throughput of the closed-loop descriptive-controller rollout (``mjx-walk bench``).

Each measurement is one JSON-ready dict: batch size, physics steps per second (environments x
physics steps / wall time of a compiled call), compile time, device and peak device memory.
Peers (plain MuJoCo ``mujoco.rollout`` open loop on all CPU threads, Brax walker2d under random
actions) come from :mod:`mjx_walk.bench_peers`; the CPU runner is timed on one thread.
"""

from __future__ import annotations

import dataclasses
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
    return {"device": f"{d.platform}:{getattr(d, 'device_kind', '')}", "peak_bytes": mem,
            "jax": jax.__version__}


def rollout_throughput(batch: int, duration: float, spec: robot.RobotSpec | None = None,
                       repeats: int = 2) -> dict:
    """Closed-loop MJX rollout of ``batch`` environments (one parameter set, a grid of speeds
    and slopes cycled over the batch) for ``duration`` simulated seconds."""
    import jax
    import jax.numpy as jnp

    from mjx_walk import rollout

    sim = rollout.Sim(spec)
    fn = rollout.make_batch_rollout(sim, duration)
    speeds = np.linspace(0.4, 1.6, 7)
    slopes = np.linspace(-5, 5, 5)
    cells = [scenario.make(speeds[i % 7], slopes[(i // 7) % 5], None, "walking", 0)
             for i in range(min(batch, 35))]
    reps = [cells[i % len(cells)] for i in range(batch)]
    scn = scenario.stack(reps)
    q, v = sim.initial_states(scn)
    args = ({k: jnp.asarray(a[None], jnp.float32) for k, a in P.default_params().items()},
            scenario.Scenario(*[jnp.asarray(np.asarray(x)) for x in scn]),
            jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32))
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
           "iterations": s.iterations, "ls_iterations": s.ls_iterations}
    rec.update(_device_info())
    return rec


def cpu_runner_throughput(duration: float) -> dict:
    """The plain-MuJoCo CPU runner (numpy controller), one thread, one episode."""
    from mjx_walk import cpu

    runner = cpu.Runner()
    t0 = time.perf_counter()
    summary, _, _ = runner.run(P.default_params(), scenario.make(1.0, 0.0, None, "walking"),
                               duration)
    wall = time.perf_counter() - t0
    steps = int(round(float(summary["sim_s"]) / runner.m.opt.timestep))
    return {"name": "cpu_runner_one_thread", "batch": 1, "physics_steps": steps,
            "physics_steps_per_s": steps / wall, "wall_s": wall,
            "realtime_factor": float(summary["sim_s"]) / wall, "cpu": host.cpu_model(),
            "threads": 1}


def run(sizes: list[int], duration: float, *, peers: bool = False,
        cpu_runner: bool = False, levers: bool = False,
        peer_sizes: list[int] | None = None, lever_size: int | None = None) -> Iterator[dict]:
    """Yield one measurement dict per batch size (and per peer / lever when asked)."""
    for b in sizes:
        yield rollout_throughput(b, duration)
    if levers:
        b = lever_size or max(sizes)
        for it, ls in ((1, 4), (2, 4), (4, 8), (8, 16)):
            spec = dataclasses.replace(robot.RobotSpec(), iterations=it, ls_iterations=ls)
            rec = rollout_throughput(b, duration, spec)
            rec["lever"] = f"iterations={it},ls_iterations={ls}"
            yield rec
    if cpu_runner:
        yield cpu_runner_throughput(min(duration, 10.0))
    if peers:
        from mjx_walk import bench_peers

        steps = int(round(duration / 0.002))
        xml = robot.build_mjcf()
        ps = peer_sizes or sizes
        yield from bench_peers.bench_mujoco_rollout(xml, ps, steps, nthread=os.cpu_count())
        yield from bench_peers.bench_brax_walker2d(ps, max(1, steps // 4))
