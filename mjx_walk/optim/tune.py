"""``mjx-walk tune``: the chain that takes a base policy (the hand-set defaults) to a grid policy,
as data.

A tune config is ``{"grid": {...}, "score": {...}, "stages": [{"name", "kind", ...}, ...]}``.
Each stage is a library function ``(ctx, params, stage, folder, budget_s) -> StageResult`` of
:data:`STAGE_KINDS`, batched in MJX on one device:

* ``knot_sweep``: for every speed x slope knot of the grid, every combination of the stage's
  ``values`` (posture and gait table entries at that knot) on the knot's own cell x starts x
  seeds, all knots and combinations in one batched call; each knot keeps its best combination
  (most runs accepted, then fitness) where it beats the knot's current values. On a knot cell
  only that knot's numbers act, so the knots' picks combine exactly.
* ``es``: CMA-ES (:func:`mjx_walk.optim.es.train_es`, one ES per speed row with
  ``regions: "speed"``) on the tune grid, resumable mid-stage.
* ``knot_es``: the score sweep's missed runs, mapped to the slope knots that move their cells;
  one CMA-ES per knot with the most misses (``regions: "knot"``), resumable mid-stage.
* ``ip_tables``: the IP foot-placement tables learned by PPO on the IP MDP around the policy's
  own nominal gait on each slope knot (the exact DP of the same MDP beside it), for this
  robot's leg and mass; the controller reads them (``ip_mode`` 1).
* ``validate``: the grid of interface.md's acceptance (cells x starts x seeds) and fresh runs
  between the knots (:func:`mjx_walk.evaluate.heldout`); writes ``validation.json``.

Every stage is scored before and after on the config's ``score`` sweep (the grid cells x
starts x seeds, :func:`mjx_walk.evaluate.run_population`), and ``DIR/stages.jsonl`` records
stage, kind, device, env steps, wall s and the scores. Finished stages leave
``DIR/stages/<name>/policy.npz``; a run stopped by ``time_budget_s`` (between chunks of a stage:
ES generations, sweep chunks) continues exactly with ``resume``.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjx_walk import evaluate, policy_io
from mjx_walk import params as P
from mjx_walk.optim import run_folder

# ---- configs -------------------------------------------------------------------------------------
PAPER_GRID = {"speeds": [round(0.2 * i, 2) for i in range(1, 11)],
              "slopes_deg": [-10.0, -5.0, 0.0, 5.0, 10.0]}

# The values the coarse sweep tries at each knot: step angle x swing-knee touchdown angle with a
# straight stance knee (ES from a bent-knee start stays bent at speed: the sweep puts every knot
# in a straight-knee basin first), then torso lean x ankle bias around what it chose.
SWEEP_GAIT = {"step_angle": [0.1, 0.15, 0.2, 0.25, 0.3, 0.35], "sw_knee": [0.15, 0.35, 0.55],
              "st_knee": [0.05]}
SWEEP_TRIM = {"torso": [-0.1, 0.0, 0.1, 0.2], "vel_bias": [-10.0, 0.0, 10.0]}

PRESETS: dict[str, dict] = {
    "paper": {
        "grid": PAPER_GRID,
        "score": {"starts": ["rest", "walking"], "seeds": 1, "duration": 10.0},
        "stages": [
            {"name": "sweep_gait", "kind": "knot_sweep", "values": SWEEP_GAIT,
             "starts": ["walking", "rest"], "seeds": 1, "duration": 8.0},
            {"name": "sweep_trim", "kind": "knot_sweep", "values": SWEEP_TRIM, "mode": "add",
             "starts": ["walking", "rest"], "seeds": 1, "duration": 8.0},
            {"name": "regional", "kind": "es",
             "es": {"base": "grid_regions", "generations": 40, "popsize": 32, "sigma": 0.3}},
            {"name": "knots", "kind": "knot_es", "max_knots": 10,
             "es": {"base": "grid", "popsize": 16, "generations": 30, "sigma": 0.5, "seeds": 8,
                    "push_force": [0.0], "start": ["walking", "rest"], "duration": 10.0,
                    "first_seed": 1000}},
            # Between the knots: the speed regions again, each also scored at the speeds
            # halfway to its neighbours (where the knots blend), small steps from the knots'.
            {"name": "mid", "kind": "es",
             "es": {"base": "grid_regions", "generations": 20, "popsize": 16, "sigma": 0.15,
                    "seeds": 2, "midpoints": 2, "push_force": [0.0, 0.0]}},
            # A second knot round on the misses of the validation's own grid (3 seeds, both
            # starts, 20 s): the 100-run score sweep sees few of them, and a knot that shared
            # a cell with a knot of the first round gets its turn.
            {"name": "knots2", "kind": "knot_es", "max_knots": 10,
             "sweep": {"starts": ["rest", "walking"], "seeds": 3, "duration": 20.0},
             "es": {"base": "grid", "popsize": 16, "generations": 25, "sigma": 0.3, "seeds": 8,
                    "push_force": [0.0], "start": ["walking", "rest"], "duration": 10.0,
                    "first_seed": 2000}},
            # The paper's learned foot placement: PPO on the IP MDP around the tuned gait on
            # each slope knot (train-ip's quick sizes: 2.4 M IP steps, 0.96 of the DP optimum's
            # return when measured; 2 segments reached 0.68); kept only if the score sweep
            # accepts no fewer runs than with the analytic search.
            {"name": "ip_tables", "kind": "ip_tables", "method": "rl", "quick": True},
            {"name": "validate", "kind": "validate",
             "grid": {"starts": ["rest", "walking"], "seeds": 3, "duration": 20.0},
             "heldout": {"runs": 1000, "seed": 7, "duration": 20.0}},
        ],
    },
    # An existing policy's misses, fixed where they are (``--base POLICY.npz``; for example
    # the shipped policy under a cheaper ``--solver``): one CMA-ES per knot that misses most on
    # the validation's own grid, then the validation.
    "refine": {
        "grid": PAPER_GRID,
        "score": {"starts": ["rest", "walking"], "seeds": 1, "duration": 10.0},
        "stages": [
            {"name": "knots", "kind": "knot_es", "max_knots": 10,
             "sweep": {"starts": ["rest", "walking"], "seeds": 3, "duration": 20.0},
             "es": {"base": "grid", "popsize": 16, "generations": 25, "sigma": 0.3, "seeds": 8,
                    "push_force": [0.0], "start": ["walking", "rest"], "duration": 10.0,
                    "first_seed": 2000}},
            {"name": "validate", "kind": "validate",
             "grid": {"starts": ["rest", "walking"], "seeds": 3, "duration": 20.0},
             "heldout": {"runs": 1000, "seed": 7, "duration": 20.0}},
        ],
    },
    # ``refine`` where no GPU can be had (the cpu preset's knot ES and validation), for
    # example a robot's cpu-tuned policy: ``--config cpu_refine --base POLICY.npz``.
    "cpu_refine": {
        "grid": PAPER_GRID,
        "score": {"starts": ["walking"], "seeds": 1, "duration": 6.0},
        "stages": [
            {"name": "knots", "kind": "knot_es", "max_knots": 8,
             "sweep": {"starts": ["rest", "walking"], "seeds": 1, "duration": 10.0},
             "es": {"base": "grid", "popsize": 8, "generations": 8, "sigma": 0.4, "seeds": 2,
                    "push_force": [0.0], "start": ["walking"], "duration": 6.0,
                    "first_seed": 3000}},
            {"name": "validate", "kind": "validate",
             "grid": {"starts": ["rest", "walking"], "seeds": 1, "duration": 10.0},
             "heldout": {"runs": 100, "seed": 7, "duration": 10.0}},
        ],
    },
    # The paper's grid where no GPU can be had: the same chain, smaller (walking starts, 6 s
    # runs, coarser sweeps, a short knot ES), about half an hour on a 2-core CPU.
    "cpu": {
        "grid": PAPER_GRID,
        "score": {"starts": ["walking"], "seeds": 1, "duration": 6.0},
        "stages": [
            {"name": "sweep_gait", "kind": "knot_sweep",
             "values": {"step_angle": [0.15, 0.25, 0.35], "sw_knee": [0.15, 0.45],
                        "st_knee": [0.05]},
             "starts": ["walking"], "seeds": 1, "duration": 6.0},
            {"name": "sweep_trim", "kind": "knot_sweep", "mode": "add",
             "values": {"torso": [0.0, 0.1], "vel_bias": [-10.0, 0.0, 10.0]},
             "starts": ["walking"], "seeds": 1, "duration": 6.0},
            {"name": "knots", "kind": "knot_es", "max_knots": 6,
             "es": {"base": "grid", "popsize": 8, "generations": 8, "sigma": 0.4, "seeds": 2,
                    "push_force": [0.0], "start": ["walking"], "duration": 6.0,
                    "first_seed": 1000}},
            {"name": "validate", "kind": "validate",
             "grid": {"starts": ["rest", "walking"], "seeds": 1, "duration": 10.0},
             "heldout": {"runs": 100, "seed": 7, "duration": 10.0}},
        ],
    },
    # A few minutes on a 2-core CPU: 2 speeds x 1 slope, a gait sweep, then validation (its
    # fresh runs near the 0.6 m/s cell: the knots between 0.6 and 1.2 m/s are not tuned here).
    "quick": {
        "grid": {"speeds": [0.6, 1.2], "slopes_deg": [0.0]},
        "score": {"starts": ["walking"], "seeds": 1, "duration": 6.0},
        "stages": [
            {"name": "sweep_gait", "kind": "knot_sweep",
             "values": {"step_angle": [0.15, 0.25, 0.35], "sw_knee": [0.15, 0.45],
                        "st_knee": [0.05]},
             "starts": ["walking"], "seeds": 1, "duration": 6.0, "chunk_knots": 1},
            {"name": "validate", "kind": "validate",
             "grid": {"starts": ["rest", "walking"], "seeds": 2, "duration": 6.0},
             "heldout": {"runs": 4, "seed": 7, "duration": 6.0, "speeds": [0.6, 0.6],
                         "slopes_deg": [-1.0, 1.0]}},
        ],
    },
}
STAGE_KEYS = {"knot_sweep": {"values", "mode", "starts", "seeds", "duration", "chunk_knots"},
              "es": {"es"}, "knot_es": {"es", "max_knots", "sweep"},
              "ip_tables": {"method", "quick", "ip_rl"}, "validate": {"grid", "heldout"}}


def resolve_config(name_or_path: str | None, *, quick: bool = False) -> dict:
    """A tune config from a preset name (:data:`PRESETS`), a JSON file (``{"base": PRESET,
    ...overrides}``, ``stages`` replacing the preset's), or the ``paper`` preset (``quick``:
    the ``quick`` one); checked (ValueError with one line)."""
    if name_or_path is None:
        return validate(copy.deepcopy(PRESETS["quick" if quick else "paper"]))
    if name_or_path in PRESETS:
        return validate(copy.deepcopy(PRESETS[name_or_path]))
    try:
        over = json.loads(Path(name_or_path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"--config {name_or_path!r}: not a preset {sorted(PRESETS)} nor a "
                         f"readable JSON file ({e.__class__.__name__})") from None
    if not isinstance(over, dict):
        raise ValueError("a tune config file must hold a JSON object")
    base = over.pop("base", "paper")
    if base not in PRESETS:
        raise ValueError(f"config base {base!r} is not a preset {sorted(PRESETS)}")
    unknown = set(over) - {"grid", "score", "stages", "solver"}
    if unknown:
        raise ValueError(f"unknown tune config keys {sorted(unknown)}")
    return validate(run_folder.merge(PRESETS[base], over))


def validate(cfg: dict) -> dict:
    """Check a tune config: a grid of finite speeds > 0 and slopes, stages of known kinds with
    distinct names and known keys, an optional ``solver`` (a ``--solver`` text: every stage
    simulates with it and the policy records it)."""
    if cfg.get("solver"):
        from mjx_walk import model

        model.parse_solver(str(cfg["solver"]))  # ValueError with one line
    g = cfg.get("grid") or {}
    speeds, slopes = g.get("speeds"), g.get("slopes_deg")
    if not speeds or not slopes:
        raise ValueError("tune config: grid needs speeds and slopes_deg")
    if not all(np.isfinite(speeds)) or min(speeds) <= 0 or not all(np.isfinite(slopes)):
        raise ValueError("tune config: speeds must be finite and > 0, slopes finite")
    names = [s.get("name") for s in cfg.get("stages", [])]
    if not names or len(set(names)) != len(names) or not all(names):
        raise ValueError("tune config: stages need distinct, non-empty names")
    for st in cfg["stages"]:
        kind = st.get("kind")
        if kind not in STAGE_KINDS:
            raise ValueError(f"stage {st['name']!r}: kind must be one of {sorted(STAGE_KINDS)}")
        extra = set(st) - {"name", "kind"} - STAGE_KEYS[kind]
        if extra:
            raise ValueError(f"stage {st['name']!r}: unknown keys {sorted(extra)}")
        if kind == "knot_sweep":
            bad = [k for k in st["values"] if k not in P.SPEC or P.SPEC[k].kind != "table"]
            if bad:
                raise ValueError(f"stage {st['name']!r}: not table entries: {bad}")
    return cfg


# ---- context and records -------------------------------------------------------------------------
@dataclasses.dataclass
class Context:
    """What every stage shares: the config, the simulated robot, the output folder, the seed,
    a progress switch and the score sweep's cached result per parameter set."""

    cfg: dict
    out: Path
    seed: int = 0
    sim: Any = None  # mjx_walk.rollout.Sim of the robot
    progress: bool = True
    base: dict | None = None  # the chain's starting point
    misses: list | None = None  # the last score's missed runs [speed, slope, start, seed]

    def grid_sweep(self, **kw) -> evaluate.Sweep:
        g = self.cfg["grid"]
        return evaluate.Sweep(speeds=tuple(g["speeds"]), slopes_deg=tuple(g["slopes_deg"]),
                              **kw)

    def score(self, before: dict, after: dict) -> tuple[dict, dict]:
        """Counts (and missed runs) of two parameter sets on the config's score sweep, in one
        batched MJX call (the same program for every stage)."""
        sc = self.cfg["score"]
        sw = self.grid_sweep(starts=tuple(sc["starts"]), seeds=int(sc["seeds"]),
                             duration=float(sc["duration"]))
        out = []
        for runs in run_population([before, after], sw, self.sim):
            out.append(dict(evaluate.summarize(runs), misses=[
                [r["speed_cmd"], r["slope_deg"], r["start"], r["seed"]]
                for r in runs if not r["accepted"]]))
        self.misses = out[1]["misses"]
        return out[0], out[1]


@dataclasses.dataclass
class StageResult:
    params: dict
    finished: bool
    env_steps: int = 0
    info: dict = dataclasses.field(default_factory=dict)


def run_population(params_list: list[dict], sweep: evaluate.Sweep, sim) -> list[list[dict]]:
    """:func:`mjx_walk.evaluate.run_population` of several full parameter dicts."""
    pop = {k: np.stack([np.asarray(p[k], np.float64) for p in params_list])
           for k in params_list[0]}
    return evaluate.run_population(pop, sweep, sim=sim)


sim_of = evaluate.sim_of  # the robot's Sim, built once per process


def _device() -> str:
    from mjx_walk import host

    return host.device_description()


def _steps(n_runs: int, duration: float, sim) -> int:
    return int(n_runs * round(duration / float(sim.m.opt.timestep)))


# ---- stages --------------------------------------------------------------------------------------
def _sweep_knots(ctx: Context) -> list[tuple[int, int]]:
    """(speed knot, slope knot) of every grid cell that is a knot."""
    out = []
    for v in ctx.cfg["grid"]["speeds"]:
        for s in ctx.cfg["grid"]["slopes_deg"]:
            try:
                out.append((P.speed_index(v), P.slope_index(s)))
            except ValueError:
                continue
    return out


def _combos(values: dict) -> list[dict]:
    names = list(values)
    return [dict(zip(names, c, strict=True)) for c in itertools.product(*values.values())]


def stage_knot_sweep(ctx: Context, params: dict, st: dict, folder: Path,
                     budget_s: float | None) -> StageResult:
    """The coarse knot sweep (module docstring). Chunks of ``chunk_knots`` knots (default
    all) are one batched call each; each chunk's picks are saved, so a stopped sweep resumes
    at the next chunk. Candidate 0 of every knot is its current values."""
    from mjx_walk.optim import fitness as F

    knots = _sweep_knots(ctx)
    combos = [None] + _combos(st["values"])
    add = st.get("mode", "set") == "add"
    starts, seeds, dur = tuple(st["starts"]), int(st["seeds"]), float(st["duration"])
    chunk = int(st.get("chunk_knots") or len(knots)) or 1
    picks_path = folder / "picks.json"
    picks = json.loads(picks_path.read_text()) if picks_path.exists() else []
    fn = evaluate.batch_fn(ctx.sim, dur, False, regions=True)
    t_call = time.perf_counter()
    env_steps = 0
    from tqdm import tqdm

    bar = tqdm(total=len(knots), initial=len(picks), desc=f"tune {folder.name}", unit="knot",
               disable=not ctx.progress)
    while len(picks) < len(knots):
        if budget_s is not None and env_steps and time.perf_counter() - t_call > budget_s:
            bar.close()  # a clean stop after a saved chunk; resume continues at the next one
            return StageResult(params, False, env_steps)
        part = knots[len(picks):len(picks) + chunk]
        R, Pn = len(part), len(combos)
        cand = {k: np.broadcast_to(np.asarray(v, np.float64), (R, Pn) + np.shape(v)).copy()
                for k, v in params.items()}
        for r, (i, j) in enumerate(part):
            for p, c in enumerate(combos):
                for name, val in (c or {}).items():
                    lo, hi = P.SPEC[name].arrays()[1:]
                    x = params[name][i, j] + val if add else val
                    cand[name][r, p, i, j] = np.clip(x, lo[i, j], hi[i, j])
        cells = [[evaluate.scenario.make(P.SPEED_KNOTS[i], P.SLOPE_KNOTS_DEG[j], None, s0, k)
                  for s0 in starts for k in range(seeds)] for i, j in part]
        scn = evaluate.scenario.Scenario(*[
            np.stack([np.stack([np.asarray(getattr(c, f)) for c in row]) for row in cells])
            for f in evaluate.scenario.Scenario._fields])
        q, v = ctx.sim.initial_states(evaluate.scenario.Scenario(
            *[np.asarray(x).reshape(-1) for x in scn]))
        S = len(cells[0])
        summ = _run_regions(fn, cand, scn, q.reshape(R, S, -1), v.reshape(R, S, -1))
        t = F.terms(summ, np.asarray(scn.speed)[:, None, :], dur)
        fit, means = F.aggregate(t, F.DEFAULT_WEIGHTS, axis=-1)  # (R, P)
        acc = np.asarray(t["accepted"]).sum(-1)
        env_steps += _steps(R * Pn * S, dur, ctx.sim)
        for r, (i, j) in enumerate(part):
            best = int(np.lexsort((-np.asarray(fit)[r], -acc[r]))[0])
            picks.append({"knot": [P.SPEED_KNOTS[i], P.SLOPE_KNOTS_DEG[j]], "pick": combos[best],
                          "accepted_before": int(acc[r, 0]), "accepted_after": int(acc[r, best]),
                          "fitness_before": float(fit[r, 0]),
                          "fitness_after": float(fit[r, best]), "runs": S,
                          "values": {k: float(cand[k][r, best, i, j]) for k in st["values"]}})
        policy_io.atomic_write_text(picks_path, json.dumps(picks, indent=1))
        bar.update(R)
    bar.close()
    out = {k: np.array(v, np.float64) for k, v in params.items()}
    for pk in picks:
        i, j = P.speed_index(pk["knot"][0]), P.slope_index(pk["knot"][1])
        for k, x in pk["values"].items():
            out[k][i, j] = x
    info = {"knots": len(picks),
            "knot_runs_accepted": [sum(p["accepted_before"] for p in picks),
                                   sum(p["accepted_after"] for p in picks)],
            "knot_runs": sum(p["runs"] for p in picks)}
    return StageResult(out, True, env_steps, info)


def _run_regions(fn, cand: dict, scn, q, v) -> dict:
    import jax
    import jax.numpy as jnp

    s = evaluate.scenario.Scenario(*[jnp.asarray(np.asarray(x)) for x in scn])
    p = {k: jnp.asarray(a, jnp.float32) for k, a in cand.items()}
    out = fn(p, s, jnp.asarray(q, jnp.float32), jnp.asarray(v, jnp.float32))
    return jax.tree_util.tree_map(np.asarray, out)


def _es_config(ctx: Context, st: dict) -> dict:
    from mjx_walk.optim import es

    over = copy.deepcopy(st["es"])
    cfg = copy.deepcopy(es.PRESETS[over.pop("base", "grid_regions")])
    cfg.update({"speeds": list(ctx.cfg["grid"]["speeds"]),
                "slopes_deg": list(ctx.cfg["grid"]["slopes_deg"])})
    cfg.update(over)
    if ctx.cfg.get("solver"):
        cfg["solver"] = ctx.cfg["solver"]
    return cfg


def _train_es(ctx: Context, params: dict, cfg: dict, folder: Path, budget_s: float | None,
              tag: str) -> StageResult:
    from mjx_walk.optim import es

    cfg = es.validate(cfg)
    resume = (folder / "config.json").exists()
    res = es.train_es(folder, config=cfg, seed=ctx.seed, resume=resume,
                      progress=ctx.progress, base=params, time_budget_s=budget_s,
                      sim=ctx.sim, desc=f"tune {tag}")
    finished = res["generations"] >= int(cfg["generations"])
    return StageResult(res["params"], finished, res["env_steps"],
                       {"fitness_best": res["fitness_best"], "generations": res["generations"],
                        "regions": cfg["regions"], "knots": cfg.get("knots")})


def stage_es(ctx: Context, params: dict, st: dict, folder: Path,
             budget_s: float | None) -> StageResult:
    """CMA-ES over the tune grid (:func:`mjx_walk.optim.es.train_es`; ``st["es"]``: overrides
    on an es preset, ``base`` naming it, default ``grid_regions``), resumable mid-stage."""
    return _train_es(ctx, params, _es_config(ctx, st), folder, budget_s, folder.name)


def missed_knots(misses: list, max_knots: int) -> list[list[float]]:
    """Up to ``max_knots`` ``[speed, slope deg]`` knots to retune, from missed runs ``[speed,
    slope, ...]``: each miss counts for every slope knot that moves its cell (on speed knots
    only); knots with the most misses first, skipping one that shares a cell with a knot
    already taken at its speed (so the knot regions' bests combine exactly)."""
    count: dict[tuple[int, int], int] = {}
    for v, s, *_ in misses:
        try:
            i = P.speed_index(v)
        except ValueError:
            continue
        for j in range(P.NS):
            if any(abs(c - s) < 1e-6 for c in P.knot_cells_deg(j)):
                count[(i, j)] = count.get((i, j), 0) + 1
    taken: list[tuple[int, int]] = []
    for (i, j), _ in sorted(count.items(), key=lambda kv: (-kv[1], kv[0])):
        cells = set(P.knot_cells_deg(j))
        if any(i == a and cells & set(P.knot_cells_deg(b)) for a, b in taken):
            continue
        taken.append((i, j))
        if len(taken) == max_knots:
            break
    return [[P.SPEED_KNOTS[i], P.SLOPE_KNOTS_DEG[j]] for i, j in taken]


def stage_knot_es(ctx: Context, params: dict, st: dict, folder: Path,
                  budget_s: float | None) -> StageResult:
    """One CMA-ES per knot where the score sweep (or the stage's own ``sweep``: ``{starts,
    seeds, duration}`` over the grid) misses most (:func:`missed_knots`). The knots are chosen
    once (``knots.json``), so a resumed stage tunes the same ones."""
    kpath = folder / "knots.json"
    if kpath.exists():
        knots = json.loads(kpath.read_text())
    else:
        if "sweep" in st:  # the misses of a bigger sweep than the score's
            sw = st["sweep"]
            runs = run_population([params], ctx.grid_sweep(
                starts=tuple(sw["starts"]), seeds=int(sw["seeds"]),
                duration=float(sw["duration"])), ctx.sim)[0]
            misses = [[r["speed_cmd"], r["slope_deg"]] for r in runs if not r["accepted"]]
        else:
            if ctx.misses is None:  # resumed into this stage: score where it starts
                ctx.score(params, params)
            misses = ctx.misses
        knots = missed_knots(misses, int(st.get("max_knots", 8)))
        folder.mkdir(parents=True, exist_ok=True)
        policy_io.atomic_write_text(kpath, json.dumps(knots))
    if not knots:
        return StageResult(params, True, 0, {"knots": []})
    cfg = _es_config(ctx, {"es": dict(st["es"], base=st["es"].get("base", "grid"))})
    cfg.update(regions="knot", knots=knots)
    return _train_es(ctx, params, cfg, folder, budget_s, folder.name)


def stage_validate(ctx: Context, params: dict, st: dict, folder: Path,
                   budget_s: float | None) -> StageResult:
    """The grid (cells x ``starts`` x ``seeds``, ``duration``) and ``heldout.runs`` fresh runs
    between the knots (:func:`mjx_walk.evaluate.heldout`), for the chain's result and its
    starting point in one MJX call; writes ``validation.json`` with both policies' counts and
    the result's missed runs."""
    g, h = st["grid"], st["heldout"]
    dur = float(g["duration"])
    if float(h["duration"]) != dur:
        raise ValueError("validate: grid and heldout durations must match (one batch)")
    sw = ctx.grid_sweep(starts=tuple(g["starts"]), seeds=int(g["seeds"]), duration=dur)
    gs, gl = ctx.cfg["grid"]["speeds"], ctx.cfg["grid"]["slopes_deg"]
    held = evaluate.heldout(int(h["runs"]), int(h["seed"]),
                            speeds=tuple(h.get("speeds", (min(gs), max(gs)))),
                            slopes_deg=tuple(h.get("slopes_deg", (min(gl), max(gl)))))
    grid_cells = sw.scenarios()
    pop = {k: np.stack([np.asarray(ctx.base[k], np.float64), np.asarray(params[k], np.float64)])
           for k in params}
    base_runs, runs = evaluate.run_cells(pop, grid_cells + held, dur, sim=ctx.sim)
    n = len(grid_cells)
    keys = ("speed_cmd", "slope_deg", "start", "seed", "fell", "mean_speed",
            "mean_stance_knee_deg", "cadence_steps_per_s")

    def part(rs: list[dict], **extra) -> dict:
        return dict(evaluate.summarize(rs), **extra,
                    misses=[{k: r[k] for k in keys} for r in rs if not r["accepted"]])

    report = {"grid": part(runs[:n], starts=g["starts"], seeds=g["seeds"], duration_s=dur),
              "heldout": part(runs[n:], seed=h["seed"], duration_s=dur),
              "base": {"grid": evaluate.summarize(base_runs[:n]),
                       "heldout": evaluate.summarize(base_runs[n:])},
              "backend": "mjx", "device": _device()}
    policy_io.atomic_write_text(folder / "validation.json", json.dumps(report, indent=1))
    return StageResult(params, True, 2 * _steps(len(runs), dur, ctx.sim), {
        "grid": [report["grid"]["accepted"], report["grid"]["runs"]],
        "heldout": [report["heldout"]["accepted"], report["heldout"]["runs"]],
        "base_grid": report["base"]["grid"]["accepted"],
        "base_heldout": report["base"]["heldout"]["accepted"]})


def stage_ip_tables(ctx: Context, params: dict, st: dict, folder: Path,
                    budget_s: float | None) -> StageResult:
    """The paper's learned foot placement: on each slope knot, PPO on the IP MDP around the
    policy's own nominal gait there (:func:`mjx_walk.optim.ip_rl.train_ip` with a target gait;
    the IP of this robot's leg and mass), with the exact DP optimum of the same MDP beside it;
    the controller then reads the tables (``ip_mode`` 1, the slope axis blended to the command).
    ``method``: ``rl`` (the learned tables, default) or ``dp`` (the DP optimum); ``quick``: the
    train-ip quick sizes; ``ip_rl``: overrides of the train-ip config. One run folder per knot
    (``slope<deg>/``): a stage stopped between knots resumes; a knot's run is one chunk."""
    from mjx_walk import ip_policy
    from mjx_walk.optim import ip_rl

    spec = ctx.sim.spec
    t0 = time.perf_counter()
    paths, reports = [], []
    for s in P.SLOPE_KNOTS_DEG:
        run = folder / f"slope{s:+g}"
        if not (run / "report.json").exists():
            if budget_s is not None and time.perf_counter() - t0 >= budget_s:
                return StageResult(params, False)
            cfg = run_folder.merge(ip_rl.default_config(quick=bool(st.get("quick", False))),
                                   st.get("ip_rl", {}))
            cfg["ip"] = {"g": spec.gravity, "leg": spec.ip_leg_length, "mass": spec.total_mass}
            cfg["target_gait"] = {"source": "mjx-walk tune", "slope_deg": float(s), "blend": True,
                                  "step_angle": np.asarray(params["step_angle"]).tolist(),
                                  "fp_gain": np.asarray(params["fp_gain"]).tolist()}
            ip_rl.train_ip(run, config=cfg, seed=ctx.seed, resume=(run / "config.json").exists(),
                           progress=ctx.progress)
        paths.append(run / "ip_tables.npz")
        reports.append(json.loads((run / "report.json").read_text()))
    method = st.get("method", "rl")
    if method == "rl":
        th, pu = ip_policy.read_tables(paths)
    else:
        pairs = []
        for path in paths:
            with np.load(path, allow_pickle=False) as z:
                pairs.append((np.asarray(z["dp_theta_table"]), np.asarray(z["dp_push_table"])))
        th = P.ip_tables_by_slope([a for a, _ in pairs])
        pu = P.ip_tables_by_slope([b for _, b in pairs])
    out = dict(params, ip_mode=np.array(1.0), ip_theta_table=th, ip_push_table=pu)
    info = {"method": method, "rl_over_dp_return": [round(r["ratio"], 4) for r in reports],
            "ip_env_steps": int(sum(r["env_steps"] for r in reports))}
    return StageResult(out, True, 0, info)


STAGE_KINDS: dict[str, Callable] = {"knot_sweep": stage_knot_sweep, "es": stage_es,
                                    "knot_es": stage_knot_es, "ip_tables": stage_ip_tables,
                                    "validate": stage_validate}


# ---- the driver ----------------------------------------------------------------------------------
def tune(out: str | Path, *, config: dict | None = None, robot: dict | None = None,
         base: dict | None = None, base_name: str = "defaults", seed: int = 0,
         time_budget_s: float | None = None, resume: bool = False,
         progress: bool = True) -> dict:
    """Run the tune chain of ``config`` (default: the ``paper`` preset) from ``base`` (default:
    the hand-set :func:`mjx_walk.params.default_params`) into run folder ``out``.

    Args:
      out: run folder: ``config.json`` (first), ``stages/<name>/`` per stage,
        ``stages.jsonl`` (one record per finished stage), ``policy.npz`` and
        ``validation.json`` (once the chain has finished).
      robot: ``RobotSpec`` field overrides (the model the chain tunes for).
      time_budget_s: stop cleanly once this much wall time has passed in this call (between
        ES generations or sweep chunks); ``resume`` then continues exactly.

    Returns:
      ``{"finished", "stages": [records], "policy": path or None}``.
    """
    from mjx_walk import model

    cfg = validate(copy.deepcopy(config or PRESETS["paper"]))
    spec = model.spec_from_overrides(robot or {})
    base = {k: np.asarray(v, np.float64) for k, v in (base or P.default_params()).items()}
    out = run_folder.write_config(out, {"tune": cfg, "robot": robot or {}, "base": base_name},
                                  seed, resume)
    if not (out / "base.npz").exists():
        policy_io.save_policy(out / "base.npz", base, {"role": "tune starting point",
                                                       "base": base_name}, spec=spec)
    elif resume:
        base = policy_io.load_policy(out / "base.npz", spec)[0]
    solver = model.parse_solver(cfg.get("solver"))
    ctx = Context(cfg, out, seed, sim_of(spec, None, solver), progress, base)
    tag = {"solver": cfg["solver"]} if solver else {}  # replay and grid run the policy so
    rec_path = out / "stages.jsonl"
    records = ([json.loads(x) for x in rec_path.read_text().splitlines() if x.strip()]
               if resume and rec_path.exists() else [])
    done = {r["stage"] for r in records}
    params = base
    t_call = time.perf_counter()
    for st in cfg["stages"]:
        folder = out / "stages" / st["name"]
        if st["name"] in done:
            params = policy_io.load_policy(folder / "policy.npz", spec)[0]
            ctx.misses = None
            continue
        left = None if time_budget_s is None else time_budget_s - (time.perf_counter() - t_call)
        if left is not None and left <= 0:
            return {"finished": False, "stages": records, "policy": None}
        folder.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        res = STAGE_KINDS[st["kind"]](ctx, params, st, folder, left)
        if not res.finished:
            return {"finished": False, "stages": records, "policy": None}
        score_before, score_after = ctx.score(params, res.params)
        # A stage's own fitness is not the grid's acceptance: a result that accepts fewer runs
        # of the score sweep than its start is not taken (the chain goes on from the start).
        adopted = score_after["accepted"] >= score_before["accepted"]
        if not adopted:
            res.params, ctx.misses = params, score_before["misses"]
        wall = time.perf_counter() - t0
        rec = {"stage": st["name"], "kind": st["kind"], "device": _device(),
               "env_steps": res.env_steps, "wall_s": round(wall, 2),
               "score_before": _brief(score_before), "score_after": _brief(score_after),
               "adopted": adopted, **res.info}
        policy_io.save_policy(folder / "policy.npz", res.params,
                              {"optimiser": f"mjx-walk tune stage {st['name']}", "seed": seed,
                               **tag}, spec=spec)
        records.append(rec)
        policy_io.atomic_write_text(rec_path, "".join(json.dumps(r) + "\n" for r in records))
        params = res.params
    meta = {"optimiser": "mjx-walk tune", "seed": seed, **tag,
            "grid": cfg["grid"], "tune": {"config": cfg, "robot": robot or {},
                                          "base": base_name, "stages": records}}
    policy_io.save_policy(out / "policy.npz", params, dict(meta, robot=robot or {}), spec=spec)
    val = [st for st in cfg["stages"] if st["kind"] == "validate"]
    if val:
        src = out / "stages" / val[-1]["name"] / "validation.json"
        policy_io.atomic_write_text(out / "validation.json", src.read_text())
    return {"finished": True, "stages": records, "policy": str(out / "policy.npz")}


def _brief(score: dict) -> dict:
    return {k: score[k] for k in ("runs", "accepted", "within_speed", "no_fall")}
