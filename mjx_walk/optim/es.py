"""Evolution strategies (evosax) over the controller's parameter pytree on speed x slope grids.

All candidates x grid cells x seeds of one generation are evaluated in ONE jitted, batched MJX
call (:func:`mjx_walk.rollout.make_batch_rollout`). The search runs in a normalised space
``z``: ``params = default + z * scale`` clipped to the bounds (:mod:`mjx_walk.params`).

Runs write ``config.json`` first, orbax checkpoints of the full ES state under
``OUT/checkpoints/`` after every generation, ``metrics.csv`` and ``policy.npz`` (best so far,
atomically). Randomness of generation g is ``fold_in(key(seed), g)``, so a run killed at any
moment and resumed from its last checkpoint ends with the same result as an uninterrupted one.
"""

from __future__ import annotations

import copy
import csv
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils

from mjx_walk import params as P
from mjx_walk import policy_io, variation
from mjx_walk.optim import fitness as F
from mjx_walk.optim import run_folder
from mjx_walk.optim.problem import (  # noqa: F401  (re-exported: es.Problem etc.)
    Problem,
    default_base,
    grid_of,
    knot_regions,
    population_sharding,
    region_knots,
    region_labels,
)

STRATEGIES = ("CMA_ES", "Open_ES", "SNES")
KNOT_KEYS = ("knots", "first_seed")  # config keys of regions "knot", optional on any preset
# Optional on any preset: "terrain", a --terrain spec: every scenario on its own ground of it
# (random kinds: drawn from the run's start seed), in the same one batched call; "solver", a
# --solver text (mjx_walk.model.parse_solver): the physics solved so, recorded in the policy.
OPTIONAL_KEYS = KNOT_KEYS + ("terrain", "solver")

PRESETS: dict[str, dict] = {
    # The paper's grid on the GPU: 10 speeds x 5 slopes x 2 seeds (one pushed), 10 s episodes.
    "grid": {
        "strategy": "CMA_ES", "popsize": 96, "generations": 300, "sigma": 0.3,
        "speeds": [round(0.2 * i, 2) for i in range(1, 11)], "slopes_deg": [-10, -5, 0, 5, 10],
        "seeds": 2, "push_force": [0.0, 60.0], "push_start": 4.0, "push_duration": 0.2,
        "start": ["walking", "rest"], "duration": 8.0, "weights": F.DEFAULT_WEIGHTS,
        "tune": list(P.TUNABLE), "devices": 0, "regions": "none", "variation": None, "midpoints": 0,
    },
    # The campaign behind the shipped policy (issue 10): one CMA-ES per grid speed (regions
    # "speed"), each tuning its speed knot's 40 parameters on that speed's 5 slopes x 4 seeds
    # (walking nominal; rest + noise; walking + noise + 60 N forward push; rest + noise + 40 N
    # backward push), 8 s episodes; the speed term is measured over the last 5 s.
    "grid_regions": {
        "strategy": "CMA_ES", "popsize": 64, "generations": 200, "sigma": 0.5,
        "speeds": [round(0.2 * i, 2) for i in range(1, 11)], "slopes_deg": [-10, -5, 0, 5, 10],
        "seeds": 4, "push_force": [0.0, 0.0, 60.0, -40.0], "push_start": 4.0,
        "push_duration": 0.2, "start": ["walking", "rest"], "duration": 8.0,
        "weights": F.DEFAULT_WEIGHTS, "tune": list(P.TUNABLE), "devices": 0,
        "regions": "speed", "variation": None, "midpoints": 0,
    },
    # grid_regions under issue 13's model and sensing variations: 6 seeds per cell, four of
    # them (rest; walking + 30 N s forward push; rest + 20 N s backward push (issue 13's
    # every-phase target); walking) each with its own mass scale, friction, actuation delay and
    # observation noise (drawn once per run, so every generation sees the same varied models),
    # and the torque-chatter term on (a chattering loop is what a delay breaks); plus the
    # speeds halfway to the neighbouring knots (walking and rest, nominal), where the region's
    # knot is blended with its neighbours' (issue 10: as good between the grid points).
    "robust_regions": {
        "strategy": "CMA_ES", "popsize": 64, "generations": 200, "sigma": 0.3,
        "speeds": [round(0.2 * i, 2) for i in range(1, 11)], "slopes_deg": [-10, -5, 0, 5, 10],
        "seeds": 6, "push_force": [0.0, 0.0, 150.0, -100.0, 0.0, 0.0], "push_start": 4.0,
        "push_duration": 0.2, "start": ["walking", "rest"], "duration": 8.0,
        "weights": dict(F.DEFAULT_WEIGHTS, smooth=1.0), "tune": list(P.TUNABLE), "devices": 0,
        "regions": "speed", "midpoints": 2,
        "variation": {"mass_scale": [0.85, 1.15], "friction": [0.5, 1.2], "delay_ms": [0, 12],
                      "obs_noise": [0.0, 0.03], "seeds": [1, 2, 3, 5]},
    },
    # A few minutes on a 2-core CPU.
    "quick": {
        "strategy": "CMA_ES", "popsize": 8, "generations": 4, "sigma": 0.3,
        "speeds": [0.6, 1.2], "slopes_deg": [0.0], "seeds": 1, "push_force": [0.0],
        "push_start": 3.0, "push_duration": 0.2, "start": "walking", "duration": 2.0,
        "weights": F.DEFAULT_WEIGHTS, "tune": list(P.TUNABLE), "devices": 0,
        "regions": "none", "variation": None, "midpoints": 0,
    },
}
# robust_regions for a robot of known actuation latency (issue 13's item 2 as stated: mass
# x0.85-1.15, friction 0.5-1.2, 8 ms delay, observation noise 0.02 on every varied seed), for a
# policy whose latency predictor (pred_lead, pred_smith) is set to that delay; no nominal
# midpoints (the predictor mispredicts without the delay).
PRESETS["latency_regions"] = dict(
    PRESETS["robust_regions"], sigma=0.2, midpoints=0,
    variation={"mass_scale": [0.85, 1.15], "friction": [0.5, 1.2], "delay_ms": [8, 8],
               "obs_noise": [0.02, 0.02], "seeds": [0, 1, 2, 3, 4, 5]})


# Issue 13's item 2 knot by knot on the GPU (``regions: "knot"``): one CMA-ES per speed x slope
# knot where the latency policy misses most at scale (draws 10-13 of
# experiments/results/heldout_1000_2026-12-21), each tuning its knot's 12 numbers (posture
# tables, push-off, speed trim) on the cells it moves x 40 runs (120 per candidate, an end
# knot's own cell twice), every run its own start seed and draw of all four; 10 s as the grid's
# measure, the acceptance weighted up (it is what item 2 counts).
PRESETS["latency_knots"] = dict(
    PRESETS["grid"], popsize=16, generations=60, sigma=0.7, seeds=40, push_force=[0.0],
    start=["walking"], duration=10.0, weights=dict(F.DEFAULT_WEIGHTS, accepted=4.0),
    regions="knot", first_seed=1000,
    knots=[[1.0, 10], [0.2, 10], [0.2, -10], [1.8, -10], [1.2, 10], [0.8, 10], [0.4, 10],
           [1.0, -10]],
    variation={"mass_scale": [0.85, 1.15], "friction": [0.5, 1.2], "delay_ms": [8, 8],
               "obs_noise": [0.02, 0.02]})


def resolve_config(name_or_path: str | None, *, quick: bool = False) -> dict:
    """A config dict from a preset name, a JSON file (overrides on the 'grid' preset), or None."""
    if quick and name_or_path is None:
        return copy.deepcopy(PRESETS["quick"])
    if name_or_path is None:
        return copy.deepcopy(PRESETS["grid"])
    if name_or_path in PRESETS:
        return copy.deepcopy(PRESETS[name_or_path])
    over = json.loads(Path(name_or_path).read_text())
    if not isinstance(over, dict):
        raise ValueError("a config file must hold a JSON object")
    cfg = copy.deepcopy(PRESETS[over.pop("base", "grid")])
    unknown = set(over) - set(cfg) - set(OPTIONAL_KEYS)
    if unknown:
        raise ValueError(f"unknown config keys {sorted(unknown)}")
    cfg.update(over)
    return validate(cfg)


def validate(cfg: dict) -> dict:
    if cfg["strategy"] not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES}")
    if int(cfg["popsize"]) < 2 or int(cfg["generations"]) < 1:
        raise ValueError("popsize >= 2 and generations >= 1 needed")
    bad = [k for k in cfg["tune"] if k not in P.TUNABLE]
    if bad:
        raise ValueError(f"not tunable: {bad}")
    if not all(np.isfinite(cfg["speeds"])) or not all(np.isfinite(cfg["slopes_deg"])):
        raise ValueError("speeds and slopes must be finite")
    cfg.setdefault("regions", "none")
    if cfg["regions"] not in ("none", "speed", "knot"):
        raise ValueError("regions must be 'none', 'speed' or 'knot'")
    region_knots(cfg)
    knot_regions(cfg)
    cfg.setdefault("variation", None)
    cfg.setdefault("midpoints", 0)
    if int(cfg["midpoints"]) < 0 or int(cfg["midpoints"]) > int(cfg["seeds"]):
        raise ValueError("midpoints must be in 0..seeds")
    if int(cfg["midpoints"]) and cfg["regions"] != "speed":
        raise ValueError("midpoints needs regions 'speed'")
    if cfg["variation"]:
        cfg["variation"] = variation.validate_sample_spec(cfg["variation"], int(cfg["seeds"]))
    if cfg.get("terrain"):
        from mjx_walk import terrain

        terrain.parse(str(cfg["terrain"]))  # ValueError with one line
    if cfg.get("solver"):
        from mjx_walk import model

        model.parse_solver(str(cfg["solver"]))  # ValueError with one line
    unknown = set(cfg["weights"]) - set(F.TERMS)
    if unknown:
        raise ValueError(f"unknown fitness terms {sorted(unknown)}; known: {sorted(F.TERMS)}")
    return cfg


def make_strategy(cfg: dict, dim: int):
    from evosax.algorithms import CMA_ES, SNES, Open_ES

    cls = {"CMA_ES": CMA_ES, "Open_ES": Open_ES, "SNES": SNES}[cfg["strategy"]]
    es = cls(population_size=int(cfg["popsize"]), solution=jnp.zeros(dim))
    hp = es.default_params.replace(std_init=float(cfg["sigma"]))
    return es, hp


def init_states(prob: Problem, key):
    """The strategy, its hyperparameters and one ES state per region (leading axis R), each
    centred on the problem's starting point (z = 0)."""
    es, hp = make_strategy(prob.cfg, prob.dim)
    keys = jax.random.split(key, prob.n_regions)
    return es, hp, jax.vmap(lambda k: es.init(k, jnp.zeros(prob.dim), hp))(keys)


class Checkpoint(NamedTuple):
    """Everything a run needs to continue exactly: the R ES states, each region's best so far,
    the wall time used, the starting vector and the best full vector (for exact export)."""

    state: Any
    best_f: np.ndarray  # (R,)
    best_z: np.ndarray  # (R, D)
    wall: float
    x0: np.ndarray  # (Dfull,)
    best_x: np.ndarray  # (Dfull,)

    def as_dict(self) -> dict:
        return {"state": self.state, "best_f": np.asarray(self.best_f),
                "best_z": np.asarray(self.best_z), "wall": np.float64(self.wall),
                "x0": np.asarray(self.x0), "best_x": np.asarray(self.best_x)}


def train(
    prob: Problem,
    *,
    seed: int = 0,
    # --- resuming ---------------------------------------------------------------------------
    start: tuple[int, Checkpoint] | None = None,
    # --- reporting (all optional, Brax style) -------------------------------------------------
    progress_fn: Callable[[dict], None] = lambda row: None,
    policy_params_fn: Callable[[int, dict, float], None] = lambda g, params, fit: None,
    checkpoint_fn: Callable[[int, Checkpoint], None] = lambda g, ck: None,
    time_budget_s: float | None = None,
) -> tuple[dict, dict]:
    """The ES loop: ``cfg["generations"]`` generations of R independent ES (one per region).

    Args:
      prob: the problem (config, regions, base, scenarios); its ``cfg`` sets the strategy,
        population P (a multiple of the device count when sharded) and generations.
      seed: master seed; generation g draws from ``fold_in(key(seed), g)``, so a run resumed
        from generation g's checkpoint continues exactly.
      start: ``(first generation, Checkpoint)`` to resume from.
      progress_fn: called with one metrics row per generation (``iteration``, ``fitness_best``
        (mean over regions of each region's best), ``fitness_mean``, ``env_steps``, ``wall_s``,
        ``term_<name>`` per fitness term, ``fitness_best_<label>`` per region: ``v<speed>`` or
        ``k<speed>_<slope>``, :func:`mjx_walk.optim.problem.region_labels`).
      policy_params_fn: called with (generation, full params, fitness) when a best improves.
      checkpoint_fn: called with (generation, Checkpoint) after every generation.
      time_budget_s: stop after the first generation that ends past this wall time.

    Returns:
      ``(params, metrics)``: the best full parameter dict (every region's best combined) and
      ``{"fitness_best", "generations", "env_steps", "wall_s", "rows", "best_z", "best_f"}``.
    """
    cfg = prob.cfg
    R = prob.n_regions
    key = jax.random.key(seed)
    es, hp, state = init_states(prob, jax.random.fold_in(key, 10**6))
    sharding = population_sharding(cfg.get("devices"))
    if sharding is not None and int(cfg["popsize"]) % len(sharding.mesh.devices.flat):
        raise ValueError("popsize must be a multiple of the device count to shard it")
    eval_fn = prob.sharded_evaluate(sharding)
    ask = jax.jit(jax.vmap(es.ask, in_axes=(0, 0, None)))
    tell = jax.jit(jax.vmap(es.tell, in_axes=(0, 0, 0, 0, None)))

    best_f, best_z = np.full(R, -np.inf), np.zeros((R, prob.dim))
    first, wall0 = 0, 0.0
    if start is not None:
        first, ck = start
        if not np.allclose(np.asarray(ck.x0), prob.x0):
            raise ValueError("--resume: the run started from another base policy")
        state, wall0 = ck.state, ck.wall
        best_f, best_z = np.asarray(ck.best_f), np.asarray(ck.best_z)
    gens = int(cfg["generations"])
    steps_per_gen = R * int(cfg["popsize"]) * (prob.n_env // R) * prob.steps_per_episode
    labels = region_labels(cfg)  # one per region (none with one region)
    t0 = time.perf_counter() - wall0
    t_call = time.perf_counter()
    rows, done = [], first
    for g in range(first, gens):
        kg = jax.random.fold_in(key, g)
        k_ask, k_tell = (jax.random.split(k, R) for k in jax.random.split(kg))
        z, state = ask(k_ask, state, hp)
        if g == 0:  # the starting point itself is a candidate: the best never falls below it
            z = z.at[:, 0].set(0.0)
        t_eval = time.perf_counter()
        if sharding is None:
            fit, means = eval_fn(z)
        else:  # every process holds the same z; each device simulates its slice of it
            z_np = np.asarray(z)
            zg = jax.make_array_from_callback(z_np.shape, sharding, lambda idx, a=z_np: a[idx])
            fit, means = jax.tree_util.tree_map(
                lambda a: jnp.asarray(multihost_utils.process_allgather(a, tiled=True)),
                eval_fn(zg))
        jax.block_until_ready(fit)
        rollout_s = time.perf_counter() - t_eval  # the batched rollout; the rest is overhead
        fit = jnp.where(jnp.isfinite(fit), fit, -1e6)
        state, _ = tell(k_tell, z, -fit, state, hp)  # evosax minimises
        fit_np, z_np = np.asarray(fit), np.asarray(z, dtype=np.float64)  # one host sync
        i = np.argmax(fit_np, axis=1)  # best candidate of each region this generation
        gen_best = fit_np[np.arange(R), i]
        better = gen_best > best_f
        if better.any():
            best_f = np.where(better, gen_best, best_f)
            best_z = np.where(better[:, None], z_np[np.arange(R), i], best_z)
            policy_params_fn(g, prob.params_from_vector(prob.full_vector(best_z)),
                             float(best_f.mean()))
        wall = time.perf_counter() - t0
        row = {"iteration": g, "fitness_best": float(best_f.mean()),
               "fitness_mean": float(fit_np.mean()), "fitness_gen_best": float(gen_best.mean()),
               "env_steps": steps_per_gen * (g + 1), "wall_s": round(wall, 3),
               "rollout_s": round(rollout_s, 4)}
        row.update({f"term_{k}": float(np.asarray(v)[np.arange(R), i].mean())
                    for k, v in means.items()})
        if labels:
            row.update({f"fitness_best_{lab}": float(f)
                        for lab, f in zip(labels, best_f, strict=True)})
        rows.append(row)
        progress_fn(row)
        checkpoint_fn(g, Checkpoint(state, best_f, best_z, wall, prob.x0,
                                    prob.full_vector(best_z)))
        done = g + 1
        if time_budget_s is not None and time.perf_counter() - t_call > time_budget_s:
            break  # clean stop after a checkpoint; resuming continues from here
    best_full = prob.full_vector(best_z)
    return prob.params_from_vector(best_full), {
        "fitness_best": float(best_f.mean()), "generations": done,
        "env_steps": steps_per_gen * done, "wall_s": time.perf_counter() - t0, "rows": rows,
        "best_z": best_z, "best_f": best_f}


def train_es(out: str | Path, *, config: dict | None = None, seed: int = 0, resume: bool = False,
             progress: bool = True, base: dict | None = None,
             time_budget_s: float | None = None, refine_steps: int = 0,
             refine_lr: float = 0.02, sim=None, desc: str = "train-es") -> dict:
    """:func:`train` with a run folder: ``config.json`` (first), ``base.npz`` (the starting
    policy), orbax checkpoints every generation (asynchronous), ``metrics.csv``, ``policy.npz``
    (best so far, atomic), a tqdm bar. Returns ``{"fitness_best", "generations", "env_steps",
    "wall_s", "params", "rows"}``.

    Args:
      out: run folder. config: a config dict (see ``PRESETS``); seed: master seed;
      resume: continue from the latest checkpoint in ``out`` (config.json must match).
      base: starting policy (default: the run's own ``base.npz`` when resuming, else the
        shipped policy).
      time_budget_s: stop cleanly (after a checkpoint) once this much wall time has passed in
        this call; ``--resume`` continues exactly where it stopped.
      sim: the :class:`mjx_walk.rollout.Sim` to simulate (default: the shipped robot).
      desc: the progress bar's label.
      refine_steps: after the last generation of a one-region run, this many forward-mode
        gradient (Adam) steps from the best candidate (:func:`mjx_walk.optim.grad.refine`);
        ``refine.json`` reports whether it helped, and ``policy.npz`` takes the refined point
        only if it is better.
    """
    import orbax.checkpoint as ocp

    cfg = validate(copy.deepcopy(config or PRESETS["grid"]))
    out = run_folder.write_config(out, cfg, seed, resume)

    spec = None if sim is None else sim.spec  # the robot: its model hash goes in the files
    if resume and base is None and (out / "base.npz").exists():
        base = policy_io.load_policy(out / "base.npz", spec)[0]  # the run's own start
    prob = Problem(cfg, base, sim)
    if not (out / "base.npz").exists():  # the starting policy: export rebuilds the run from it
        policy_io.save_policy(out / "base.npz", prob.base, {"role": "train-es starting point"},
                              spec=spec)
    mngr = ocp.CheckpointManager(out / "checkpoints",
                                 options=ocp.CheckpointManagerOptions(max_to_keep=3))
    rows: list[dict] = []
    start = None
    if resume and mngr.latest_step() is not None:
        step = mngr.latest_step()
        state0 = init_states(prob, jax.random.key(0))[2]  # only its structure matters
        tmpl = Checkpoint(state0, np.zeros(prob.n_regions), np.zeros((prob.n_regions, prob.dim)),
                          0.0, prob.x0, prob.x0).as_dict()
        ck = mngr.restore(step, args=ocp.args.StandardRestore(tmpl))
        start = (step + 1, Checkpoint(ck["state"], ck["best_f"], ck["best_z"], float(ck["wall"]),
                                      ck["x0"], ck["best_x"]))
        if (out / "metrics.csv").exists():
            with open(out / "metrics.csv") as f:
                rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= step]
            if rows and "rollout_s" not in rows[0]:  # a run started before the column
                rows = [dict(r, rollout_s="") for r in rows]

    pbar = None
    if progress:
        from tqdm import tqdm

        pbar = tqdm(total=int(cfg["generations"]), initial=start[0] if start else 0,
                    desc=desc, unit="gen")

    def progress_fn(row):
        rows.append(row)
        run_folder.write_metrics_csv(out / "metrics.csv", rows)
        if pbar is not None:
            pbar.set_postfix(best=f"{row['fitness_best']:.3f}", mean=f"{row['fitness_mean']:.3f}")
            pbar.update(1)

    def policy_params_fn(g, params, fit):
        meta = {"optimiser": f"evosax {cfg['strategy']}", "seed": seed, "generation": g,
                "fitness": fit, "regions": cfg["regions"],
                "grid": ({"knots": cfg["knots"]} if cfg["regions"] == "knot"
                         else {k: cfg[k] for k in ("speeds", "slopes_deg")})}
        if cfg.get("solver"):
            meta["solver"] = cfg["solver"]
        policy_io.save_policy(out / "policy.npz", params, meta, spec=spec)

    def checkpoint_fn(g, ck):  # asynchronous: the next save (or close) waits for this one
        mngr.save(g, args=ocp.args.StandardSave(ck.as_dict()))

    params, res = train(prob, seed=seed, start=start, progress_fn=progress_fn,
                        policy_params_fn=policy_params_fn, checkpoint_fn=checkpoint_fn,
                        time_budget_s=time_budget_s)
    mngr.wait_until_finished()
    mngr.close()
    if pbar is not None:
        pbar.close()
    best_mean = res["fitness_best"]
    if refine_steps and len(rows) == int(cfg["generations"]) and prob.n_regions == 1:
        from mjx_walk.optim import grad

        ref = grad.refine(prob, res["best_z"][0], steps=refine_steps, lr=refine_lr)
        z_ref = jnp.asarray(ref["z"][None, None], jnp.float32)
        f_ref = float(np.asarray(prob.sharded_evaluate(None)(z_ref)[0])[0, 0])
        report = {"es_best": best_mean, "refined": f_ref, "history": ref["history"],
                  "helped": f_ref > best_mean, "steps": refine_steps, "lr": refine_lr}
        policy_io.atomic_write_text(out / "refine.json", json.dumps(report, indent=1))
        if f_ref > best_mean:
            best_mean = f_ref
            params = prob.params_from_vector(prob.full_vector(ref["z"][None]))
            policy_io.save_policy(out / "policy.npz", params,
                                  {"optimiser": f"evosax {cfg['strategy']} + forward-mode Adam",
                                   "seed": seed, "fitness": best_mean}, spec=spec)
    env_steps = int(float(rows[-1]["env_steps"])) if rows else 0
    return {"fitness_best": best_mean, "generations": len(rows), "env_steps": env_steps,
            "wall_s": res["wall_s"], "params": params, "rows": rows}


def best_from_run(run: str | Path, base: dict | None = None) -> tuple[dict, dict]:
    """The best policy of a train-es run folder, exactly: the tuned vector stored in its latest
    checkpoint on top of the run's own starting policy (``base.npz`` in the run folder; ``base``
    is used only for runs made before that file existed)."""
    import orbax.checkpoint as ocp

    run = Path(run).resolve()
    cfg = json.loads((run / "config.json").read_text())["config"]
    names = tuple(cfg["tune"])
    mngr = ocp.CheckpointManager(run / "checkpoints")
    step = mngr.latest_step()
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {run / 'checkpoints'}")
    ck = mngr.restore(step)
    x = np.asarray(ck["best_x"], dtype=np.float64)
    if (run / "base.npz").exists():  # the run's own starting point, exactly
        base = policy_io.load_policy(run / "base.npz")[0]
    elif base is None:
        base = default_base()
    return P.unflatten(np, x, base, names), {"optimiser": f"evosax {cfg['strategy']}",
                                             "run": str(run), "generation": int(step),
                                             "fitness": float(np.mean(ck["best_f"]))}
