"""A coarse search, speed knot by speed knot, for joint PD gains that survive actuation delay
(issue 13), in plain MuJoCo.

The shipped gains sit at the edge of the 4 ms sampled loop's stability: the swing-hip and
stance-knee rate gains make those torques jump by a tenth of their limit every control period
(``torque_chatter`` 0.09-0.15), and one period of delay turns that into a limit cycle that
throws the robot over. The PD gains are per speed knot (``sched`` entries), and a grid cell at a
knot speed uses only its knot's gains, so every knot is searched on its own: each candidate
multiplies the knot's gains by the factors of one combination (``COMBOS``; the base, all
factors 1, is always a candidate, and only candidates that accept at least as many nominal runs
as the base compete, so a pick never trades nominal walking for robustness) and is scored with
the ES fitness terms (``mjx_walk.optim.fitness``, the ``robust_regions`` weights: torque chatter
counts) on the knot's slopes x (walking, rest) x (nominal, varied: mass, friction,
delay, observation noise drawn per run).

    python experiments/gain_sweep.py --base POLICY.npz --out experiments/results/gain_sweep
        [--speeds 0.2,0.6] [--duration 8] [--workers 2] [--delay-ms 4:10]

Writes ``OUT/sweep.json`` (per knot x combination: score, acceptance, chatter; the picks),
``OUT/runs.jsonl.gz`` (every run) and ``OUT/policy.npz`` (the base with the picked gains).
"""

import argparse
import gzip
import itertools
import json
import os
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from mjx_walk import params as P
from mjx_walk import policy_io, scenario
from mjx_walk.metrics import acceptance
from mjx_walk.optim import es
from mjx_walk.optim import fitness as F

SLOPES = (-10.0, 0.0, 10.0)
STARTS = ("walking", "rest")
# (entry, column) -> factors; column 0 = stiffness, 1 = damping (scalar entries: column None).
AXES = {
    ("swing_hip_pd", 1): (0.15, 0.25, 0.4),
    ("knee_pd", 1): (0.15, 0.25, 0.4),
    ("swing_hip_pd", 0): (0.7, 1.0),
    ("swing_knee_pd", 1): (0.4, 0.7),
}
# Held in every non-base combination (the probe that walked 8 ms at 0.6 m/s, 2026-12-14).
FIXED = {("ankle_pd", 1): 0.5, ("torso_pd", 1): 0.6}
COMBOS = [()] + [tuple(zip(AXES, vals, strict=True)) + tuple(FIXED.items())
                 for vals in itertools.product(*AXES.values())]


def apply(base: dict, i: int, combo: tuple) -> dict:
    """``base`` with speed knot ``i``'s gains multiplied by ``combo``'s factors (clipped to the
    entries' bounds)."""
    p = {k: np.array(v, copy=True) for k, v in base.items()}
    for (name, col), f in combo:
        lo, hi = P.SPEC[name].arrays()[1:]
        idx = (i,) if col is None else (i, col)
        p[name][idx] = np.clip(p[name][idx] * f, lo[idx], hi[idx])
    return p


def _init():
    from mjx_walk import cpu

    _job.runner = cpu.Runner()


def _job(args):
    from mjx_walk import cpu

    base, i, c, slope, start, var, duration = args
    p = apply(base, i, COMBOS[c])
    scn = scenario.make(P.SPEED_KNOTS[i], slope, None, start, 1 if var else 0, **var)
    r, _ = cpu.replay_json(_job.runner, p, scn, duration, policy="gain_sweep")
    keep = ("fell", "fall_time_s", "mean_speed", "cost_of_transport", "mean_stance_knee_deg",
            "cadence_steps_per_s", "torque_use", "torque_chatter", "speed_cmd", "slope_deg",
            "delay_ms", "mass_scale", "friction", "obs_noise")
    return dict({k: r[k] for k in keep}, i=i, combo=c, start=start, varied=bool(var),
                accepted=acceptance(r))


def summarize(runs: list[dict], knots: list[int], weights: dict, duration: float):
    """Per knot x combination: score, nominal runs accepted, varied runs accepted and standing,
    mean torque chatter of the nominal runs; and the pick of every knot."""
    table, picks = [], []
    for i in knots:
        rows = []
        for c in range(len(COMBOS)):
            rs = [r for r in runs if (r["i"], r["combo"]) == (i, c)]
            nom = [r for r in rs if not r["varied"]]
            var = [r for r in rs if r["varied"]]
            rows.append({"speed": P.SPEED_KNOTS[i], "combo_index": c,
                         "score": F.of_runs(rs, duration, weights),
                         "accepted_nominal": sum(r["accepted"] for r in nom),
                         "accepted_varied": sum(r["accepted"] for r in var),
                         "standing_varied": sum(not r["fell"] for r in var), "of": len(nom),
                         "chatter_nominal": float(np.mean([r["torque_chatter"] for r in nom]))})
        table += rows
        # Never trade nominal walking for robustness: only candidates that accept at least as
        # many nominal runs as the base compete (the base always qualifies).
        ok = [r for r in rows if r["accepted_nominal"] >= rows[0]["accepted_nominal"]]
        pick = max(ok, key=lambda r: r["score"])
        combo = [[n_, col, f] for (n_, col), f in COMBOS[pick["combo_index"]]]
        picks.append(dict(pick, combo=combo, base=rows[0]))
    return table, picks


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--out", default="experiments/results/gain_sweep")
    ap.add_argument("--speeds", default=None, help="speed knots, comma separated (default all)")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--delay-ms", default="4:10", help="LO:HI of the varied runs' delay")
    a = ap.parse_args()
    base, meta, _ = policy_io.load_policy(a.base)
    knots = (list(range(P.NV)) if a.speeds is None else
             [P.speed_index(float(v)) for v in a.speeds.split(",")])
    lo, hi = (float(x) for x in a.delay_ms.split(":"))
    # One varied model per knot x slope x start, the same for every candidate (candidates are
    # compared on the same models); seed 1 gives it initial-state noise too.
    rng = np.random.default_rng(0)
    draws = {(i, s, st): dict(mass_scale=float(rng.uniform(0.85, 1.15)),
                              friction=float(rng.uniform(0.5, 1.2)),
                              delay_ms=float(rng.uniform(lo, hi)), obs_noise=0.02)
             for i in knots for s in SLOPES for st in STARTS}
    weights = es.resolve_config("robust_regions")["weights"]
    jobs = [(base, i, c, s, st, var, a.duration) for i in knots for c in range(len(COMBOS))
            for s in SLOPES for st in STARTS for var in ({}, draws[i, s, st])]
    t0 = time.perf_counter()
    with get_context("spawn").Pool(a.workers, initializer=_init) as pool:
        runs = pool.map(_job, jobs, chunksize=4)
    wall = time.perf_counter() - t0
    table, picks = summarize(runs, knots, weights, a.duration)
    chosen = {k: v.copy() for k, v in base.items()}
    for pk in picks:
        chosen = apply(chosen, P.speed_index(pk["speed"]), COMBOS[pk["combo_index"]])
        print(pk, flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    policy_io.atomic_write_text(out / "sweep.json", json.dumps(
        {"base": a.base, "duration_s": a.duration, "delay_ms": [lo, hi], "runs": len(runs),
         "wall_s": round(wall, 1), "combos": [[[n_, col, f] for (n_, col), f in c]
                                              for c in COMBOS],
         "picks": picks, "table": table}, indent=1))
    with gzip.open(out / "runs.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in runs)
    policy_io.save_policy(out / "policy.npz", chosen, dict(
        {k: meta[k] for k in meta if k in ("optimiser", "seed", "fitness", "grid")},
        note=f"gain sweep (delay {lo}-{hi} ms) on {a.base}"))
    print(f"{len(runs)} runs, {wall:.0f} s; nominal accepted "
          f"{sum(pk['accepted_nominal'] for pk in picks)}/{sum(pk['of'] for pk in picks)} "
          f"(base {sum(pk['base']['accepted_nominal'] for pk in picks)}), varied "
          f"{sum(pk['accepted_varied'] for pk in picks)} (base "
          f"{sum(pk['base']['accepted_varied'] for pk in picks)})")


if __name__ == "__main__":
    main()
