"""The ES problem: candidates in a normalised space -> fitness, with one batched MJX call.

Shared by the ES loop (:mod:`mjx_walk.optim.es`) and the gradient refinement
(:mod:`mjx_walk.optim.grad`), so neither imports the other.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from mjx_walk import model as robot
from mjx_walk import params as P
from mjx_walk import policy_io, rollout, scenario, variation
from mjx_walk import terrain as T
from mjx_walk.optim import fitness as F


def grid_of(cfg: dict) -> scenario.Grid:
    return scenario.Grid(speeds=tuple(cfg["speeds"]), slopes_deg=tuple(cfg["slopes_deg"]),
                         seeds=int(cfg["seeds"]), push_force=tuple(cfg["push_force"]),
                         push_start=float(cfg["push_start"]),
                         push_duration=float(cfg["push_duration"]),
                         start=tuple(np.atleast_1d(cfg["start"]).tolist()))


def midpoint_speeds(v: float) -> tuple[float, float]:
    """The two speeds halfway to the neighbouring speed knots of knot speed ``v`` (mirrored at
    the ends of the knot range: 0.2 m/s -> (0.3, 0.3))."""
    knots = np.asarray(P.SPEED_KNOTS)
    i = int(np.argmin(np.abs(knots - v)))
    lo = 0.5 * (knots[i] + knots[i - 1]) if i > 0 else 0.5 * (knots[i] + knots[i + 1])
    hi = 0.5 * (knots[i] + knots[i + 1]) if i + 1 < knots.size else lo
    return round(float(lo), 6), round(float(hi), 6)


KNOT_CELLS = 3  # scenario cells per knot region (a knot's cells cycled to this many)


def knot_scenarios(cfg: dict) -> scenario.Scenario:
    """The scenario batch of ``regions: "knot"``, region-major: for each knot, the grid cells it
    moves (:func:`mjx_walk.params.knot_cells_deg`, cycled to :data:`KNOT_CELLS`, so an end
    knot's own cell counts twice and its midpoint once) x ``seeds`` runs, every run its own
    start seed (``first_seed`` on, so the runs differ from a grid's seeds 0..N-1) and, with a
    ``variation`` entry, its own draw of it (from ``first_seed``: another ``first_seed``,
    other draws)."""
    n, first = int(cfg["seeds"]), int(cfg.get("first_seed", 0))
    g = grid_of(cfg)
    cells = [(P.SPEED_KNOTS[i], P.knot_cells_deg(j)) for i, j in knot_regions(cfg)]
    scn = scenario.stack([g.run(v, sl[c % len(sl)], k, seed=first + c * n + k)
                          for v, sl in cells for c in range(KNOT_CELLS) for k in range(n)])
    spec = cfg.get("variation")
    if spec:
        spec = variation.validate_sample_spec(spec, n)
        if sorted(spec["seeds"]) != list(range(n)):
            raise ValueError("regions 'knot': the variation must vary every seed")
        scn = variation.sample(scn, dict(spec, seeds=np.unique(scn.seed).tolist()),
                               rng_seed=first)
    return scn


def scenarios_of(cfg: dict) -> scenario.Scenario:
    """The config's scenario batch (cell-major, :meth:`mjx_walk.scenario.Grid.scenarios`), with
    the model and sensing variations of its ``variation`` entry drawn in (if any).

    ``midpoints: N`` (> 0, ``regions: "speed"`` only) adds to each speed's block the speeds
    halfway to its neighbouring knots (:func:`midpoint_speeds`) at every slope with the first N
    seeds: there the region's candidate knot is blended with its neighbour's base values, so the
    fitness asks for a policy that stays good between the grid points (issue 10)."""
    if cfg.get("regions") == "knot":
        return knot_scenarios(cfg)
    g = grid_of(cfg)
    n_mid = int(cfg.get("midpoints") or 0)
    if n_mid and cfg.get("regions", "none") == "speed":
        blocks = []
        for v in g.speeds:
            mids = midpoint_speeds(v)
            blocks.append(dataclasses.replace(g, speeds=(v,)).scenarios())
            blocks.append(dataclasses.replace(g, speeds=mids, seeds=n_mid).scenarios())
        scn = scenario.Scenario(*[np.concatenate([np.asarray(getattr(b, f)) for b in blocks])
                                  for f in scenario.Scenario._fields])
    else:
        scn = g.scenarios()
    spec = cfg.get("variation")
    if spec:
        spec = variation.validate_sample_spec(spec, int(cfg["seeds"]))
        scn = variation.sample(scn, spec)
    return scn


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
    (each must be a knot of :data:`mjx_walk.params.SPEED_KNOTS`); ``"none"`` (and ``"knot"``,
    see :func:`knot_regions`) none."""
    if cfg.get("regions", "none") != "speed":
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


def knot_regions(cfg: dict) -> list[tuple[int, int]]:
    """(speed knot, slope knot) of each region of ``regions: "knot"``, from ``knots``
    (``[[speed m/s, slope deg], ...]`` on the knots of :mod:`mjx_walk.params`): region r
    searches the numbers at its knot (:func:`mjx_walk.params.knot_indices`) on the grid cells
    that knot moves. Two knots at one speed must not share a cell (their bests then combine
    exactly, as the speed regions' do). Empty for the other region kinds."""
    if cfg.get("regions", "none") != "knot":
        return []
    out = []
    for item in cfg.get("knots") or []:
        try:
            v, s = (float(x) for x in item)
            out.append((P.speed_index(v), P.slope_index(s)))
        except (TypeError, ValueError):
            raise ValueError(f"regions 'knot': {item!r} is not [speed, slope_deg] on the knots "
                             f"{P.SPEED_KNOTS} x {P.SLOPE_KNOTS_DEG}") from None
    if not out:
        raise ValueError("regions 'knot' needs knots: [[speed, slope_deg], ...]")
    cells = [(i, c) for i, j in out for c in P.knot_cells_deg(j)]
    if len(set(cells)) != len(cells):
        raise ValueError("regions 'knot': two knots at one speed share a grid cell")
    return out


def region_labels(cfg: dict) -> list[str]:
    """One label per region for metrics columns: ``v<speed>`` (speed regions), ``k<speed>_<slope
    deg>`` (knot regions); empty with one region."""
    if cfg.get("regions") == "knot":
        return [f"k{P.SPEED_KNOTS[i]:g}_{P.SLOPE_KNOTS_DEG[j]:+g}" for i, j in knot_regions(cfg)]
    return [f"v{v:g}" for v in cfg["speeds"]] if region_knots(cfg) else []


class Problem:
    """Maps normalised vectors z (R, P, D) to fitness (R, P) with one batched MJX call.

    R regions, each with its own ES: region r searches the D parameters ``idx[r]`` (indices into
    the flat tunable vector) on its own scenarios. ``regions: "none"``: R = 1, every tunable
    parameter, every cell. ``regions: "speed"``: one region per grid speed, searching the
    parameters of that speed knot (:func:`mjx_walk.params.region_indices`) on that speed's
    slopes x seeds; on a grid speed only its knot acts, so the regions' bests combine exactly.
    ``regions: "knot"``: one region per speed x slope knot (:func:`knot_regions`), searching
    that knot's numbers on the cells it moves (:func:`knot_scenarios`).
    The search space is normalised: ``x = clip(x0 + z * scale, low, high)``.
    ``terrain`` (a ``--terrain`` spec): every scenario on its own ground of it, drawn from its
    start seed (:func:`mjx_walk.terrain.profiles`), in the same batched call. ``solver`` (a
    ``--solver`` text): the physics solved with those MuJoCo settings.
    """

    def __init__(self, cfg: dict, base: dict | None = None, sim: rollout.Sim | None = None):
        self.cfg = cfg
        self.names = tuple(cfg["tune"])
        self.base = base if base is not None else default_base()
        self.lo, self.hi = P.flat_bounds(self.names)
        self.x0 = np.clip(P.flatten(self.base, self.names), self.lo, self.hi)
        self.scale = P.flat_scale(self.names)
        knots = region_knots(cfg)
        if cfg.get("regions") == "knot":
            self.idx = np.stack([P.knot_indices(i, j, self.names) for i, j in knot_regions(cfg)])
            if self.idx.shape[1] == 0:
                raise ValueError("regions 'knot': tune names no table or slope_sched entry")
        elif knots:
            self.idx = np.stack([P.region_indices(k, self.names) for k in knots])
        else:
            self.idx = np.arange(self.x0.size)[None, :]
        self.n_regions, self.dim = self.idx.shape
        self.terrain = T.nonflat(T.parse(cfg["terrain"])) if cfg.get("terrain") else None
        # the given Sim, unless the config asks for a floor or a solver it lacks
        spec, uneven, solver = ((sim.spec, sim.uneven, sim.solver) if sim is not None
                                else (None, False, ()))
        uneven = uneven or self.terrain is not None
        if "solver" in cfg:
            solver = robot.parse_solver(cfg["solver"])
        if sim is None or (sim.uneven, sim.solver) != (uneven, solver):
            sim = rollout.shared_sim(spec, uneven, solver)
        self.sim = sim
        self.duration = float(cfg["duration"])
        self.scn = scenarios_of(cfg)
        self.vary = bool(cfg.get("variation"))
        n = int(np.asarray(self.scn.speed).shape[0])
        self.n_env = n
        per = n // self.n_regions  # scenarios are speed-major: region r is a contiguous block
        q, v = self.sim.initial_states(self.scn)
        shape = (self.n_regions, per)
        scn_j = scenario.Scenario(*[jnp.asarray(np.asarray(x).reshape(shape)) for x in self.scn])
        ground = ((jnp.asarray(T.profiles(self.terrain, self.scn.seed).reshape(shape + (-1,)),
                               jnp.float32),) if self.sim.uneven else ())
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        # Everything the program reads but z, as its arguments (not constants baked into it):
        # problems of one shape share one compiled program, in this process (the_program) and
        # through the persistent compilation cache in the next. ``ground``: ``()`` on the flat
        # floor, else ``(profiles (R, S', NCOL),)``.
        self.data = {"scn": scn_j, "ground": ground, "q": f32(q.reshape(shape + (-1,))),
                     "v": f32(v.reshape(shape + (-1,))),
                     "base": {k: f32(v) for k, v in self.base.items()},
                     "x0": f32(self.x0), "scale": f32(self.scale), "lo": f32(self.lo),
                     "hi": f32(self.hi), "idx": jnp.asarray(self.idx)}
        self.weights = dict(cfg["weights"])
        self._key = (self.sim, self.duration, self.vary, self.names,
                     tuple(sorted(self.weights.items())))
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
        return _params_of(self.names, z, self.data)

    def sharded_evaluate(self, sharding=None):
        """``jit(evaluate)``, with the population axis of z split over ``sharding``'s devices
        (P must be a multiple of the device count). Results equal one device's up to float
        reassociation: candidates are independent, so nothing is reduced across devices. The
        scenarios, their grounds (uneven terrain) and the base policy are arguments of the
        program, not constants baked into it."""
        f = the_program(*self._key, sharding)
        return lambda z: f(z, self.data)

    def evaluate(self, z):
        """(fitness (R, P), per-term means dict of (R, P)) for z of shape (R, P, D), on device."""
        return program(*self._key)(z, self.data)


def _params_of(names: tuple, z, d: dict) -> dict:
    """:meth:`Problem.params_of` on the problem's data ``d``."""
    x0, sc, lo, hi = d["x0"], d["scale"], d["lo"], d["hi"]

    def one_region(zr, ir):  # (P, D), (D,) -> (P, Dfull)
        vals = jnp.clip(x0[ir] + zr * sc[ir], lo[ir], hi[ir])
        return jnp.broadcast_to(x0, (zr.shape[0], x0.size)).at[:, ir].set(vals)

    x = jax.vmap(one_region)(z, d["idx"])
    out = P.unflatten(jnp, x, d["base"], names)
    lead = z.shape[:-1]
    return {k: (v if k in names else jnp.broadcast_to(v, lead + np.shape(v)))
            for k, v in out.items()}


@functools.lru_cache(maxsize=32)
def program(sim: rollout.Sim, duration: float, vary: bool, names: tuple, weights: tuple):
    """``f(z, data) -> (fitness (R, P), per-term means)`` (not jitted) of every problem with
    this Sim, episode length, variation switch, tuned names and fitness weights on ``data``,
    :attr:`Problem.data`."""
    roll = rollout.make_batch_rollout(sim, duration, regions=True, jit=False, vary=vary)
    w = dict(weights)

    def f(z, data):
        scn = data["scn"]
        summary = roll(_params_of(names, z, data), scn, data["q"], data["v"], *data["ground"])
        t = F.terms(summary, scn.speed[:, None, :], duration)
        return F.aggregate(t, w, axis=-1)

    return f


@functools.lru_cache(maxsize=32)
def the_program(sim, duration, vary, names, weights, sharding=None):
    """:func:`program` jitted, once per process (``sharding``: z's population axis split over
    its devices, every other argument replicated)."""
    f = program(sim, duration, vary, names, weights)
    if sharding is None:
        # Every input on the default device, said explicitly: a resumed run's z is committed
        # (asked from a restored state) where a fresh run's is not, and the two argument
        # mappings lowered to two programs (a second 30 s CPU compile, a persistent-cache miss).
        dev = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        return jax.jit(f, in_shardings=(dev, dev), out_shardings=dev)
    from jax.sharding import NamedSharding, PartitionSpec

    out = NamedSharding(sharding.mesh, PartitionSpec(None, "pop"))
    rep = NamedSharding(sharding.mesh, PartitionSpec())
    return jax.jit(f, in_shardings=(sharding, rep), out_shardings=(out, out))


def default_base() -> dict:
    """Where a search starts unless told otherwise: the shipped policy (hand-set defaults if it
    is missing)."""
    if policy_io.SHIPPED.exists():
        return policy_io.load_policy(policy_io.SHIPPED)[0]
    return P.default_params()
