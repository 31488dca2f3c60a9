"""CMA-ES knot by knot in plain MuJoCo, under issue 13's combined variation (a CPU stand-in for
the GPU's regional ES where single knots fail).

``seed_sweep.py`` tries a few discrete nudges of three table entries at a knot; this searches,
like ``cell_tune.py`` (whose slots and moves it uses, the speed trim's three numbers apart), every
posture-table and ``slope_sched`` entry at one speed x slope knot at once (torso lean,
stance knee, swing-knee touchdown and flexion angles, flexion time, step angle, ankle bias,
push-off gain and phase, the speed trim: 12 numbers) with evosax's CMA-ES. A knot moves the grid
cell on it and, at half weight, the cells halfway to the neighbouring slope knots, so a candidate
is scored (``mjx_walk.optim.fitness.of_runs``) on the knot's cell and those midpoints, each on
``--draws`` walking starts under the combined variation (mass x U(0.85, 1.15), friction
U(0.5, 1.2), 8 ms delay, observation noise 0.02; one draw per cell and start seed, the same for
every candidate; ``--friction LO:HI`` draws the scoring runs' friction from U(LO, HI) instead, a
stress test for a knot that slips; ``--mass-scale LO:HI`` likewise their mass scale). The best
candidate is kept only if it also scores at least the base on ``--draws`` held-out draws (other
start seeds, the combined variation's friction and mass), so
a pick is not a fit to its own draws. With ``--row-check D,...`` it must then also beat the
base on its whole speed row (``mjx-walk grid --speeds V --seeds 10 --draw-seed D``, the check
that decided every adoption since round 7, before done by hand).

    python experiments/knot_es.py --base POLICY.npz --out DIR --knots 1.2:10,1.6:10
        [--generations 16] [--popsize 10] [--draws 3] [--first-draw 0] [--sigma 1.0]
        [--duration 8] [--friction LO:HI] [--mass-scale LO:HI] [--row-check 1,2]

Writes ``OUT/knot_es.json`` (per knot: fitness by generation, the pick, its held-out check) and
``OUT/policy.npz`` (the base with the kept picks).
"""

import argparse
import json
import os
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from cell_tune import with_cell  # experiments/cell_tune.py: its moves (0.1 of the bounds)
from robustness import ALL_FOUR, VARIATIONS  # the report's flags of the combined variation
from seed_sweep import latency_variation, parse_knots

from mjx_walk import params as P
from mjx_walk import policy_io, scenario
from mjx_walk.metrics import acceptance
from mjx_walk.optim import fitness as F


def knot_slots(speed: float, slope_deg: float) -> list[tuple[str, tuple]]:
    """The knot's numbers as (entry, index) slots (:func:`mjx_walk.params.knot_mask`: every
    posture-table and ``slope_sched`` number at that speed x slope knot, the speed trim's three
    apart), the order of :func:`mjx_walk.params.knot_indices`."""
    i, j = P.speed_index(speed), P.slope_index(slope_deg)
    return [(k, tuple(int(x) for x in ix)) for k in P.TUNABLE
            for ix in np.argwhere(P.knot_mask(k, i, j))]


def _job(args):
    from mjx_walk import cpu

    p, speed, slope, seed, duration, friction, mass = args
    draw = int(1000 * speed + 10 * (slope + 20)) * 100 + seed
    scn = scenario.make(speed, slope, None, "walking", seed,
                        **latency_variation(draw, friction, mass))
    r, _ = cpu.replay_json(_job.runner, p, scn, duration, policy="knot_es")
    return dict({k: r[k] for k in F.RUN_KEYS}, fell=r["fell"], speed_cmd=r["speed_cmd"],
                slope_deg=r["slope_deg"], accepted=acceptance(r))


def _init():
    from mjx_walk import cpu

    _job.runner = cpu.Runner()


def evaluate(pool, ps: list[dict], speed: float, slopes: list[float], seeds, duration,
             friction=None, mass=None):
    """Fitness and accepted count of each policy in ``ps`` over ``slopes`` x ``seeds``
    (``friction``, ``mass``: None for the combined variation's, or (lo, hi) for U(lo, hi))."""
    jobs = [(p, speed, s, sd, duration, friction, mass) for p in ps for s in slopes
            for sd in seeds]
    runs = pool.map(_job, jobs, chunksize=2)
    n = len(slopes) * len(seeds)
    out = []
    for c in range(len(ps)):
        rs = runs[c * n:(c + 1) * n]
        out.append((F.of_runs(rs, duration), sum(r["accepted"] for r in rs)))
    return out


def row_accepted(policy: Path, speed: float, draws: list[int], duration: float, workers: int,
                 prefix: Path) -> int:
    """Accepted runs of ``policy`` on its speed row, the way a pick is validated by hand:
    ``mjx-walk grid --speeds SPEED --seeds 10 --draw-seed D`` under all four, walking start, for
    each draw seed D (50 runs each; JSON at ``PREFIX_drawD.json``)."""
    from mjx_walk import cli

    total = 0
    for d in draws:
        f = Path(f"{prefix}_draw{d}.json")
        rc = cli.main(["grid", "--backend", "cpu", "--policy", str(policy), "--start",
                       "walking", "--duration", str(duration), *VARIATIONS[ALL_FOUR],
                       "--seeds", "10", "--draw-seed", str(d), "--speeds", str(speed),
                       "--workers", str(workers), "--json", str(f)])
        if rc != 0:
            raise SystemExit(f"row check: grid exited {rc}")
        total += sum(bool(r["accepted"]) for r in json.loads(f.read_text()))
    return total


def _range(ap, flag: str, text, lo: float, hi: float):
    """``LO:HI`` of a stress-test flag as (lo, hi) within [lo, hi], None if not given."""
    if text is None:
        return None
    try:
        r = tuple(float(x) for x in text.split(":"))
    except ValueError:
        r = ()
    if len(r) != 2 or not lo <= r[0] <= r[1] <= hi:
        ap.error(f"{flag} LO:HI needs {lo:g} <= LO <= HI <= {hi:g}")
    return r


def main() -> None:
    import jax
    import jax.numpy as jnp
    from evosax.algorithms import CMA_ES

    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--knots", required=True, help="SPEED:SLOPE_DEG[,...] on the table knots")
    ap.add_argument("--generations", type=int, default=16)
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--draws", type=int, default=3)
    ap.add_argument("--sigma", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--first-draw", type=int, default=0,
                    help="start seeds first..first+draws-1 score, the next draws hold out")
    ap.add_argument("--friction", default=None, metavar="LO:HI",
                    help="the scoring draws' friction U(LO, HI) instead of U(0.5, 1.2) (a stress "
                         "test, e.g. 0.5:0.7 on a downhill knot); the held-out check keeps the "
                         "combined variation's, so a pick must not lose the usual draws")
    ap.add_argument("--mass-scale", dest="mass", default=None, metavar="LO:HI",
                    help="the scoring draws' mass scale U(LO, HI) instead of U(0.85, 1.15) (a "
                         "stress test, e.g. 1.0:1.15 where heavy draws miss)")
    ap.add_argument("--row-check", default=None, metavar="D[,D...]",
                    help="a pick that passes the held-out check is kept only if it also has more "
                         "accepted runs than the base on its speed row (10 start seeds per cell, "
                         "these grid draw seeds; JSON in OUT/row_check/)")
    a = ap.parse_args()
    try:
        row_draws = [] if a.row_check is None else [int(x) for x in a.row_check.split(",")]
    except ValueError:
        ap.error("--row-check takes draw seeds, e.g. 1,2")
    fr, ms = (_range(ap, flag, text, lo, hi) for flag, text, lo, hi in (
        ("--friction", a.friction, 0.1, 2.0), ("--mass-scale", a.mass, 0.5, 2.0)))
    base, meta, _ = policy_io.load_policy(a.base)
    knots = parse_knots(a.knots)
    fit_seeds = list(range(a.first_draw, a.first_draw + a.draws))
    held_seeds = list(range(a.first_draw + a.draws, a.first_draw + 2 * a.draws))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    chosen = {k: v.copy() for k, v in base.items()}
    report = {"base": a.base, "args": vars(a), "knots": []}
    t0 = time.perf_counter()
    with get_context("spawn").Pool(a.workers, initializer=_init) as pool:
        for i, j in knots:
            speed, slopes = P.SPEED_KNOTS[i], P.knot_cells_deg(j)
            where = knot_slots(speed, P.SLOPE_KNOTS_DEG[j])
            dim = len(where)
            es = CMA_ES(population_size=a.popsize, solution=jnp.zeros(dim))
            hp = es.default_params.replace(std_init=a.sigma)
            key = jax.random.PRNGKey(a.seed + 7 * i + j)
            state = es.init(key, jnp.zeros(dim), hp)
            (f0, n0), = evaluate(pool, [chosen], speed, slopes, fit_seeds, a.duration, fr, ms)
            best = (f0, n0, np.zeros(dim))
            gens = []
            for g in range(a.generations):
                k_ask, k_tell = jax.random.split(jax.random.fold_in(key, g))
                z, state = es.ask(k_ask, state, hp)
                zs = np.asarray(z, dtype=np.float64)
                res = evaluate(pool, [with_cell(chosen, where, x) for x in zs], speed, slopes,
                               fit_seeds, a.duration, fr, ms)
                fit = np.array([r[0] for r in res])
                state, _ = es.tell(k_tell, z, jnp.asarray(-fit), state, hp)  # minimises
                c = int(np.argmax(fit))
                if fit[c] > best[0]:
                    best = (float(fit[c]), res[c][1], zs[c])
                gens.append({"best": float(fit.max()), "mean": float(fit.mean()),
                             "accepted_best": res[c][1]})
                print(f"{speed} {P.SLOPE_KNOTS_DEG[j]:+.0f} gen {g}: best {fit.max():.3f} "
                      f"(accepted {res[c][1]}/{len(slopes) * a.draws}), so far {best[0]:.3f}; "
                      f"base {f0:.3f} ({n0}); {time.perf_counter() - t0:.0f} s", flush=True)
            pick = with_cell(chosen, where, best[2])
            (hb, hnb), (hp_, hnp) = evaluate(pool, [chosen, pick], speed, slopes, held_seeds,
                                             a.duration)
            keep = bool(best[0] > f0 and hp_ >= hb)
            row = None
            if keep and row_draws:
                rdir = out / "row_check"
                rdir.mkdir(exist_ok=True)
                tag = f"{speed:g}_{P.SLOPE_KNOTS_DEG[j]:+g}"
                row = {}
                for name, pol in (("base", chosen), ("pick", pick)):
                    f = rdir / f"{tag}_{name}.npz"
                    policy_io.save_policy(f, pol, {"note": f"knot_es row check, {name}"})
                    row[name] = row_accepted(f, speed, row_draws, a.duration, a.workers,
                                             rdir / f"row{tag}_{name}")
                keep = row["pick"] > row["base"]
                print(f"{speed} {P.SLOPE_KNOTS_DEG[j]:+.0f}: row check, accepted "
                      f"{row['base']} -> {row['pick']} of {50 * len(row_draws)}", flush=True)
            if keep:
                chosen = pick
            report["knots"].append({
                "speed": speed, "slope_deg": P.SLOPE_KNOTS_DEG[j], "cells_deg": slopes,
                "base": {"fitness": f0, "accepted": n0, "held_fitness": hb, "held_accepted": hnb},
                "pick": {"fitness": best[0], "accepted": best[1], "held_fitness": hp_,
                         "held_accepted": hnp,
                         "values": {f"{k}{list(ij)}": float(pick[k][ij]) for k, ij in where}},
                "row_check": row, "kept": keep, "of": len(slopes) * a.draws,
                "generations": gens})
            print(f"{speed} {P.SLOPE_KNOTS_DEG[j]:+.0f}: base {f0:.3f} ({n0}) held {hb:.3f} "
                  f"({hnb}); pick {best[0]:.3f} ({best[1]}) held {hp_:.3f} ({hnp}); "
                  f"{'kept' if keep else 'not kept'}", flush=True)
            report["wall_s"] = round(time.perf_counter() - t0, 1)
            policy_io.atomic_write_text(out / "knot_es.json", json.dumps(report, indent=1))
            policy_io.save_policy(out / "policy.npz", chosen, dict(
                {k: meta[k] for k in meta if k in ("optimiser", "seed", "fitness", "grid")},
                note=f"knot_es (CMA-ES per knot, combined variation) on {a.base}"))


if __name__ == "__main__":
    main()
