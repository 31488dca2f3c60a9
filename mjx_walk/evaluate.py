"""Evaluation as a library layer: a sweep of runs -> a runs table, on MJX or the CPU runner.

A :class:`Sweep` is data: speed x slope cells x starts x seeds, one push, a variation (named
preset or ranges), a draw seed, a duration and a terrain. :func:`run` plays every run of it with
one policy and returns one ``grid`` JSON object per run (interface.md: the ``replay`` keys plus
``start``, ``seed`` and ``accepted``), on MJX in ONE batched call or on the CPU runner through
ONE process pool (:func:`cpu_map`). :func:`run_population` evaluates several policies on the
same runs in one MJX call. ``mjx-walk grid``, ``tune``, the reports and the tests call these.

Runs are ordered speed-major: speed, slope, start, seed. A ranged variation (``LO:HI``) is one
uniform draw per run from ``numpy.random.default_rng(draw_seed)`` in that order, keys in
:data:`VARIATION_KEYS` order; another draw seed is another (held-out) draw of every run.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from mjx_walk import metrics, scenario
from mjx_walk import variation as V

DRAW_SEED = 20261214  # the default seed of the per-run variation draws
VARIATION_KEYS = ("mass_scale", "friction", "delay_ms", "obs_noise")
VARIATION_RANGES = dict(zip(VARIATION_KEYS, (V.MASS_SCALE_RANGE, V.FRICTION_RANGE,
                                             V.DELAY_MS_RANGE, V.OBS_NOISE_RANGE), strict=True))

# Named variations, each key a (lo, hi) range (lo == hi: that value on every run). One factor at
# a time at the ends of the robustness ranges, then all of them at once ("all_four": the
# project's combined variation of model, actuation and sensing).
VARIATIONS: dict[str, dict[str, tuple[float, float]]] = {
    "nominal": {},
    "mass_x0.85": {"mass_scale": (0.85, 0.85)},
    "mass_x1.15": {"mass_scale": (1.15, 1.15)},
    "friction_0.5": {"friction": (0.5, 0.5)},
    "friction_1.2": {"friction": (1.2, 1.2)},
    "delay_4ms": {"delay_ms": (4.0, 4.0)},
    "delay_8ms": {"delay_ms": (8.0, 8.0)},
    "obs_noise_0.02": {"obs_noise": (0.02, 0.02)},
    "all_four": {"mass_scale": (0.85, 1.15), "friction": (0.5, 1.2), "delay_ms": (8.0, 8.0),
                 "obs_noise": (0.02, 0.02)},
    "all_but_delay": {"mass_scale": (0.85, 1.15), "friction": (0.5, 1.2),
                      "obs_noise": (0.02, 0.02)},
    "low_friction_8ms": {"friction": (0.55, 0.55), "delay_ms": (8.0, 8.0),
                         "obs_noise": (0.02, 0.02)},
}


def variation_of(spec: str | dict | None) -> dict[str, tuple[float, float]]:
    """A variation as ``{key: (lo, hi)}`` in :data:`VARIATION_KEYS` order, from a preset name
    of :data:`VARIATIONS`, a dict of values or ``[lo, hi]`` pairs, or None (nominal); checked
    against the accepted ranges (ValueError with one line)."""
    if spec is None:
        return {}
    if isinstance(spec, str):
        if spec not in VARIATIONS:
            raise ValueError(f"unknown variation {spec!r}; known: {sorted(VARIATIONS)}")
        spec = VARIATIONS[spec]
    unknown = set(spec) - set(VARIATION_KEYS)
    if unknown:
        raise ValueError(f"variation: unknown keys {sorted(unknown)}; known: {VARIATION_KEYS}")
    out = {}
    for k in VARIATION_KEYS:
        if k not in spec:
            continue
        v = spec[k]
        lo, hi = (float(v), float(v)) if np.ndim(v) == 0 else (float(v[0]), float(v[-1]))
        a, b = VARIATION_RANGES[k]
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise ValueError(f"variation: {k} must be finite")
        if not a <= lo <= hi <= b:
            raise ValueError(f"variation: {k} must be LO <= HI within [{a:g}, {b:g}]")
        out[k] = (lo, hi)
    return out


def draw(spec: dict[str, tuple[float, float]], n: int, draw_seed: int = DRAW_SEED) -> list[dict]:
    """The variation values of ``n`` runs: each key its value, or one uniform draw per run from
    ``(lo, hi)``, drawn run by run in key order from ``default_rng(draw_seed)`` (the one draw
    of every sweep: the grid's ``--draw-seed``)."""
    rng = np.random.default_rng(draw_seed)
    return [{k: (lo if lo == hi else float(rng.uniform(lo, hi))) for k, (lo, hi) in spec.items()}
            for _ in range(n)]


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A set of runs as data (SI units, slopes in degrees); see the module docstring for the
    order of runs and of the variation draw."""

    speeds: tuple[float, ...] = tuple(np.round(np.arange(0.2, 2.0001, 0.2), 6))
    slopes_deg: tuple[float, ...] = (-10.0, -5.0, 0.0, 5.0, 10.0)
    starts: tuple[str, ...] = ("walking",)
    seeds: int = 1  # seeds first_seed .. first_seed + seeds - 1 in every cell and start
    first_seed: int = 0  # seed 0 is the nominal initial state; others perturb it
    push: tuple[float, float, float] | None = None  # (force N, duration s, start s)
    variation: str | dict | None = None  # a :data:`VARIATIONS` name or ranges
    draw_seed: int = DRAW_SEED
    duration: float = 10.0
    terrain: object | None = None  # a :class:`mjx_walk.terrain.Terrain`, None = flat
    solver: tuple = ()  # MuJoCo solver overrides, (key, value) pairs (model.parse_solver)

    def __post_init__(self):
        object.__setattr__(self, "speeds", tuple(float(v) for v in self.speeds))
        object.__setattr__(self, "slopes_deg", tuple(float(s) for s in self.slopes_deg))
        object.__setattr__(self, "starts", tuple(self.starts))
        bad = set(self.starts) - {"rest", "walking"}
        if bad:
            raise ValueError(f"starts must be 'rest' or 'walking', got {sorted(bad)}")
        variation_of(self.variation)  # checked early: a bad sweep fails before any run

    @property
    def spec(self) -> dict[str, tuple[float, float]]:
        return variation_of(self.variation)

    def keys(self) -> list[tuple[float, float, str, int]]:
        """(speed, slope deg, start, seed) of every run, in run order."""
        return [(v, s, st, self.first_seed + k) for v in self.speeds for s in self.slopes_deg
                for st in self.starts for k in range(self.seeds)]

    def scenarios(self) -> list[scenario.Scenario]:
        """One :class:`mjx_walk.scenario.Scenario` per run, in run order."""
        keys = self.keys()
        draws = draw(self.spec, len(keys), self.draw_seed)
        return [scenario.make(v, s, self.push, st, k, **d)
                for (v, s, st, k), d in zip(keys, draws, strict=True)]

    def __len__(self) -> int:
        return len(self.speeds) * len(self.slopes_deg) * len(self.starts) * self.seeds


def grid(speeds: Iterable[float] | None = None, slopes_deg: Iterable[float] | None = None,
         **kw) -> Sweep:
    """A :class:`Sweep` over the paper's grid (0.2..2.0 m/s x -10..10 deg) unless told
    otherwise; keyword arguments are :class:`Sweep` fields."""
    d = Sweep()
    return Sweep(speeds=tuple(speeds) if speeds is not None else d.speeds,
                 slopes_deg=tuple(slopes_deg) if slopes_deg is not None else d.slopes_deg, **kw)


# ---- runners -------------------------------------------------------------------------------------
def _finish(r: dict, terrain) -> dict:
    from mjx_walk import terrain as T

    r.update(T.record(T.nonflat(terrain), int(r.get("seed", 0))))
    r["accepted"] = metrics.acceptance(r)
    return r


def run_cells(params_P: dict, cells: Sequence[scenario.Scenario], duration: float, *,
              policy: str = "", terrain=None, sim=None, fn: Callable | None = None
              ) -> list[list[dict]]:
    """Every scenario of ``cells`` with each of the P policies of ``params_P`` (arrays with a
    leading population axis), in ONE batched MJX call: P runs tables (lists of ``grid`` JSON
    objects, per-touchdown lists omitted). ``sim``/``fn``: a prebuilt
    :class:`mjx_walk.rollout.Sim` and batch rollout to reuse (else cached per duration)."""
    from mjx_walk import rollout

    cells = list(cells)
    vary = any(not V.is_nominal(c) for c in cells)
    from mjx_walk import terrain as T

    terrain = T.nonflat(terrain)
    if sim is None and terrain is not None:
        sim = sim_of(None, terrain)
    if sim is not None and fn is None:
        fn = batch_fn(sim, duration, vary)
    # Batches padded to a multiple of PAD (repeats of the first run, dropped after): sweeps of
    # nearby sizes share one compiled program.
    padded = cells + cells[:1] * (-len(cells) % PAD)
    t0 = time.perf_counter()
    res = rollout.evaluate(params_P, scenario.stack(padded), duration, sim=sim, fn=fn,
                           vary=vary, terrain=terrain)
    wall = time.perf_counter() - t0
    n_pop = int(np.asarray(next(iter(res.values()))).shape[0])
    return [[_finish(metrics.to_json({k: np.asarray(v)[j, i] for k, v in res.items()}, None, c,
                                     duration=duration, backend="mjx",
                                     controller="descriptive", policy=policy, wall_s=wall,
                                     lists=False), terrain)
             for i, c in enumerate(cells)] for j in range(n_pop)]


_FNS: dict = {}
PAD = 16  # MJX batches are padded to a multiple of this many runs


def batch_fn(sim, duration: float, vary: bool, *, regions: bool = False) -> Callable:
    """The jitted batch rollout (:func:`mjx_walk.rollout.make_batch_rollout`) of ``sim`` for
    ``duration`` s, built once per (sim, duration, vary, regions) in this process."""
    from mjx_walk import rollout

    key = (id(sim), float(duration), bool(vary), bool(regions))
    if key not in _FNS:  # the sim is kept with its function, so its id stays its own
        _FNS[key] = (sim, rollout.make_batch_rollout(sim, float(duration), vary=vary,
                                                     regions=regions))
    return _FNS[key][1]


def run_population(params_P: dict, sweep: Sweep, *, policy: str = "", sim=None,
                   fn: Callable | None = None) -> list[list[dict]]:
    """:func:`run_cells` on every run of ``sweep``: P runs tables in run order."""
    return run_cells(params_P, sweep.scenarios(), sweep.duration, policy=policy,
                     terrain=sweep.terrain, sim=sim, fn=fn)


def heldout(n: int, seed: int, *, speeds: tuple[float, float] = (0.2, 2.0),
            slopes_deg: tuple[float, float] = (-10.0, 10.0),
            starts: tuple[str, ...] = ("rest", "walking"), first_seed: int = 10_000,
            variation: str | dict | None = None) -> list[scenario.Scenario]:
    """``n`` fresh runs between the knots: speed and slope each uniform in their range (drawn
    from ``default_rng(seed)``), starts cycled, start seeds ``first_seed + k`` (seeds a grid's
    0..N-1 never uses), and, with ``variation``, their own draw of it (:func:`draw`, same
    seed)."""
    rng = np.random.default_rng(seed)
    v = rng.uniform(*speeds, n)
    s = rng.uniform(*slopes_deg, n)
    draws = draw(variation_of(variation), n, seed + 1)
    return [scenario.make(float(v[k]), float(s[k]), None, starts[k % len(starts)],
                          first_seed + k, **draws[k]) for k in range(n)]


def _cpu_job(job) -> dict:
    """One run on the CPU runner (a pool worker; a runner per terrain is kept per process)."""
    from mjx_walk import cpu

    params, scn, duration, policy, ter, mlp, spec, solver = job
    key = (ter, spec, solver)
    runner = _RUNNERS.get(key)
    if runner is None:
        runner = _RUNNERS[key] = cpu.Runner(spec, terrain=ter, solver=solver)
    if mlp is None:
        r, _ = cpu.replay_json(runner, params, scn, duration, policy=policy)
    else:  # the file's MLP residual on top of its descriptive policy, as replay runs it
        from mjx_walk.residual import MLP, CpuAgent

        r, _ = cpu.replay_json(runner, CpuAgent(params, MLP(mlp)), scn, duration,
                               policy=policy, controller="descriptive+mlp")
    for k in ("touchdown_times_s", "footholds_x", "step_speeds"):
        r.pop(k, None)
    return _finish(r, ter)


_RUNNERS: dict = {}


def cpu_map(fn: Callable, jobs: Sequence, workers: int | None = None) -> list:
    """``[fn(job) for job in jobs]`` over a spawn process pool of ``workers`` (default: every
    core; 1 = in this process): the one pool every CPU sweep goes through. ``fn`` must be a
    module-level function (it is pickled by name)."""
    workers = workers or os.cpu_count() or 1
    if workers == 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    from multiprocessing import get_context

    with get_context("spawn").Pool(min(workers, len(jobs))) as pool:
        return pool.map(fn, jobs, chunksize=1)


def sim_of(robot=None, terrain=None, solver: tuple = ()):
    """The :class:`mjx_walk.rollout.Sim` of a robot spec (None: the shipped robot), uneven
    (a height-field floor) where ``terrain`` is not flat, with MuJoCo ``solver`` overrides,
    built once per process (so the rollouts compiled for it are reused: every uneven terrain
    shares one Sim)."""
    from mjx_walk import rollout
    from mjx_walk import terrain as T

    return rollout.shared_sim(robot, T.nonflat(terrain) is not None, tuple(solver))


def run(params: dict, sweep: Sweep, *, backend: str = "mjx", policy: str = "",
        workers: int | None = None, mlp: dict | None = None, robot=None) -> list[dict]:
    """Every run of ``sweep`` with one policy (``params``: the parameter dict; ``mlp``: the
    residual network of a ``descriptive+mlp`` policy, CPU only) on ``backend`` ``mjx`` (one
    batched call) or ``cpu`` (plain MuJoCo, :func:`cpu_map` over ``workers`` processes).
    ``robot``: a :class:`mjx_walk.model.RobotSpec` (None: the shipped robot).
    Returns the runs table: one ``grid`` JSON object per run, in run order."""
    if backend == "mjx":
        if mlp is not None:
            raise ValueError("a descriptive+mlp policy runs on the cpu backend only")
        sim = (None if robot is None and sweep.terrain is None and not sweep.solver
               else sim_of(robot, sweep.terrain, sweep.solver))
        runs = run_population({k: np.asarray(v)[None] for k, v in params.items()}, sweep,
                              policy=policy, sim=sim)[0]
    elif backend != "cpu":
        raise ValueError(f"backend must be 'mjx' or 'cpu', got {backend!r}")
    else:
        jobs = [(params, c, sweep.duration, policy, sweep.terrain, mlp, robot, sweep.solver)
                for c in sweep.scenarios()]
        runs = cpu_map(_cpu_job, jobs, workers)
    if sweep.solver:  # the runs' own record of how their physics was solved
        for r in runs:
            r["solver"] = dict(sweep.solver)
    return runs


def summarize(runs: Sequence[dict]) -> dict:
    """Counts of a runs table: ``runs``, ``accepted`` (the grid's acceptance:
    :func:`mjx_walk.metrics.accepted`), ``within_speed`` (no fall and mean speed over the last
    5 s within 10 %), ``no_fall``, and ``accepted_pct``."""
    n = len(runs)
    acc = sum(bool(metrics.acceptance(r)) for r in runs)
    within = sum((not r["fell"]) and r["speed_error"] <= metrics.SPEED_TOL for r in runs)
    alive = sum(not r["fell"] for r in runs)
    return {"runs": n, "accepted": acc, "within_speed": within, "no_fall": alive,
            "accepted_pct": 100.0 * acc / max(n, 1)}
