"""``mjx-walk``: the command line. Parses flags, calls the layers below, nothing else.

Bad input exits with status 2 and one line on stderr (no traceback); a fall is a result (0).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from mjx_walk.evaluate import DRAW_SEED  # grid: the seed of the per-run LO:HI draws

DEFAULT_POLICY = Path(__file__).resolve().parent.parent / "checkpoints" / "default.npz"


class UsageError(Exception):
    """Bad user input: reported as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one clear line, exit 2 (argparse prints usage + error)
        raise UsageError(f"{self.prog}: {message}")


# ---- validation ---------------------------------------------------------------------------------
def _finite(name: str, x: float, lo: float | None = None, hi: float | None = None) -> float:
    if not math.isfinite(x):
        raise UsageError(f"--{name} must be finite, got {x}")
    if (lo is not None and x < lo) or (hi is not None and x > hi):
        raise UsageError(f"--{name} must be in [{lo}, {hi}], got {x}")
    return x


def _push(text: str | None):
    if text is None:
        return None
    try:
        f, d, s = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--push must be FORCE_N,DURATION_S,START_S, got {text!r}") from None
    from mjx_walk.scenario import MAX_PUSH_N

    _finite("push force", f, -MAX_PUSH_N, MAX_PUSH_N)
    _finite("push duration", d, 0.0, 5.0)
    _finite("push start", s, 0.0, 3600.0)
    return (f, d, s)


def _variation_spec(name: str, text, lo: float, hi: float):
    """``F`` or ``LO:HI`` (a per-run uniform draw, grid only) -> (lo, hi), checked."""
    if text is None:
        return None
    parts = str(text).split(":")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise UsageError(f"--{name} must be a number or LO:HI, got {text!r}") from None
    if len(vals) not in (1, 2):
        raise UsageError(f"--{name} must be a number or LO:HI, got {text!r}")
    for v in vals:
        _finite(name, v, lo, hi)
    if len(vals) == 2 and vals[1] < vals[0]:
        raise UsageError(f"--{name} {text!r}: LO must be <= HI")
    return (vals[0], vals[-1])


def _variation_args(a, *, ranges: bool = False) -> dict:
    """The model and sensing variation flags as ``(lo, hi)`` per name (lo == hi: one value)."""
    from mjx_walk import variation as V

    specs = {}
    for name, key, rng in (("mass-scale", "mass_scale", V.MASS_SCALE_RANGE),
                           ("friction", "friction", V.FRICTION_RANGE),
                           ("delay-ms", "delay_ms", V.DELAY_MS_RANGE),
                           ("obs-noise", "obs_noise", V.OBS_NOISE_RANGE)):
        sp = _variation_spec(name, getattr(a, key, None), *rng)
        if sp is None:
            continue
        if sp[0] != sp[1] and not ranges:
            raise UsageError(f"--{name} takes one value here, got a range")
        specs[key] = sp
    return specs


def _variation_values(a) -> dict:
    """The single-valued variation flags (replay, basin) as keyword arguments of
    :func:`mjx_walk.scenario.make`."""
    return {k: lo for k, (lo, _) in _variation_args(a).items()}


def _terrain_arg(a, speeds=None):
    """``--terrain`` -> a :class:`mjx_walk.terrain.Terrain` or None (flat), checked (with
    ``speeds``: that runs of them for ``--duration`` stay on the ground)."""
    text = getattr(a, "terrain", None)
    if text is None:
        return None
    from mjx_walk import terrain

    try:
        t = terrain.parse(text)
        if speeds is not None and terrain.nonflat(t) is not None:
            terrain.check_reach(speeds, a.duration)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if getattr(a, "controller", "descriptive") != "descriptive":
        raise UsageError("--terrain needs --controller descriptive")
    return t


def _varies(cells) -> bool:
    from mjx_walk import variation as V

    return any(not V.is_nominal(c) for c in cells)


def _scenario_args(a):
    from mjx_walk import scenario

    _finite("speed", a.speed, *scenario.SPEED_RANGE)
    _finite("slope", a.slope, *scenario.SLOPE_RANGE_DEG)
    _finite("duration", a.duration, 0.01, 3600.0)
    if a.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {a.seed}")
    var = _variation_values(a)
    return scenario.make(a.speed, a.slope, _push(a.push), a.start, a.seed, **var)


def _load(path: str, spec=None):
    """A policy file of the robot ``spec`` (None: the shipped robot), or exit 2 with one line."""
    from mjx_walk.policy_io import PolicyError, load_policy

    try:
        return load_policy(path, spec)
    except PolicyError as e:
        raise UsageError(str(e)) from None


def _solver_of(a, meta: dict) -> tuple:
    """The MuJoCo solver overrides a run uses: ``--solver`` where given (``--solver ''``: the
    nominal settings), else those the policy was tuned under (its file's ``solver``), else
    none; exit 2 with one line on a bad one."""
    from mjx_walk import model

    text = getattr(a, "solver", None)
    if text is None:
        text = (meta or {}).get("solver")
    try:
        return model.parse_solver(text)
    except ValueError as e:
        raise UsageError(str(e)) from None


def _load_base(path: str, spec=None):
    """A policy to start training from: one of the robot ``spec``, or one of the shipped robot
    (a warm start for another robot); exit 2 with one line if it is neither."""
    if spec is None:
        return _load(path)
    from mjx_walk.policy_io import PolicyError, load_policy

    try:
        return load_policy(path, spec)
    except PolicyError:
        return _load(path)


def _robot_spec(a):
    """``--robot`` of a command -> a RobotSpec, or None for the shipped robot (no flag or an
    empty object)."""
    over = _robot_arg(getattr(a, "robot", None))
    if not over:
        return None
    from mjx_walk import model

    return model.spec_from_overrides(over)


def _out_path(p: str | None) -> Path | None:
    if p is None:
        return None
    path = Path(p)
    if path.exists() and path.is_dir():
        raise UsageError(f"output path {p!r} is a directory")
    return path


# ---- replay --------------------------------------------------------------------------------------
_MUJOCO_GL_VALUES = ("", "egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1",
                     "disable", "disabled", "off", "false", "0")


def _choose_gl(fallback_gif: Path | None) -> bool:
    """Before MuJoCo is imported: pick a GL backend for --video (EGL, then OSMesa, on a headless
    machine). True if one works; False (with a fallback GIF) or UsageError (without) if none."""
    from mjx_walk import video

    current = os.environ.get("MUJOCO_GL", "").strip().lower()
    if current not in _MUJOCO_GL_VALUES:
        raise UsageError(f"MUJOCO_GL={current!r} is not a MuJoCo GL backend "
                         f"(egl, osmesa, glfw; unset it to choose automatically)")
    if video.ensure_gl_backend() is not None:
        return True
    if fallback_gif is None:
        raise UsageError(video.no_gl_message())
    return False


def _replay(a) -> dict:
    """Run one scenario as ``a`` (replay's flags) says; write its outputs; return the JSON."""
    outs = {k: _out_path(getattr(a, k, None)) for k in ("json", "plot", "snapshots", "video",
                                                        "gif")}
    fallback_gif = _out_path(getattr(a, "video_fallback_gif", None))
    for k, suffix in (("video", ".mp4"), ("gif", ".gif")):
        if outs[k] and outs[k].suffix.lower() != suffix:
            raise UsageError(f"--{k} writes {suffix[1:].upper()}: the file name must end in "
                             f"{suffix}, got {outs[k].name!r}")
    if a.backend == "mjx" and (outs["snapshots"] or outs["video"] or outs["gif"]):
        raise UsageError("--snapshots, --video and --gif need --backend cpu")
    if a.controller == "lipm" and a.backend == "mjx":
        raise UsageError("--controller lipm runs on --backend cpu only (its QP is CPU code)")
    scn = _scenario_args(a)
    ter = _terrain_arg(a, [a.speed])
    spec = _robot_spec(a)
    params, meta, kind = _load(a.policy, spec)  # neither imports MuJoCo
    if spec is not None and (kind != "descriptive" or a.controller != "descriptive"):
        raise UsageError("--robot replays a descriptive policy (lipm and descriptive+mlp run "
                         "on the shipped robot)")
    solver = _solver_of(a, meta)
    if solver and (kind != "descriptive" or a.controller != "descriptive"):
        raise UsageError("--solver replays a descriptive policy")
    if kind == "descriptive+mlp" and a.controller == "descriptive":
        a.controller = kind  # the file's MLP residual on top of its descriptive policy
        if _varies([scn]):
            raise UsageError("a descriptive+mlp policy runs without model/sensing variations")
        if ter is not None and a.backend == "mjx":
            raise UsageError("--terrain with a descriptive+mlp policy runs on --backend cpu only")
    # MuJoCo reads MUJOCO_GL once, when first imported: choose before anything imports it.
    if outs["video"] and not _choose_gl(fallback_gif):
        outs["video"], outs["gif"] = None, fallback_gif
    from mjx_walk import metrics

    trace = None
    media = {}
    if a.backend == "cpu":
        from mjx_walk import cpu, video

        runner = cpu.Runner(spec, terrain=ter, solver=solver)
        runner.set_ground(int(scn.seed))  # before a renderer uploads the height field
        if a.controller == "lipm":
            from mjx_walk.baseline.agent import LipmAgent

            agent = LipmAgent(runner.m)
        elif a.controller == "descriptive+mlp":
            from mjx_walk.residual import MLP, CpuAgent

            agent = CpuAgent(params, MLP(meta["mlp"]))
        else:
            agent = cpu.Descriptive(params)
        render = None
        if outs["video"]:
            try:
                render = video.Mp4Renderer(runner, scn, outs["video"],
                                           label=f"{a.controller} controller, "
                                                 f"policy {Path(a.policy).name}")
            except video.GLUnavailable as e:
                if fallback_gif is None:
                    raise UsageError(str(e)) from None
                outs["video"], outs["gif"] = None, fallback_gif
        try:
            result, trace = cpu.replay_json(
                runner, agent, scn, a.duration, policy=str(a.policy), controller=a.controller,
                trace=bool(outs["plot"] or outs["snapshots"] or outs["video"] or outs["gif"]),
                render_fn=render.frame if render else None)
        except BaseException:
            if render:
                render.abort()
            raise
        if render:
            try:
                n = render.close()
            except video.GLUnavailable as e:
                raise UsageError(str(e)) from None
            media["video"] = {"path": str(outs["video"]), "frames": n, "fps": render.fps,
                              "size": list(render.size), "render_s": round(render.render_s, 2)}
    else:
        from mjx_walk import rollout

        t0 = time.perf_counter()
        if a.controller == "descriptive+mlp":
            from mjx_walk import env as walk_env

            summary, acc, logs = walk_env.replay(params, meta["mlp"], scn, a.duration)
        else:
            summary, acc, logs = rollout.replay(params, scn, a.duration, vary=_varies([scn]),
                                                terrain=ter, spec=spec, solver=solver)
        result = metrics.to_json(summary, acc, scn, duration=a.duration, backend="mjx",
                                 controller=a.controller, policy=str(a.policy),
                                 wall_s=time.perf_counter() - t0)
        from mjx_walk import terrain

        result.update(terrain.record(ter, int(scn.seed)))  # as cpu.replay_json
        trace = logs
    if solver:
        result["solver"] = dict(solver)
    ids = None
    if outs["snapshots"] or outs["gif"]:
        import mujoco

        ids = {n: mujoco.mj_name2id(runner.m, mujoco.mjtObj.mjOBJ_BODY, n)
               for n in ("torso", "shank_l", "shank_r", "foot_l", "foot_r")}
    if outs["gif"]:
        from mjx_walk import video

        n = video.stick_figure_gif(trace, ids, result, outs["gif"])
        media["gif"] = {"path": str(outs["gif"]), "frames": n, "fps": video.GIF_FPS}
    result.update(media)
    from mjx_walk.policy_io import atomic_write_text

    if outs["json"]:
        atomic_write_text(outs["json"], json.dumps(result, indent=1))
    if outs["plot"]:
        from mjx_walk import plots

        plots.speed_and_footholds(trace, result, outs["plot"])
    if outs["snapshots"]:
        from mjx_walk import plots

        plots.snapshots(trace, ids, outs["snapshots"], slope_deg=a.slope)
    return result


def _media_lines(r: dict) -> list[str]:
    out = []
    if "video" in r:
        v = r["video"]
        out.append(f"wrote {v['path']}: {v['frames']} frames at {v['fps']} fps "
                   f"({v['size'][0]} x {v['size'][1]}, H.264)")
    if "gif" in r:
        g = r["gif"]
        out.append(f"wrote {g['path']}: stick figure, {g['frames']} frames at {g['fps']} fps")
    return out


def cmd_replay(a) -> int:
    r = _replay(a)
    if not a.json:
        print(json.dumps({k: v for k, v in r.items()
                          if k not in ("touchdown_times_s", "footholds_x", "step_speeds")}))
    for line in _media_lines(r):  # stdout stays one JSON object
        print(line, file=sys.stderr)
    return 0


def cmd_demo(a) -> int:
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {a.out!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    ns = argparse.Namespace(
        policy=a.policy, controller="descriptive", backend="cpu", speed=0.65, slope=0.0,
        duration=a.duration, start="rest", push="100,0.2,5", seed=0,
        json=str(out / "replay.json"), plot=str(out / "speed_footholds.png"),
        snapshots=str(out / "snapshots.png"), video=None if a.no_video else str(out / "walk.mp4"),
        gif=None, video_fallback_gif=str(out / "walk.gif"))
    r = _replay(ns)
    push = r["push"] or {}
    print(f"mjx-walk demo: {r['controller']} policy {Path(a.policy).name}, 0.65 m/s from rest, "
          f"push 100 N x 0.2 s at 5 s, {r['duration_s']:.0f} s in plain MuJoCo")
    print(f"  fell: {r['fell']}   steps: {r['steps']}   mean speed (last 5 s): "
          f"{r['mean_speed']:.3f} m/s")
    print(f"  steps to speed: {r['steps_to_speed']}   peak speed after push: "
          f"{push.get('peak_speed', float('nan')):.2f} m/s   recovery steps: "
          f"{push.get('recovery_steps')}")
    print(f"  stance knee {r['mean_stance_knee_deg']:.1f} deg, cost of transport "
          f"{r['cost_of_transport']:.2f}, {r['sim_s']:.1f} s simulated in {r['wall_s']:.1f} s"
          + (f" ({r['video']['render_s']:.1f} s of it rendering the video)" if "video" in r
             else ""))
    print(f"  wrote {out}/replay.json, speed_footholds.png, snapshots.png")
    if "video" in r:
        v = r["video"]
        print(f"  video: {v['path']} ({v['frames']} frames, {v['fps']} fps, real time)")
    elif "gif" in r:
        print(f"  no OpenGL backend works here, so no MP4: a stick-figure GIF instead, "
              f"{r['gif']['path']} ({r['gif']['frames']} frames)")
    return 0


# ---- grid ----------------------------------------------------------------------------------------
def grid_runs(flags: list[str]) -> list[dict]:
    """The runs table of ``mjx-walk grid FLAGS`` (the same flags, checked the same way; no
    printing, no files): what the batch studies in ``experiments/`` call in-process. Raises
    :class:`UsageError` (one line) on bad flags."""
    from mjx_walk import evaluate

    a = build_parser().parse_args(["grid", *flags])
    params, sweep, mlp, spec = _grid_sweep(a)
    return evaluate.run(params, sweep, backend=a.backend, policy=str(a.policy),
                        workers=a.workers or None, mlp=mlp, robot=spec)


def _grid_sweep(a):
    """``grid``'s flags -> (params, :class:`mjx_walk.evaluate.Sweep`, mlp or None, robot spec
    or None), every value checked (UsageError)."""
    from mjx_walk import evaluate, scenario

    try:
        speeds = scenario.parse_range(a.speeds)
        slopes = scenario.parse_range(a.slopes)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if speeds.size == 0 or (speeds <= 0).any():
        raise UsageError(f"--speeds {a.speeds!r}: every speed must be > 0 m/s")
    for v in speeds:
        _finite("speeds", float(v), *scenario.SPEED_RANGE)
    if not 1 <= a.seeds <= 100:
        raise UsageError("--seeds must be in 1..100")
    if a.draw_seed < 0:
        raise UsageError(f"--draw-seed must be >= 0, got {a.draw_seed}")
    for s in slopes:
        _finite("slopes", float(s), *scenario.SLOPE_RANGE_DEG)
    _finite("duration", a.duration, 0.01, 3600.0)
    push = _push(a.push)
    var = _variation_args(a, ranges=True)
    ter = _terrain_arg(a, speeds)
    spec = _robot_spec(a)
    params, meta, kind = _load(a.policy, spec)
    mlp = meta["mlp"] if kind == "descriptive+mlp" else None
    if mlp is not None and spec is not None:
        raise UsageError("--robot runs a descriptive policy (descriptive+mlp: the shipped robot)")
    if mlp is not None and a.backend == "mjx":  # the batched rollout has no residual network
        raise UsageError("grid with a descriptive+mlp policy runs on --backend cpu only")
    if mlp is not None and var:
        raise UsageError("a descriptive+mlp policy runs without model/sensing variations")
    for k in ("json", "plot"):
        _out_path(getattr(a, k))  # checked before any run
    starts = ("rest", "walking") if a.start == "both" else (a.start,)
    # Ranged variations: one uniform draw per run, reproducible from the run's index and the
    # draw seed (another --draw-seed: another draw of every run, e.g. a held-out one).
    solver = _solver_of(a, meta)
    if solver and mlp is not None:
        raise UsageError("--solver runs a descriptive policy")
    sweep = evaluate.Sweep(speeds=tuple(speeds), slopes_deg=tuple(slopes), starts=starts,
                           seeds=a.seeds, push=push, variation=var, draw_seed=a.draw_seed,
                           duration=a.duration, terrain=ter, solver=solver)
    return params, sweep, mlp, spec


def cmd_grid(a) -> int:
    from mjx_walk import evaluate

    params, sweep, mlp, spec = _grid_sweep(a)
    outs = {k: _out_path(getattr(a, k)) for k in ("json", "plot")}
    t0 = time.perf_counter()
    results = evaluate.run(params, sweep, backend=a.backend, policy=str(a.policy),
                           workers=a.workers or None, mlp=mlp, robot=spec)
    wall = time.perf_counter() - t0

    print(f"{'speed':>6} {'slope':>6} {'start':>7} {'seed':>4} {'fell':>5} {'mean_v':>7} "
          f"{'err%':>6} {'steps':>5} {'to_spd':>6} {'knee':>5} {'cad':>5} {'CoT':>5} {'ok':>3}")
    for r in results:
        err = 100 * r["speed_error"]
        print(f"{r['speed_cmd']:6.2f} {r['slope_deg']:6.1f} {r['start']:>7} {r['seed']:4d} "
              f"{str(r['fell']):>5} {r['mean_speed']:7.3f} {err:6.1f} {r['steps']:5d} "
              f"{str(r['steps_to_speed']):>6} {r['mean_stance_knee_deg']:5.1f} "
              f"{r['cadence_steps_per_s']:5.2f} {r['cost_of_transport']:5.2f} "
              f"{'yes' if r['accepted'] else 'no':>3}")
    n = evaluate.summarize(results)
    print(f"{n['within_speed']}/{n['runs']} runs walk within 10 % of the command; "
          f"{n['accepted']}/{n['runs']} "
          f"also meet knee <= 10 deg and cadence <= 2.5 steps/s ({a.backend}, {wall:.1f} s wall)")
    from mjx_walk.policy_io import atomic_write_text

    if outs["json"]:
        atomic_write_text(outs["json"], json.dumps(results, indent=1))
    if outs["plot"]:
        from mjx_walk import plots

        plots.grid_heatmap(results, outs["plot"])
    return 0


# ---- basin ---------------------------------------------------------------------------------------
def cmd_basin(a) -> int:
    from mjx_walk import basin, scenario

    _finite("speed", a.speed, *scenario.SPEED_RANGE)
    if a.speed <= 0:
        raise UsageError("--speed must be > 0 m/s for a basin (it pushes a walking robot)")
    _finite("slope", a.slope, *scenario.SLOPE_RANGE_DEG)
    _finite("push-duration", a.push_duration, 0.01, 1.0)
    _finite("after", a.after, 0.0, 3600.0)
    _finite("duration", a.duration, 0.01, 3600.0)
    if a.duration <= a.after + 1.0:
        raise UsageError(f"--duration ({a.duration} s) must exceed --after ({a.after} s) by more "
                         f"than 1 s (the push and the recovery happen after it)")
    try:
        imps = scenario.parse_range(a.impulses)
        phases = scenario.parse_range(a.phases)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if imps.size == 0 or phases.size == 0:
        raise UsageError("--impulses and --phases must not be empty")
    for j in imps:
        _finite("impulses", float(j), -scenario.MAX_PUSH_N * a.push_duration,
                scenario.MAX_PUSH_N * a.push_duration)
    for ph in phases:
        if not 0.0 <= float(ph) < 1.0:
            raise UsageError(f"--phases must lie in [0, 1), got {float(ph)}")
    var = _variation_values(a)
    rspec = _robot_spec(a)
    params, meta, kind = _load(a.policy, rspec)
    outs = {k: _out_path(getattr(a, k)) for k in ("json", "plot")}
    if a.speeds is not None or a.slopes is not None:
        return _basin_grid(a, basin, params, imps, phases, var, rspec, outs)
    spec = basin.BasinSpec(speed=a.speed, slope_deg=a.slope, impulses=tuple(float(j) for j in imps),
                           phases=tuple(float(p) for p in phases),
                           push_duration=a.push_duration, after=a.after, duration=a.duration)
    try:
        r = basin.measure(params, spec, backend=a.backend, policy=str(a.policy), variation=var,
                          workers=a.workers, robot=rspec)
    except basin.NoReferenceStep as e:
        raise UsageError(str(e)) from None
    imps_l = sorted({c["impulse_ns"] for c in r["cells"]})
    ph_l = sorted({c["phase"] for c in r["cells"]})
    by = {(c["impulse_ns"], c["phase"]): c for c in r["cells"]}
    print("impulse N s \\ phase " + " ".join(f"{p:>4g}" for p in ph_l))
    for j in reversed(imps_l):
        row = []
        for p in ph_l:
            c = by[(j, p)]
            row.append(("ok" if c["survived"] else "X") + ("" if c["ip_viable"] else "'"))
        print(f"{j:20g} " + " ".join(f"{x:>4}" for x in row))
    sm = r["summary"]
    print(f"ok = survived, X = fell, ' = the IP model predicts a fall. Forward: "
          f"{sm['forward_max_best_phase_ns']:g} N s at the best phase, "
          f"{sm['forward_min_over_phases_ns']:g} N s at every phase; backward: "
          f"{sm['backward_max_best_phase_ns']:g} / {sm['backward_min_over_phases_ns']:g} N s "
          f"({a.backend}, {r['wall_s']:.1f} s wall)")
    from mjx_walk.policy_io import atomic_write_text

    if outs["json"]:
        atomic_write_text(outs["json"], json.dumps(r, indent=1))
    if outs["plot"]:
        from mjx_walk import plots_basin

        plots_basin.basin_heatmap(r, outs["plot"])
    return 0


def _basin_grid(a, basin, params, imps, phases, var, rspec, outs) -> int:
    """``basin --speeds ... --slopes ...``: the push sweep at every command of the grid, every
    cell of every command in one batched call."""
    from mjx_walk import scenario

    try:
        speeds = scenario.parse_range(a.speeds or str(a.speed))
        slopes = scenario.parse_range(a.slopes or str(a.slope))
    except ValueError as e:
        raise UsageError(str(e)) from None
    if speeds.size == 0 or slopes.size == 0:
        raise UsageError("--speeds and --slopes must not be empty")
    for v in speeds:
        _finite("speeds", float(v), *scenario.SPEED_RANGE)
        if v <= 0:
            raise UsageError("--speeds must be > 0 m/s for a basin (it pushes a walking robot)")
    for sl in slopes:
        _finite("slopes", float(sl), *scenario.SLOPE_RANGE_DEG)
    specs = [basin.BasinSpec(speed=float(v), slope_deg=float(sl),
                             impulses=tuple(float(j) for j in imps),
                             phases=tuple(float(p) for p in phases),
                             push_duration=a.push_duration, after=a.after, duration=a.duration)
             for v in speeds for sl in slopes]
    t0 = time.perf_counter()
    bs = basin.measure_many(params, specs, backend=a.backend, policy=str(a.policy),
                            variation=var, workers=a.workers, robot=rspec, strict=False)
    paper = basin.grid_summary(bs)
    r = {"backend": a.backend, "policy": str(a.policy), "commands": bs, "summary": paper,
         "wall_s": time.perf_counter() - t0}
    print(f"{'speed':>6} {'slope':>6} {'fw_all':>6} {'bw_all':>6} {'fw_best':>7} "
          f"{'bw_best':>7} {'survived':>8}")
    for b in bs:
        if b.get("error"):
            print(f"{b['speed_cmd']:6.2f} {b['slope_deg']:6.1f}  no reference step: "
                  f"{b['error']}")
            continue
        sm = b["summary"]
        print(f"{b['speed_cmd']:6.2f} {b['slope_deg']:6.1f} "
              f"{sm['forward_min_over_phases_ns']:6g} {sm['backward_min_over_phases_ns']:6g} "
              f"{sm['forward_max_best_phase_ns']:7g} {sm['backward_max_best_phase_ns']:7g} "
              f"{sm['survived_fraction']:8.2f}")
    fw, bw = paper["forward"], paper["backward"]
    print(f"the {paper['impulse_ns']:g} N s push (reach in N s at every phase / best phase): "
          f"forward {fw['survived']}/{fw['cells']} survived, {fw['recovered']} back within 10 % "
          f"in {paper['recover_steps']} steps, {fw['walker_recovered']} like a walker (no step "
          f"slower than {paper['slow_step']:g}x the command or longer than "
          f"{paper['long_step']:g}x the nominal step); backward {bw['survived']}/{bw['cells']}, "
          f"{bw['recovered']}, {bw['walker_recovered']} ({a.backend}, {r['wall_s']:.1f} s wall)")
    from mjx_walk.policy_io import atomic_write_text

    if outs["json"]:  # compact: a grid sweep is thousands of cells (floats to 1e-4)
        from mjx_walk.report import rounded

        atomic_write_text(outs["json"], json.dumps(rounded(r), separators=(",", ":")) + "\n")
    if outs["plot"]:
        from mjx_walk import plots_basin

        plots_basin.reach_grid_figure(r, outs["plot"])
    return 0


# ---- training / export / bench ------------------------------------------------------------------
def _distributed_init() -> None:
    """``jax.distributed.initialize`` from MJX_WALK_COORDINATOR / _NUM_PROCESSES / _PROCESS_ID."""
    import jax

    try:
        addr = os.environ["MJX_WALK_COORDINATOR"]
        n = int(os.environ["MJX_WALK_NUM_PROCESSES"])
        i = int(os.environ["MJX_WALK_PROCESS_ID"])
    except (KeyError, ValueError) as e:
        raise UsageError(f"--distributed needs MJX_WALK_COORDINATOR, MJX_WALK_NUM_PROCESSES and "
                         f"MJX_WALK_PROCESS_ID ({e})") from None
    jax.distributed.initialize(coordinator_address=addr, num_processes=n, process_id=i)


@contextlib.contextmanager
def _resume_refusal():
    """The run-folder refusal (``--resume`` into a folder of another config or seed:
    :func:`mjx_walk.optim.run_folder.write_config`) as exit 2 with its one line."""
    try:
        yield
    except ValueError as e:
        if str(e).startswith("--resume"):
            raise UsageError(str(e)) from None
        raise


def cmd_train_es(a) -> int:
    if a.distributed:
        _distributed_init()
    from mjx_walk.optim import es

    try:
        cfg = es.resolve_config(a.config, quick=a.quick)
    except (ValueError, FileNotFoundError, json.JSONDecodeError) as e:
        raise UsageError(f"--config: {e}") from None
    if a.generations is not None:
        if a.generations < 1:
            raise UsageError("--generations must be >= 1")
        cfg["generations"] = a.generations
    if a.time_budget is not None:
        _finite("time-budget", a.time_budget, 1.0, 1e7)
    spec = _robot_spec(a)
    base = _load_base(a.base, spec)[0] if a.base else None
    if a.refine_steps < 0:
        raise UsageError("--refine-steps must be >= 0")
    sim = None
    if spec is not None:
        from mjx_walk import evaluate

        sim = evaluate.sim_of(spec)
    with _resume_refusal():
        r = es.train_es(a.out, config=cfg, seed=a.seed, resume=a.resume, progress=True,
                        time_budget_s=a.time_budget, base=base, refine_steps=a.refine_steps,
                        sim=sim)
    print(json.dumps({k: r[k] for k in ("fitness_best", "generations", "env_steps", "wall_s")}))
    return 0


def _robot_arg(path: str | None) -> dict:
    """``--robot ROBOT.json`` -> its RobotSpec overrides, checked (one line on bad input)."""
    if path is None:
        return {}
    from mjx_walk import model

    try:
        over = json.loads(Path(path).read_text())
        model.spec_from_overrides(over)
    except (OSError, json.JSONDecodeError) as e:
        raise UsageError(f"--robot {path!r}: not a readable JSON file ({e})") from None
    except ValueError as e:
        raise UsageError(f"--robot {path!r}: {e}") from None
    return over


def cmd_tune(a) -> int:
    from mjx_walk.optim import tune

    saved = Path(a.out) / "config.json"
    own = a.resume and a.config is None and not a.quick and saved.exists()
    try:
        if own:  # --resume alone continues the run's own config (and robot, base)
            run = json.loads(saved.read_text())["config"]
            cfg = tune.validate(run["tune"])
        else:
            cfg = tune.resolve_config(a.config, quick=a.quick)
    except (ValueError, KeyError, TypeError, json.JSONDecodeError) as e:
        raise UsageError(f"--config: {e!r}" if own else f"--config: {e}") from None
    if a.solver is not None:
        cfg["solver"] = a.solver
        try:
            cfg = tune.validate(cfg)
        except ValueError as e:
            raise UsageError(str(e)) from None
    robot = _robot_arg(a.robot)
    if own and a.robot is None:
        robot = run.get("robot") or {}
    base_name = run.get("base", a.base) if own and a.base == "defaults" else a.base
    if a.time_budget is not None:
        _finite("time-budget", a.time_budget, 1.0, 1e7)
    if base_name == "defaults" or own:
        base = None
    else:  # a policy of the robot being tuned, or of the shipped robot (a warm start)
        from mjx_walk import model

        base = _load_base(a.base, model.spec_from_overrides(robot) if robot else None)[0]
    try:
        r = tune.tune(a.out, config=cfg, robot=robot, base=base, base_name=base_name,
                      seed=a.seed, time_budget_s=a.time_budget, resume=a.resume)
    except ValueError as e:  # --resume into another run's folder
        raise UsageError(str(e)) from None
    print(json.dumps({"finished": r["finished"], "policy": r["policy"],
                      "stages": [{k: s[k] for k in ("stage", "wall_s", "score_before",
                                                    "score_after")} for s in r["stages"]]}))
    return 0


def cmd_train_ppo(a) -> int:
    from mjx_walk.optim import ppo

    try:
        cfg = ppo.resolve_config(a.config, quick=a.quick)
        over = _robot_arg(a.robot)
        if over:
            cfg["robot"] = over
        if a.base:
            # checked here: exits 2 with one line if it is not a policy of the robot
            _load(a.base, _robot_spec(a))
            cfg["base"] = str(Path(a.base).resolve())
        if a.segments is not None:
            if a.segments < 1:
                raise UsageError("--segments must be >= 1")
            cfg["segments"] = a.segments
        ppo.validate(cfg)
    except (ValueError, FileNotFoundError, json.JSONDecodeError) as e:
        raise UsageError(f"--config: {e}") from None
    if a.time_budget is not None:
        _finite("time-budget", a.time_budget, 1.0, 1e7)
    with _resume_refusal():
        r = ppo.train_ppo(a.out, config=cfg, seed=a.seed, resume=a.resume, progress=True,
                          time_budget_s=a.time_budget)
    print(json.dumps({k: r[k] for k in ("fitness_best", "fitness_first", "segments", "env_steps",
                                        "wall_s")}))
    return 0


def cmd_train_ip(a) -> int:
    from mjx_walk.optim import ip_rl

    cfg = None
    if a.config:
        try:
            cfg = json.loads(Path(a.config).read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise UsageError(f"--config: cannot read {a.config!r}: {e}") from None
    with _resume_refusal():
        rep = ip_rl.train_ip(a.out, config=cfg, seed=a.seed, resume=a.resume, quick=a.quick)
    # The learned tables in the controller's foot-placement slot: a full descriptive policy.
    from mjx_walk import ip_policy
    from mjx_walk.policy_io import save_policy

    base, meta, _ = _load(a.base or str(DEFAULT_POLICY))
    # one MDP (one target slope): its tables on every slope knot; `export --ip-tables` stacks
    # the runs of several target slopes into the slope axis
    th, pu = ip_policy.read_tables([Path(a.out) / "ip_tables.npz"])
    base = dict(base, ip_theta_table=th, ip_push_table=pu, ip_mode=np.array(1.0))
    save_policy(Path(a.out) / "policy.npz", base,
                dict(meta, optimiser="brax PPO on the IP MDP (foot-placement tables)",
                     seed=a.seed, fitness=rep.get("rl_return")))
    print(json.dumps({k: rep[k] for k in rep if isinstance(rep[k], (int, float, str))}))
    return 0


def cmd_export(a) -> int:
    from mjx_walk import ip_policy
    from mjx_walk.policy_io import save_policy

    if a.run:  # exactly the run's best, on top of the run's own starting policy
        from mjx_walk.optim import es

        try:
            base, meta = es.best_from_run(a.run)
        except (FileNotFoundError, ValueError, KeyError) as e:
            raise UsageError(f"--run: {e}") from None
    else:
        base, meta, _ = _load(a.policy)
    if a.ip_tables:
        try:
            th, pu = ip_policy.read_tables(a.ip_tables.split(","))
        except ValueError as e:
            raise UsageError(f"--ip-tables: {e}") from None
        base = dict(base, ip_theta_table=th, ip_push_table=pu, ip_mode=np.array(1.0))
        meta = dict(meta, ip_tables=str(a.ip_tables))
    save_policy(a.out, base, meta)
    print(f"wrote {a.out}")
    return 0


def cmd_bench(a) -> int:
    from mjx_walk import bench

    try:
        sizes = [int(x) for x in a.batch.split(",")]
    except ValueError:
        raise UsageError(f"--batch must be a comma list of integers, got {a.batch!r}") from None
    if any(s < 1 for s in sizes):
        raise UsageError("--batch sizes must be >= 1")
    _finite("duration", a.duration, 0.01, 600.0)
    try:
        peer_sizes = [int(x) for x in a.peer_batch.split(",")] if a.peer_batch else None
    except ValueError:
        raise UsageError(f"--peer-batch must be a comma list of integers, got {a.peer_batch!r}") \
            from None
    spec = _robot_spec(a)
    ter = _terrain_arg(a, [1.6])  # bench cycles speeds 0.4-1.6 m/s
    solver = _solver_of(a, {})  # bench walks no policy file: --solver or the nominal settings
    out = {k: _out_path(getattr(a, k)) for k in ("json", "plot")}
    records = []
    for rec in bench.run(sizes, a.duration, peers=a.peers, cpu_runner=a.cpu_runner,
                         levers=a.levers, peer_sizes=peer_sizes, lever_size=a.lever_batch,
                         spec=spec, physics=not a.no_physics, terrain=ter, solver=solver):
        print(json.dumps(rec), flush=True)
        records.append(rec)
    from mjx_walk.policy_io import atomic_write_text

    if out["json"]:
        atomic_write_text(out["json"], "".join(json.dumps(r) + "\n" for r in records))
    if out["plot"]:
        from mjx_walk import host, plots

        dev = next((r["device"] for r in records if "device" in r), "")
        if dev.startswith("cpu"):
            dev = host.cpu_description()
        plots.bench_curves(records, out["plot"], title=f"mjx-walk bench, {dev}")
    return 0


# ---- parser --------------------------------------------------------------------------------------
def _scenario_flags(p):
    p.add_argument("--speed", type=float, default=0.65, help="commanded speed, m/s")
    p.add_argument("--slope", type=float, default=0.0, help="ground slope, deg (+ uphill)")
    p.add_argument("--duration", type=float, default=10.0, help="seconds")
    p.add_argument("--start", choices=("rest", "walking"), default="rest")
    p.add_argument("--push", default=None, help="FORCE_N,DURATION_S,START_S (e.g. 100,0.2,5)")
    p.add_argument("--seed", type=int, default=0)


def _variation_flags(p, ranges: bool = False):
    r = " (or LO:HI: a uniform draw per run)" if ranges else ""
    p.add_argument("--mass-scale", dest="mass_scale", default=None,
                   help=f"every body's mass and inertia times F, 0.5..2{r}")
    p.add_argument("--friction", default=None, help=f"foot-floor friction, 0.1..2{r}")
    p.add_argument("--delay-ms", dest="delay_ms", default=None,
                   help=f"actuation delay, ms, 0..50 (whole 4 ms control periods){r}")
    p.add_argument("--obs-noise", dest="obs_noise", default=None,
                   help=f"joint-angle noise std, rad (rates 10x, rad/s), 0..0.1{r}")


def _solver_flag(p, tune: bool = False):
    p.add_argument("--solver", default=None,
                   help="MuJoCo solver overrides KEY=VALUE[,...]: iterations, ls_iterations, "
                        "impratio, cone (pyramidal|elliptic), integrator (Euler|RK4|implicit|"
                        "implicitfast); the robot stays the same"
                        + ("; every stage simulates so and the policy records it" if tune else
                           "; default: the policy's own (a policy tuned with tune --solver), "
                           "'' the nominal settings; each run records it"))


def _robot_flag(p):
    p.add_argument("--robot", default=None,
                   help="ROBOT.json: RobotSpec field overrides (default: the shipped robot)")


def _terrain_flag(p):
    p.add_argument("--terrain", default=None,
                   help="steps:H@X[,H@X...] (the ground steps up by H m, negative: down, "
                        "|H| <= 0.1, at X m from the start), stairs:RISE,RUN,N[@X], "
                        "kerbs:H[,SEED] (random steps, each run its own) or rough:A[,SEED] "
                        "(smooth bumps 0..A m, each run its own); MJX: one compiled batch "
                        "for every ground")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="mjx-walk", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    p = sub.add_parser("replay", help="run one scenario with a policy and report")
    p.add_argument("--policy", default=str(DEFAULT_POLICY))
    p.add_argument("--controller", choices=("descriptive", "lipm"), default="descriptive")
    p.add_argument("--backend", choices=("cpu", "mjx"), default="cpu")
    _scenario_flags(p)
    _variation_flags(p)
    _terrain_flag(p)
    p.add_argument("--json", default=None, help="write the result object here")
    p.add_argument("--plot", default=None, help="speed and footholds figure (.png)")
    p.add_argument("--snapshots", default=None, help="stick-figure strip of one gait cycle (.png)")
    p.add_argument("--video", default=None,
                   help="H.264 MP4 at real time, 30 fps (needs OpenGL: EGL or OSMesa headless)")
    p.add_argument("--gif", default=None,
                   help="animated stick figure at real time, 20 fps (matplotlib only, no GL)")
    _robot_flag(p)
    _solver_flag(p)
    p.set_defaults(fn=cmd_replay)

    p = sub.add_parser("demo", help="replay the shipped policy with the paper's push")
    p.add_argument("--policy", default=str(DEFAULT_POLICY))
    p.add_argument("--out", default="demo_out")
    p.add_argument("--duration", type=float, default=15.0)
    p.add_argument("--no-video", action="store_true",
                   help="skip walk.mp4 (or walk.gif where no GL works)")
    p.set_defaults(fn=cmd_demo)

    p = sub.add_parser("grid", help="evaluate a policy on a speed x slope grid")
    p.add_argument("--policy", default=str(DEFAULT_POLICY))
    p.add_argument("--speeds", default="0.2:2.0:0.2")
    p.add_argument("--slopes", default="-10:10:5")
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--start", choices=("rest", "walking", "both"), default="walking")
    p.add_argument("--seeds", type=int, default=1,
                   help="seeds 0..N-1 per cell and start (seed 0 nominal, others perturbed)")
    p.add_argument("--push", default=None)
    p.add_argument("--backend", choices=("mjx", "cpu"), default="mjx")
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--json", default=None)
    p.add_argument("--plot", default=None)
    _variation_flags(p, ranges=True)
    p.add_argument("--draw-seed", dest="draw_seed", type=int, default=DRAW_SEED,
                   help="seed of the LO:HI draws (each run its own draw from it; "
                        f"default {DRAW_SEED})")
    _terrain_flag(p)
    _robot_flag(p)
    _solver_flag(p)
    p.set_defaults(fn=cmd_grid)

    p = sub.add_parser("basin", help="push-recovery basin: impulse x phase at one command")
    p.add_argument("--policy", default=str(DEFAULT_POLICY))
    p.add_argument("--speed", type=float, default=0.65, help="commanded speed, m/s")
    p.add_argument("--slope", type=float, default=0.0, help="ground slope, deg (+ uphill)")
    p.add_argument("--speeds", default=None,
                   help="push sweep over a grid: commanded speeds START:STOP:STEP "
                        "(with --slopes; every cell of every command in one batch)")
    p.add_argument("--slopes", default=None, help="push sweep over a grid: slopes, deg")
    p.add_argument("--impulses", default="-60:60:5", help="N s on the torso, START:STOP:STEP")
    p.add_argument("--phases", default="0:0.9:0.1",
                   help="push start as a fraction of the step after a touchdown")
    p.add_argument("--push-duration", dest="push_duration", type=float, default=0.1, help="s")
    p.add_argument("--after", type=float, default=4.0,
                   help="s: push in the step that starts at the first touchdown after this")
    p.add_argument("--duration", type=float, default=12.0, help="s per episode")
    p.add_argument("--backend", choices=("mjx", "cpu"), default="mjx")
    p.add_argument("--workers", type=int, default=0, help="CPU processes (default: one a core)")
    p.add_argument("--json", default=None)
    p.add_argument("--plot", default=None)
    _variation_flags(p)
    _robot_flag(p)
    p.set_defaults(fn=cmd_basin)

    for name, fn, hlp in (("train-es", cmd_train_es, "tune the policy by ES over a grid"),
                          ("train-ppo", cmd_train_ppo,
                           "PPO (Brax): an MLP residual over the descriptive controller"),
                          ("train-ip", cmd_train_ip, "learn the IP foot-placement policy")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("--config", default=None, help="preset name or JSON file")
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", required=True)
        p.add_argument("--resume", action="store_true")
        p.add_argument("--quick", action="store_true")
        p.add_argument("--base", default=None,
                       help="policy .npz to start from (default: the shipped policy)")
        if name in ("train-es", "train-ppo"):
            _robot_flag(p)
        if name == "train-ppo":
            p.add_argument("--segments", type=int, default=None,
                           help="evaluation epochs of the one ppo.train call (a checkpoint "
                                "and a metrics row each)")
            p.add_argument("--time-budget", type=float, default=None,
                           help="stop after the segment that passes this many seconds")
        if name == "train-es":
            p.add_argument("--generations", type=int, default=None)
            p.add_argument("--refine-steps", type=int, default=0,
                           help="forward-mode gradient steps after ES (see refine.json)")
            p.add_argument("--distributed", action="store_true",
                           help="multi-host: jax.distributed.initialize from MJX_WALK_* vars")
            p.add_argument("--time-budget", type=float, default=None,
                           help="stop after this many seconds (resume later)")
        p.set_defaults(fn=fn)

    p = sub.add_parser("tune", help="the whole chain from a base policy to a grid policy")
    p.add_argument("--out", required=True)
    p.add_argument("--config", default=None, help="preset name (paper, cpu, quick) or JSON file")
    _robot_flag(p)
    p.add_argument("--base", default="defaults",
                   help="policy .npz to start from, or 'defaults' (the hand-set parameters)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--time-budget", type=float, default=None,
                   help="stop after this many seconds (between chunks; --resume later)")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--quick", action="store_true", help="the tiny CPU config")
    _solver_flag(p, tune=True)
    p.set_defaults(fn=cmd_tune)

    p = sub.add_parser("export", help="write a policy .npz from a run and/or IP tables")
    p.add_argument("--policy", default=str(DEFAULT_POLICY),
                   help="policy to add --ip-tables to (ignored with --run)")
    p.add_argument("--run", default=None,
                   help="train-es run folder: export exactly its best candidate")
    p.add_argument("--ip-tables", default=None,
                   help="ip_tables.npz of a train-ip run (its tables on every slope), or a "
                        "comma list of 3, one per slope knot -10,0,+10 deg (runs whose "
                        "target_gait has that slope_deg)")
    p.add_argument("--out", required=True)
    p.set_defaults(fn=cmd_export)

    p = sub.add_parser("bench", help="throughput of the closed-loop MJX rollout")
    p.add_argument("--batch", default="1024,2048,4096")
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per episode")
    p.add_argument("--peers", action="store_true", help="also mujoco.rollout and Brax walker2d")
    p.add_argument("--cpu-runner", action="store_true", help="also the CPU runner, one thread")
    p.add_argument("--no-physics", dest="no_physics", action="store_true",
                   help="skip the physics-only row beside each closed-loop batch")
    p.add_argument("--levers", action="store_true",
                   help="also each cheaper solver setting (model.SOLVER_LEVERS)")
    p.add_argument("--peer-batch", default=None, help="batch sizes for the peers")
    p.add_argument("--lever-batch", type=int, default=None, help="batch size for the levers")
    p.add_argument("--json", default=None, help="also write the rows to this JSON-lines file")
    p.add_argument("--plot", default=None,
                   help="PNG of physics steps/s against batch, one line per kind of row")
    p.add_argument("--solver", default=None,
                   help="MuJoCo solver overrides of the closed-loop and physics-only rows "
                        "(grid --solver's KEY=VALUE,...)")
    _robot_flag(p)
    _terrain_flag(p)
    p.set_defaults(fn=cmd_bench)
    return ap


def _join_negative_values(argv: list[str]) -> list[str]:
    """Let ``--slopes -10:10:5`` and ``--push -60,0.2,4`` parse (argparse takes a leading '-'
    for an option)."""
    out, i = [], 0
    while i < len(argv):
        tok = argv[i]
        nxt = argv[i + 1] if i + 1 < len(argv) else ""
        if (tok in ("--slopes", "--speeds", "--push", "--slope", "--speed", "--impulses")
                and nxt[:1] == "-"
                and nxt[1:2].isdigit()):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _persistent_compile_cache() -> None:
    """JAX's persistent compilation cache on by default (issue 43: a fresh process loads a
    program compiled before instead of compiling it again): ``$MJX_WALK_JAX_CACHE`` or
    ``~/.cache/mjx_walk/jax``; ``MJX_WALK_JAX_CACHE=0`` turns it off, and a
    ``JAX_COMPILATION_CACHE_DIR`` already set wins."""
    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or os.environ.get("MJX_WALK_JAX_CACHE") == "0":
        return
    path = os.environ.get("MJX_WALK_JAX_CACHE") or str(Path.home() / ".cache" / "mjx_walk" / "jax")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = path
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
    if "jax" in sys.modules:  # imported already (a library caller): the config, not the env
        import jax

        jax.config.update("jax_compilation_cache_dir", path)


def main(argv: list[str] | None = None) -> int:
    _persistent_compile_cache()
    try:
        argv = _join_negative_values(list(sys.argv[1:] if argv is None else argv))
        a = build_parser().parse_args(argv)
        if getattr(a, "seed", 0) is not None and getattr(a, "seed", 0) < 0:
            raise UsageError("--seed must be >= 0")
        return a.fn(a)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
