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
import io
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils

from mjx_walk import params as P
from mjx_walk import policy_io, rollout, scenario
from mjx_walk.optim import fitness as F

STRATEGIES = ("CMA_ES", "Open_ES", "SNES")

PRESETS: dict[str, dict] = {
    # The paper's grid on the GPU: 10 speeds x 5 slopes x 2 seeds (one pushed), 10 s episodes.
    "grid": {
        "strategy": "CMA_ES", "popsize": 96, "generations": 300, "sigma": 0.3,
        "speeds": [round(0.2 * i, 2) for i in range(1, 11)], "slopes_deg": [-10, -5, 0, 5, 10],
        "seeds": 2, "push_force": [0.0, 60.0], "push_start": 4.0, "push_duration": 0.2,
        "start": ["walking", "rest"], "duration": 8.0, "weights": F.DEFAULT_WEIGHTS,
        "tune": list(P.TUNABLE), "devices": 0, "regions": "none",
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
        "regions": "speed",
    },
    # A few minutes on a 2-core CPU.
    "quick": {
        "strategy": "CMA_ES", "popsize": 8, "generations": 4, "sigma": 0.3,
        "speeds": [0.6, 1.2], "slopes_deg": [0.0], "seeds": 1, "push_force": [0.0],
        "push_start": 3.0, "push_duration": 0.2, "start": "walking", "duration": 2.0,
        "weights": F.DEFAULT_WEIGHTS, "tune": list(P.TUNABLE), "devices": 0,
        "regions": "none",
    },
}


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
    unknown = set(over) - set(cfg)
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
    if cfg["regions"] not in ("none", "speed"):
        raise ValueError("regions must be 'none' or 'speed'")
    region_knots(cfg)
    unknown = set(cfg["weights"]) - set(F.TERMS)
    if unknown:
        raise ValueError(f"unknown fitness terms {sorted(unknown)}; known: {sorted(F.TERMS)}")
    return cfg


def grid_of(cfg: dict) -> scenario.Grid:
    return scenario.Grid(speeds=tuple(cfg["speeds"]), slopes_deg=tuple(cfg["slopes_deg"]),
                         seeds=int(cfg["seeds"]), push_force=tuple(cfg["push_force"]),
                         push_start=float(cfg["push_start"]),
                         push_duration=float(cfg["push_duration"]),
                         start=tuple(np.atleast_1d(cfg["start"]).tolist()))


def population_sharding(n_devices: int | None = None):
    """A ``NamedSharding`` that splits the population axis (axis 1 of the (R, P, D) candidates)
    over a 1-D mesh of devices.

    With several GPUs (or hosts, after ``jax.distributed.initialize()``) the candidates of one
    generation are spread over ``jax.devices()``; each device simulates its slice of candidates
    x all cells x seeds. None when there is only one device.
    """
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    devs = jax.devices()[: n_devices or None]
    if len(devs) < 2:
        return None
    mesh = Mesh(np.asarray(devs), ("pop",))
    return NamedSharding(mesh, PartitionSpec(None, "pop", None))


def region_knots(cfg: dict) -> list[int]:
    """Speed-knot index of each region: ``regions: "speed"`` makes one region per grid speed
    (each must be a knot of :data:`mjx_walk.params.SPEED_KNOTS`); ``"none"`` one region."""
    if cfg.get("regions", "none") == "none":
        return []
    knots = np.asarray(P.SPEED_KNOTS)
    out = []
    for v in cfg["speeds"]:
        i = int(np.argmin(np.abs(knots - v)))
        if abs(knots[i] - v) > 1e-6:
            raise ValueError(f"regions 'speed': speed {v} is not a knot {P.SPEED_KNOTS}")
        out.append(i)
    if len(set(out)) != len(out):
        raise ValueError("regions 'speed': speeds must be distinct")
    return out


class Problem:
    """Maps normalised vectors z (R, P, D) to fitness (R, P) with one batched MJX call.

    R regions, each with its own ES: region r searches the D parameters ``idx[r]`` (indices into
    the flat tunable vector) on its own scenarios. ``regions: "none"``: R = 1, every tunable
    parameter, every cell. ``regions: "speed"``: one region per grid speed, searching the
    parameters of that speed knot (:func:`mjx_walk.params.region_indices`) on that speed's
    slopes x seeds; on a grid speed only its knot acts, so the regions' bests combine exactly.
    The search space is normalised: ``x = clip(x0 + z * scale, low, high)``.
    """

    def __init__(self, cfg: dict, base: dict | None = None, sim: rollout.Sim | None = None):
        self.cfg = cfg
        self.names = tuple(cfg["tune"])
        self.base = base if base is not None else default_base()
        self.lo, self.hi = P.flat_bounds(self.names)
        self.x0 = np.clip(P.flatten(self.base, self.names), self.lo, self.hi)
        self.scale = P.flat_scale(self.names)
        knots = region_knots(cfg)
        if knots:
            self.idx = np.stack([P.region_indices(k, self.names) for k in knots])
        else:
            self.idx = np.arange(self.x0.size)[None, :]
        self.n_regions, self.dim = self.idx.shape
        self.sim = sim or rollout.Sim()
        self.duration = float(cfg["duration"])
        self.scn = grid_of(cfg).scenarios()
        n = int(np.asarray(self.scn.speed).shape[0])
        self.n_env = n
        per = n // self.n_regions  # scenarios are speed-major: region r is a contiguous block
        q, v = self.sim.initial_states(self.scn)
        shape = (self.n_regions, per)
        self._q = jnp.asarray(q.reshape(shape + (-1,)), jnp.float32)
        self._v = jnp.asarray(v.reshape(shape + (-1,)), jnp.float32)
        self._scn = scenario.Scenario(*[jnp.asarray(np.asarray(x).reshape(shape))
                                        for x in self.scn])
        self._rollout = rollout.make_batch_rollout(self.sim, self.duration, regions=True,
                                                   jit=False)
        self._base_j = {k: jnp.asarray(v, jnp.float32) for k, v in self.base.items()}
        self.weights = dict(cfg["weights"])
        self.steps_per_episode = int(round(self.duration / float(self.sim.m.opt.timestep)))

    def full_vector(self, z) -> np.ndarray:
        """The flat tunable vector (Dfull,) that combines each region's z (R, D) (numpy)."""
        z = np.asarray(z, dtype=np.float64).reshape(self.n_regions, self.dim)
        x = self.x0.copy()
        for r in range(self.n_regions):
            i = self.idx[r]
            x[i] = np.clip(self.x0[i] + z[r] * self.scale[i], self.lo[i], self.hi[i])
        return x

    def params_from_vector(self, x) -> dict:
        """A full parameter dict (numpy) from a flat tunable vector."""
        return P.unflatten(np, np.asarray(x, dtype=np.float64), self.base, self.names)

    def params_of(self, z):
        """Parameter dict with leading axes (R, P) for normalised vectors z (R, P, D) (jax)."""
        idx = jnp.asarray(self.idx)
        x0, sc = jnp.asarray(self.x0, jnp.float32), jnp.asarray(self.scale, jnp.float32)
        lo, hi = jnp.asarray(self.lo, jnp.float32), jnp.asarray(self.hi, jnp.float32)

        def one_region(zr, ir):  # (P, D), (D,) -> (P, Dfull)
            vals = jnp.clip(x0[ir] + zr * sc[ir], lo[ir], hi[ir])
            return jnp.broadcast_to(x0, (zr.shape[0], x0.size)).at[:, ir].set(vals)

        x = jax.vmap(one_region)(z, idx)
        out = P.unflatten(jnp, x, self._base_j, self.names)
        lead = z.shape[:-1]
        return {k: (v if k in self.names else jnp.broadcast_to(v, lead + np.shape(v)))
                for k, v in out.items()}

    def sharded_evaluate(self, sharding=None):
        """``jit(evaluate)``, with the population axis of z split over ``sharding``'s devices
        (P must be a multiple of the device count). Results equal one device's up to float
        reassociation: candidates are independent, so nothing is reduced across devices."""
        if sharding is None:
            return jax.jit(self.evaluate)
        out = jax.sharding.NamedSharding(sharding.mesh, jax.sharding.PartitionSpec(None, "pop"))
        return jax.jit(self.evaluate, in_shardings=(sharding,), out_shardings=(out, out))

    def evaluate(self, z):
        """(fitness (R, P), per-term means dict of (R, P)) for z of shape (R, P, D), on device."""
        summary = self._rollout(self.params_of(z), self._scn, self._q, self._v)
        t = F.terms(summary, self._scn.speed[:, None, :], self.duration)
        return F.aggregate(t, self.weights, axis=-1)


def default_base() -> dict:
    """Where a search starts unless told otherwise: the shipped policy (hand-set defaults if it
    is missing)."""
    if policy_io.SHIPPED.exists():
        return policy_io.load_policy(policy_io.SHIPPED)[0]
    return P.default_params()


def make_strategy(cfg: dict, dim: int):
    from evosax.algorithms import CMA_ES, SNES, Open_ES

    cls = {"CMA_ES": CMA_ES, "Open_ES": Open_ES, "SNES": SNES}[cfg["strategy"]]
    es = cls(population_size=int(cfg["popsize"]), solution=jnp.zeros(dim))
    hp = es.default_params.replace(std_init=float(cfg["sigma"]))
    return es, hp


def _write_csv(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    policy_io.atomic_write_text(path, buf.getvalue())


def train_es(out: str | Path, *, config: dict | None = None, seed: int = 0, resume: bool = False,
             progress: bool = True, base: dict | None = None,
             time_budget_s: float | None = None, refine_steps: int = 0,
             refine_lr: float = 0.02) -> dict:
    """Run ES; returns ``{"fitness_best", "generations", "env_steps", "wall_s", "params"}``.

    Args:
      out: run folder (config.json, checkpoints/, metrics.csv, policy.npz).
      config: a config dict (see ``PRESETS``); seed: master seed;
      resume: continue from the latest checkpoint in ``out`` (config.json must match).
      time_budget_s: stop cleanly (after a checkpoint) once this much wall time has passed in
        this call; ``--resume`` continues exactly where it stopped.
      refine_steps: after the last generation, this many forward-mode gradient (Adam) steps
        from the best candidate (:func:`mjx_walk.optim.grad.refine`); ``refine.json`` reports
        whether it helped, and ``policy.npz`` takes the refined point only if it is better.
    """
    import orbax.checkpoint as ocp

    out = Path(out).resolve()
    cfg = validate(copy.deepcopy(config or PRESETS["grid"]))
    cfg_path = out / "config.json"
    if resume and cfg_path.exists():
        saved = json.loads(cfg_path.read_text())
        if saved["config"] != json.loads(json.dumps(cfg)) or saved["seed"] != seed:
            raise ValueError(f"--resume: config/seed differ from {cfg_path}")
    out.mkdir(parents=True, exist_ok=True)
    policy_io.atomic_write_text(cfg_path, json.dumps({"config": cfg, "seed": seed}, indent=1))

    prob = Problem(cfg, base)
    if not (out / "base.npz").exists():  # the starting policy: export rebuilds the run from it
        policy_io.save_policy(out / "base.npz", prob.base, {"role": "train-es starting point"})
    es, hp = make_strategy(cfg, prob.dim)
    R = prob.n_regions
    key = jax.random.key(seed)
    init = jax.vmap(lambda k: es.init(k, jnp.zeros(prob.dim), hp))
    state = init(jax.random.split(jax.random.fold_in(key, 10**6), R))
    sharding = population_sharding(cfg.get("devices"))
    if sharding is not None and int(cfg["popsize"]) % len(sharding.mesh.devices.flat):
        raise ValueError("popsize must be a multiple of the device count to shard it")
    eval_fn = prob.sharded_evaluate(sharding)
    ask = jax.jit(jax.vmap(es.ask, in_axes=(0, 0, None)))
    tell = jax.jit(jax.vmap(es.tell, in_axes=(0, 0, 0, 0, None)))

    mngr = ocp.CheckpointManager(out / "checkpoints",
                                 options=ocp.CheckpointManagerOptions(max_to_keep=3))
    rows: list[dict] = []
    best_f, best_z = np.full(R, -np.inf), np.zeros((R, prob.dim))
    start_gen, wall0 = 0, 0.0
    if resume and mngr.latest_step() is not None:
        step = mngr.latest_step()
        tmpl = {"state": state, "best_f": best_f, "best_z": best_z, "wall": np.float64(0),
                "x0": prob.x0, "best_x": prob.x0}
        ck = mngr.restore(step, args=ocp.args.StandardRestore(tmpl))
        state, best_f, best_z = ck["state"], np.asarray(ck["best_f"]), np.asarray(ck["best_z"])
        if not np.allclose(np.asarray(ck["x0"]), prob.x0):
            raise ValueError("--resume: the run started from another base policy")
        wall0 = float(ck["wall"])
        start_gen = step + 1
        if (out / "metrics.csv").exists():
            with open(out / "metrics.csv") as f:
                rows = [r for r in csv.DictReader(f) if int(r["iteration"]) <= step]

    gens = int(cfg["generations"])
    pbar = None
    if progress:
        from tqdm import tqdm

        pbar = tqdm(total=gens, initial=start_gen, desc="train-es", unit="gen")
    t0 = time.perf_counter() - wall0
    steps_per_gen = R * int(cfg["popsize"]) * (prob.n_env // R) * prob.steps_per_episode
    t_call = time.perf_counter()
    speeds = list(cfg["speeds"]) if region_knots(cfg) else []  # one region per speed
    for g in range(start_gen, gens):
        kg = jax.random.fold_in(key, g)
        k_ask, k_tell = (jax.random.split(k, R) for k in jax.random.split(kg))
        z, state = ask(k_ask, state, hp)
        if sharding is None:
            fit, means = eval_fn(z)
        else:  # every process holds the same z; each device simulates its slice of it
            z_np = np.asarray(z)
            zg = jax.make_array_from_callback(z_np.shape, sharding, lambda idx, a=z_np: a[idx])
            fit, means = jax.tree_util.tree_map(
                lambda a: jnp.asarray(multihost_utils.process_allgather(a, tiled=True)),
                eval_fn(zg))
        fit = jnp.where(jnp.isfinite(fit), fit, -1e6)
        state, _ = tell(k_tell, z, -fit, state, hp)  # evosax minimises
        fit_np, z_np = np.asarray(fit), np.asarray(z, dtype=np.float64)
        i = np.argmax(fit_np, axis=1)  # best candidate of each region this generation
        gen_best = fit_np[np.arange(R), i]
        better = gen_best > best_f
        if better.any():
            best_f = np.where(better, gen_best, best_f)
            best_z = np.where(better[:, None], z_np[np.arange(R), i], best_z)
            meta = {"optimiser": f"evosax {cfg['strategy']}", "seed": seed, "generation": g,
                    "fitness": float(best_f.mean()), "regions": cfg.get("regions", "none"),
                    "grid": {k: cfg[k] for k in ("speeds", "slopes_deg")}}
            policy_io.save_policy(out / "policy.npz",
                                  prob.params_from_vector(prob.full_vector(best_z)), meta)
        wall = time.perf_counter() - t0
        row = {"iteration": g, "fitness_best": float(best_f.mean()),
               "fitness_mean": float(fit_np.mean()), "fitness_gen_best": float(gen_best.mean()),
               "env_steps": steps_per_gen * (g + 1), "wall_s": round(wall, 3)}
        row.update({f"term_{k}": float(np.asarray(v)[np.arange(R), i].mean())
                    for k, v in means.items()})
        if speeds:
            row.update({f"fitness_best_v{v:g}": float(f)
                        for v, f in zip(speeds, best_f, strict=True)})
        rows.append(row)
        _write_csv(out / "metrics.csv", rows)
        mngr.save(g, args=ocp.args.StandardSave(
            {"state": state, "best_f": best_f, "best_z": best_z, "wall": np.float64(wall),
             "x0": prob.x0, "best_x": prob.full_vector(best_z)}))
        if pbar is not None:
            pbar.set_postfix(best=f"{best_f.mean():.3f}", mean=f"{fit_np.mean():.3f}")
            pbar.update(1)
        if time_budget_s is not None and time.perf_counter() - t_call > time_budget_s:
            break  # clean stop after a checkpoint; --resume continues from here
    mngr.wait_until_finished()
    if pbar is not None:
        pbar.close()
    mngr.close()
    best_full = prob.full_vector(best_z)
    best_mean = float(best_f.mean())
    if refine_steps and len(rows) == gens and R == 1:
        from mjx_walk.optim import grad

        ref = grad.refine(prob, best_z[0], steps=refine_steps, lr=refine_lr)
        z_ref = jnp.asarray(ref["z"][None, None], jnp.float32)
        f_ref = float(np.asarray(prob.sharded_evaluate(None)(z_ref)[0])[0, 0])
        report = {"es_best": best_mean, "refined": f_ref, "history": ref["history"],
                  "helped": f_ref > best_mean, "steps": refine_steps, "lr": refine_lr}
        policy_io.atomic_write_text(out / "refine.json", json.dumps(report, indent=1))
        if f_ref > best_mean:
            best_mean, best_full = f_ref, prob.full_vector(ref["z"][None])
            policy_io.save_policy(out / "policy.npz", prob.params_from_vector(best_full),
                                  {"optimiser": f"evosax {cfg['strategy']} + forward-mode Adam",
                                   "seed": seed, "fitness": best_mean})
    done = len(rows)
    return {"fitness_best": best_mean, "generations": done, "env_steps": steps_per_gen * done,
            "wall_s": time.perf_counter() - t0, "params": prob.params_from_vector(best_full),
            "rows": rows}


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
