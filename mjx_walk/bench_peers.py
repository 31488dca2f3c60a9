"""Peer throughput benchmarks: plain MuJoCo ``mujoco.rollout`` and Brax's ``walker2d`` MJX env.

Standalone on purpose (no other ``mjx_walk`` imports), so it can be copied onto the GPU machine
with only the checkout on ``PYTHONPATH``. Every benchmark returns a list of plain, JSON-ready
dicts, one per batch size, with these keys:

- ``name``: benchmark name (``"mujoco_rollout"`` or ``"brax_walker2d"``).
- ``backend``: ``"mujoco-cpu"`` or ``"brax-mjx"``.
- ``batch``: number of parallel simulations.
- ``steps``: timed steps per simulation (rollout: physics steps; walker2d: env steps).
- ``n_frames``: physics steps per counted step (1 for rollout, the frame skip for walker2d).
- ``physics_steps``: ``batch * steps * n_frames`` physics steps in the timed run.
- ``physics_steps_per_s``: ``physics_steps / wall_s`` (physics steps per second).
- ``wall_s``: steady-state wall time of the timed run, seconds (after one warm-up run).
- ``compile_s``: JAX lower+compile time, seconds (``None`` for plain MuJoCo).
- ``warmup_s``: wall time of the untimed warm-up run, seconds.
- ``nthread``: CPU threads used (rollout), ``None`` for JAX.
- ``device``: device string (CPU model / core count for rollout, ``str(jax.devices()[0])``).
- ``peak_bytes_in_use``: JAX device memory peak since process start, bytes (so it covers
  earlier, smaller batch sizes of the same call too), ``None`` where not reported (CPU).
- ``timestep_s``: physics timestep, seconds.
- ``sim_time_s``: simulated time reached at the end of the timed run, seconds (mean over
  the batch); equals ``steps * n_frames * timestep_s`` when every physics step is counted.
- ``versions``: package versions (python, numpy, mujoco, mujoco-mjx, jax, jaxlib, brax).

CLI: ``python -m mjx_walk.bench_peers --which rollout|walker2d --batch 1024,2048 --steps N``
prints one JSON object per line.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import importlib.util
import json
import os
import pathlib
import platform
import sys
import time
from typing import Any

import numpy as np

__all__ = [
    "bench_brax_walker2d",
    "bench_mujoco_rollout",
    "brax_walker2d_xml",
    "versions",
]

# Cap on the rollout state buffer (bytes); longer rollouts run in chained segments.
_ROLLOUT_BUFFER_BYTES = 256 * 1024 * 1024


def versions() -> dict[str, str | None]:
    """Versions of Python and the packages these benchmarks depend on (``None`` if absent)."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("numpy", "mujoco", "mujoco-mjx", "jax", "jaxlib", "brax"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _cpu_name() -> str:
    """Human-readable CPU description, e.g. ``"cpu: AMD EPYC 7763 (16 logical cores)"``."""
    from mjx_walk import host

    return f"cpu: {host.cpu_model()} ({os.cpu_count()} logical cores)"


def brax_walker2d_xml() -> str:
    """MJCF text of Brax's ``walker2d`` asset (the model ``bench_brax_walker2d`` steps).

    Useful as the default ``xml`` for ``bench_mujoco_rollout``, so both peers step the same model.
    Found without importing brax (which imports MJX and prints warp import messages to stdout).
    """
    spec = importlib.util.find_spec("brax")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("brax is not installed")
    root = pathlib.Path(next(iter(spec.submodule_search_locations)))
    return (root / "envs" / "assets" / "walker2d.xml").read_text(encoding="utf-8")


def _import_brax_envs() -> Any:
    """``brax.envs``, imported with its stdout chatter (MJX's warp import notes) sent to stderr."""
    with contextlib.redirect_stdout(sys.stderr):
        from brax import envs
    return envs


def bench_mujoco_rollout(
    xml: str,
    batch_sizes: list[int],
    steps: int,
    nthread: int | None = None,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Open-loop multi-threaded ``mujoco.rollout`` throughput on the CPU.

    For each batch size, ``batch`` copies of the model start from the model's initial state
    (``qpos0``, zero velocity) and are stepped ``steps`` physics steps under uniform random
    controls drawn once within ``ctrlrange`` (zero controls if the model has no actuators).
    One persistent ``mujoco.rollout.Rollout`` thread pool with ``nthread`` threads (one
    ``MjData`` per thread) is reused for all batch sizes. Each batch size runs once untimed
    (warm-up: thread start, page faults of the output buffers), then once timed.

    The per-step state output (``batch x steps x nstate`` float64) is part of what ``rollout``
    does; to bound memory, runs whose buffer would exceed 256 MiB are split into segments of
    steps, each starting from the last state of the previous one (the solver warm start is not
    carried across segment boundaries).

    Args:
        xml: MJCF model text.
        batch_sizes: numbers of parallel rollouts.
        steps: physics steps per rollout (each of ``timestep_s`` seconds of simulated time).
        nthread: CPU threads; ``None`` means ``os.cpu_count()``. ``1`` runs on the calling thread.
        seed: seed of the random controls.

    Returns:
        One dict per batch size (keys in the module docstring); ``physics_steps_per_s`` is
        ``batch * steps / wall_s``.
    """
    import mujoco
    from mujoco import rollout as mj_rollout

    if steps <= 0:
        raise ValueError("steps must be positive")
    nthread = (os.cpu_count() or 1) if nthread is None else int(nthread)
    if nthread < 1:
        raise ValueError("nthread must be >= 1")

    model = mujoco.MjModel.from_xml_string(xml)
    data0 = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    nstate = mujoco.mj_stateSize(model, spec)
    state0 = np.empty(nstate, dtype=np.float64)
    mujoco.mj_getState(model, data0, state0, spec)
    datas = [mujoco.MjData(model) for _ in range(nthread)]
    rng = np.random.default_rng(seed)
    vers = versions()
    results: list[dict[str, Any]] = []

    # nthread == 1: a pool of 0 threads runs rollouts on the calling thread.
    with mj_rollout.Rollout(nthread=0 if nthread == 1 else nthread) as pool:
        for batch in batch_sizes:
            if batch <= 0:
                raise ValueError("batch sizes must be positive")
            seg = max(1, min(steps, _ROLLOUT_BUFFER_BYTES // (8 * batch * nstate)))
            if model.nu:
                lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
                limited = model.actuator_ctrllimited.astype(bool)
                lo = np.where(limited, lo, -1.0)
                hi = np.where(limited, hi, 1.0)
                control = rng.uniform(lo, hi, size=(batch, seg, model.nu))
            else:
                control = np.zeros((batch, seg, 0))
            state_buf = np.empty((batch, seg, nstate), dtype=np.float64)
            sens_buf = np.empty((batch, seg, model.nsensordata), dtype=np.float64)

            def run(
                batch: int = batch,
                seg: int = seg,
                control: np.ndarray = control,
                state_buf: np.ndarray = state_buf,
                sens_buf: np.ndarray = sens_buf,
            ) -> tuple[float, float]:
                init = np.tile(state0, (batch, 1))
                done = 0
                t0 = time.perf_counter()
                while done < steps:
                    n = min(seg, steps - done)
                    if n == seg:
                        st, sd, ctl = state_buf, sens_buf, control
                    else:  # contiguous views for the final, shorter segment
                        st = np.empty((batch, n, nstate))
                        sd = np.empty((batch, n, model.nsensordata))
                        ctl = np.ascontiguousarray(control[:, :n])
                    pool.rollout(model, datas, init, ctl, nstep=n, state=st, sensordata=sd)
                    init = st[:, -1].copy()  # buffer is overwritten next segment
                    done += n
                wall = time.perf_counter() - t0
                return wall, float(np.mean(init[:, 0]))  # state[0] is mjSTATE_TIME

            warm, _ = run()
            wall, sim_time = run()
            results.append(
                {
                    "name": "mujoco_rollout",
                    "backend": "mujoco-cpu",
                    "batch": int(batch),
                    "steps": int(steps),
                    "n_frames": 1,
                    "physics_steps": int(batch * steps),
                    "physics_steps_per_s": batch * steps / wall,
                    "wall_s": wall,
                    "compile_s": None,
                    "warmup_s": warm,
                    "nthread": nthread,
                    "device": _cpu_name(),
                    "peak_bytes_in_use": None,
                    "timestep_s": float(model.opt.timestep),
                    "segment_steps": int(seg),
                    "sim_time_s": sim_time,
                    "versions": vers,
                }
            )
    return results


def _env_n_frames(env: Any) -> int:
    """Physics steps per env step of a Brax ``PipelineEnv`` (its ``_n_frames`` frame skip).

    Cross-checked against ``env.dt / env.sys.opt.timestep`` (``PipelineEnv.dt`` is defined as
    ``sys.opt.timestep * n_frames`` in brax/envs/base.py).
    """
    n_frames = int(getattr(env, "_n_frames", 0) or getattr(env, "n_frames", 0))
    ratio = float(env.dt) / float(env.sys.opt.timestep)
    if n_frames <= 0:
        n_frames = round(ratio)
    if abs(ratio - n_frames) > 1e-6 * max(1.0, ratio):
        raise RuntimeError(f"n_frames {n_frames} disagrees with env.dt / timestep = {ratio}")
    return n_frames


def bench_brax_walker2d(batch_sizes: list[int], steps: int, seed: int = 0) -> list[dict[str, Any]]:
    """Brax ``walker2d`` (``backend="mjx"``) throughput under uniform random actions.

    For each batch size: one jitted function does a vmapped ``env.reset`` and a ``lax.scan`` of
    ``steps`` vmapped ``env.step`` calls, actions uniform in [-1, 1] drawn inside the scan. The
    env has no auto-reset wrapper, so fallen walkers keep being simulated (same physics cost).
    ``compile_s`` is the ``jit(...).lower(...).compile()`` time; the compiled function then runs
    once untimed (``warmup_s``) and once timed (``wall_s``), each ended by
    ``jax.block_until_ready``. The timed run includes the (cheap) reset.

    Args:
        batch_sizes: numbers of parallel environments.
        steps: env steps per environment; each is ``n_frames`` physics steps (4 for walker2d).
        seed: PRNG seed.

    Returns:
        One dict per batch size (keys in the module docstring); ``physics_steps_per_s`` is
        ``batch * steps * n_frames / wall_s``.
    """
    import jax
    import jax.numpy as jnp

    envs = _import_brax_envs()

    if steps <= 0:
        raise ValueError("steps must be positive")
    env = envs.get_environment("walker2d", backend="mjx")
    n_frames = _env_n_frames(env)
    action_size = int(env.action_size)
    dev = jax.devices()[0]
    vers = versions()
    results: list[dict[str, Any]] = []

    def rollout(key: jax.Array, batch: int) -> tuple[jax.Array, jax.Array]:
        key_reset, key_act = jax.random.split(key)
        state = jax.vmap(env.reset)(jax.random.split(key_reset, batch))

        def body(carry: Any, k: jax.Array) -> tuple[Any, None]:
            act = jax.random.uniform(k, (batch, action_size), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(carry, act), None

        state, _ = jax.lax.scan(body, state, jax.random.split(key_act, steps))
        ps = state.pipeline_state
        return ps.qpos, jnp.sum(state.done), jnp.mean(ps.time)

    for batch in batch_sizes:
        if batch <= 0:
            raise ValueError("batch sizes must be positive")
        key = jax.random.key(seed)
        t0 = time.perf_counter()
        compiled = jax.jit(rollout, static_argnums=1).lower(key, int(batch)).compile()
        compile_s = time.perf_counter() - t0

        t0 = time.perf_counter()
        jax.block_until_ready(compiled(key))
        warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        qpos, ndone, sim_time = jax.block_until_ready(compiled(jax.random.key(seed + 1)))
        wall = time.perf_counter() - t0
        if not bool(jnp.all(jnp.isfinite(qpos))):
            raise FloatingPointError("walker2d rollout produced non-finite qpos")

        peak: int | None = None
        try:
            stats = dev.memory_stats()
        except Exception:  # noqa: BLE001 - backends without memory stats
            stats = None
        if stats and "peak_bytes_in_use" in stats:
            peak = int(stats["peak_bytes_in_use"])

        results.append(
            {
                "name": "brax_walker2d",
                "backend": "brax-mjx",
                "batch": int(batch),
                "steps": int(steps),
                "n_frames": n_frames,
                "physics_steps": int(batch * steps * n_frames),
                "physics_steps_per_s": batch * steps * n_frames / wall,
                "env_steps_per_s": batch * steps / wall,
                "wall_s": wall,
                "compile_s": compile_s,
                "warmup_s": warm,
                "nthread": None,
                "device": f"{dev.platform}:{dev.id} {getattr(dev, 'device_kind', '')}".strip(),
                "peak_bytes_in_use": peak,
                "timestep_s": float(env.sys.opt.timestep),
                "done_at_end": int(ndone),
                "sim_time_s": float(sim_time),
                "versions": vers,
            }
        )
    return results


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; prints one JSON object per batch size and returns the exit status."""
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("--which", choices=["rollout", "walker2d"], required=True)
    p.add_argument("--batch", default="1024", help="comma-separated batch sizes")
    p.add_argument("--steps", type=int, default=1000, help="physics (rollout) or env steps")
    p.add_argument("--nthread", type=int, default=None, help="rollout threads (default: all)")
    p.add_argument("--xml", default=None, help="rollout model file (default: Brax walker2d.xml)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    batches = [int(b) for b in args.batch.split(",") if b.strip()]
    if args.which == "rollout":
        if args.xml is None:
            xml = brax_walker2d_xml()
        else:
            with open(args.xml, encoding="utf-8") as f:
                xml = f.read()
        rows = bench_mujoco_rollout(xml, batches, args.steps, args.nthread, seed=args.seed)
    else:
        rows = bench_brax_walker2d(batches, args.steps, seed=args.seed)
    for row in rows:
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
