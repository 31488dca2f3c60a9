"""CMA-ES on one (speed knot, slope knot) cell of the posture tables, or on a whole speed knot's
row (every table column and scheduled gain at that speed), in plain MuJoCo (CPU).

The ``table`` entries (torso pitch, stance knee, swing-knee touchdown and flexion, flexion time,
step angle, ankle bias) are bilinear over speed x slope knots, so one knot cell's values act
only between its neighbouring knots: tuning that cell alone leaves every other grid cell as it
is. Without ``--slope`` the whole row of the speed knot is searched (its 51 values,
:func:`mjx_walk.params.region_indices`: the tables at every slope knot and the ``sched`` gains),
which acts between the neighbouring speed knots.
Each candidate is scored on the grid runs and off-grid commands the cell touches (20 s as the
grid, or ``--duration``): accepted runs (the grid's acceptance) first, the ES fitness terms
(:func:`mjx_walk.optim.fitness.of_runs`) to break ties. The result is kept only if it accepts
more scored runs than the base without a new fall (``--no-loss``: and without losing any run the
base accepted).

    python experiments/cell_tune.py --speed 1.4 [--slope 10] \\
        --cells 1.4:10:all,1.4:5:all,1.3:7.5,1.5:7.5,1.3:2.5,1.5:2.5 \\
        [--base checkpoints/default.npz] [--popsize 8] [--generations 12] [--sigma 1.0] \\
        [--out experiments/results/cell_tune/v1.4_s10] [--workers 2] [--no-loss]

``--cells``: ``SPEED:SLOPE`` (walking start, seed 0), ``SPEED:SLOPE:both`` (rest and walking,
seed 0), ``SPEED:SLOPE:all`` (rest and walking, seeds 0-2) or ``SPEED:SLOPE:seedsN`` (rest and
walking, seeds 0..N-1; seeds past 0 start perturbed). Writes ``OUT/result.json`` (base and best
score, every generation, the best values; rewritten after every generation, ``complete``
false until the last) and, if it improved, ``OUT/policy.npz`` (the base with the tuned values).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from multiprocessing import get_context
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from mjx_walk import host, policy_io, scenario
from mjx_walk import params as P
from mjx_walk.metrics import acceptance
from mjx_walk.optim import fitness as F

STEP_FRACTION = 0.1  # one unit of the search = this fraction of an entry's bounds
# the entries over speed x slope knots: the posture tables and (controller_version 5) po_gain
TABLES = tuple(k for k in P.TUNABLE if P.SPEC[k].kind in ("table", "slope_sched"))
DURATION = 20.0  # s per scored run (the grid's); --duration for a cheaper search


def cell_index(speed: float, slope_deg: float) -> tuple[int, int]:
    return P.speed_index(speed), P.slope_index(slope_deg)


def slots(speed: float, slope_deg: float | None) -> list[tuple[str, tuple]]:
    """The searched values as (entry, index): one knot cell of every table, or (``slope_deg``
    None) the speed knot's whole row of every tunable entry."""
    if slope_deg is not None:
        return [(k, cell_index(speed, slope_deg)) for k in TABLES]
    i = P.speed_index(speed)
    lo, _ = P.bounds()
    return [(k, (i,) + rest) for k in P.TUNABLE for rest in np.ndindex(lo[k].shape[1:])]


def with_cell(base: dict, where: list[tuple[str, tuple]], z: np.ndarray) -> dict:
    """``base`` with the values at ``where`` moved by ``z`` units (clipped to bounds)."""
    lo, hi = P.bounds()
    p = {k: np.array(v, copy=True) for k, v in base.items()}
    for n, (k, ij) in enumerate(where):
        step = STEP_FRACTION * (hi[k][ij] - lo[k][ij])
        p[k][ij] = np.clip(base[k][ij] + z[n] * step, lo[k][ij], hi[k][ij])
    return p


def parse_cells(text: str) -> list:
    out = []
    for item in text.split(","):
        parts = item.split(":")
        v, s = float(parts[0]), float(parts[1])
        mode = parts[2] if len(parts) > 2 else "walking"
        n_seeds = {"walking": 1, "both": 1, "all": 3}.get(mode)
        if n_seeds is None and mode.startswith("seeds") and mode[5:].isdigit():
            n_seeds = int(mode[5:])
        if not n_seeds:
            raise SystemExit(f"--cells: unknown mode {mode!r} (walking, both, all or seedsN)")
        for start in (("walking",) if mode == "walking" else ("rest", "walking")):
            for seed in range(n_seeds):
                out.append((v, s, start, seed))
    return out


def _init():
    from mjx_walk import cpu

    _job.runner = cpu.Runner()


def _job(args):
    from mjx_walk import cpu

    p, (v, s, start, seed), duration = args
    r, _ = cpu.replay_json(_job.runner, p, scenario.make(v, s, None, start, seed), duration,
                           policy="cell_tune")
    keep = ("fell", "fall_time_s", "mean_speed", "cost_of_transport", "mean_stance_knee_deg",
            "cadence_steps_per_s", "torque_use", "torque_chatter", "speed_cmd")
    return dict({k: r[k] for k in keep}, accepted=bool(acceptance(r)))


def score(pool, p: dict, cells: list, duration: float = DURATION) -> dict:
    runs = pool.map(_job, [(p, c, duration) for c in cells])
    return {"accepted": sum(r["accepted"] for r in runs), "falls": sum(r["fell"] for r in runs),
            "fitness": F.of_runs(runs, duration), "runs": runs}


def keeps(base: dict, cand: dict) -> bool:
    """Every scored run the base accepted, the candidate accepts too."""
    return all(c["accepted"] or not b["accepted"]
               for b, c in zip(base["runs"], cand["runs"], strict=True))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default="checkpoints/default.npz")
    ap.add_argument("--speed", type=float, required=True)
    ap.add_argument("--slope", type=float, default=None,
                    help="slope knot (deg) of the cell; omitted: the speed knot's whole row")
    ap.add_argument("--cells", required=True)
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--generations", type=int, default=12)
    ap.add_argument("--sigma", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=DURATION, help="s per scored run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--no-loss", action="store_true",
                    help="a candidate that loses a scored run the base accepted is never kept")
    a = ap.parse_args()
    from evosax.algorithms import CMA_ES

    base, meta, ctrl = policy_io.load_policy(a.base)
    where = slots(a.speed, a.slope)
    dim = len(where)
    cells = parse_cells(a.cells)
    es = CMA_ES(population_size=a.popsize, solution=jnp.zeros(dim))
    hp = es.default_params.replace(std_init=a.sigma)
    key = jax.random.PRNGKey(a.seed)
    state = es.init(key, jnp.zeros(dim), hp)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    gens = []
    names = [f"{k}{list(ij)}" for k, ij in where]

    def save(b: dict, best: dict, done: bool) -> bool:
        """Write ``result.json`` (and ``policy.npz`` if improved) now: after every generation, so
        a stopped search keeps its best so far (``complete`` false)."""
        improved = best["accepted"] > b["accepted"] and best["falls"] <= b["falls"]
        tuned = with_cell(base, where, best["z"])
        res = {"base": a.base, "cell": {"speed": a.speed, "slope_deg": a.slope},
               "entries": names, "scored": [list(c) for c in cells],
               "machine": host.cpu_description(), "popsize": a.popsize,
               "duration_s": a.duration, "no_loss": a.no_loss, "complete": done,
               "wall_s": round(time.perf_counter() - t0, 1),
               "base_score": {k: b[k] for k in ("accepted", "falls", "fitness")},
               "best_score": {k: best[k] for k in ("accepted", "falls", "fitness")},
               "improved": improved, "generations": gens,
               "base_values": {n: float(base[k][ij])
                               for n, (k, ij) in zip(names, where, strict=True)},
               "best_values": {n: float(tuned[k][ij])
                               for n, (k, ij) in zip(names, where, strict=True)},
               "best_runs": best["runs"]}
        policy_io.atomic_write_text(out / "result.json", json.dumps(res, indent=1))
        if improved:
            policy_io.save_policy(out / "policy.npz", tuned, dict(
                meta, note=f"{meta.get('note', '')}; cell_tune {a.speed} m/s "
                     + (f"{a.slope:+g} deg" if a.slope is not None else "row")),
                controller=ctrl)
        return improved

    with get_context("spawn").Pool(a.workers, initializer=_init) as pool:
        b = score(pool, base, cells, a.duration)
        best = dict(b, z=np.zeros(dim))
        print(f"base: {b['accepted']}/{len(cells)} accepted, {b['falls']} falls, fitness "
              f"{b['fitness']:.3f}", flush=True)
        for g in range(a.generations):
            key, k_ask, k_tell = jax.random.split(key, 3)
            z, state = es.ask(k_ask, state, hp)
            zs = np.asarray(z, dtype=np.float64)
            res = [score(pool, with_cell(base, where, zi), cells, a.duration) for zi in zs]
            f = np.array([r["accepted"] + 0.2 * r["fitness"] for r in res])
            state, _ = es.tell(k_tell, z, -jnp.asarray(f), state, hp)  # evosax minimises
            n = int(np.argmax(f))
            allowed = [i for i, r in enumerate(res) if not a.no_loss or keeps(b, r)]
            m = max(allowed, key=lambda i: f[i], default=None)
            if m is not None and f[m] > best["accepted"] + 0.2 * best["fitness"]:
                best = dict(res[m], z=zs[m])
            gens.append({"generation": g, "best_accepted": res[n]["accepted"],
                         "best_falls": res[n]["falls"], "best_fitness": res[n]["fitness"],
                         "wall_s": round(time.perf_counter() - t0, 1)})
            save(b, best, done=False)
            print(f"gen {g}: best {res[n]['accepted']}/{len(cells)} accepted, "
                  f"{res[n]['falls']} falls; so far {best['accepted']} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    improved = save(b, best, done=True)
    print(f"{'improved' if improved else 'not improved'}: {b['accepted']} -> "
          f"{best['accepted']}/{len(cells)} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
