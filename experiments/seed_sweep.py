"""A coarse search, knot by knot, that seeds the regional ES with human-like gaits (issue 10).

ES from the previous shipped policy stayed in a bent-knee basin at high speed: it lands with the
swing knee flexed 50 deg and the stance knee, torque-limited under load, never straightens. For
every speed knot x slope knot of the posture tables (the knots are grid cells, so each choice is
independent of the others) this tries step angle x swing-knee touchdown angle with a straight
stance-knee target, from a walking and a rest start, in plain MuJoCo (one process per core), and
keeps the combination with the best ES fitness (``mjx_walk.optim.fitness``, default weights).

    python experiments/seed_sweep.py --base POLICY.npz --out experiments/results/seed_sweep
        [--stage 1|2|3|4|5|6|7] [--only-failing PREVIOUS/sweep.json] [--knots 1.6:-10,...]
        [--duration 8] [--workers 2] [--vary latency]

Writes ``OUT/sweep.json`` (every run) and ``OUT/policy.npz`` (the base with the chosen values).
"""

import argparse
import itertools
import json
import os
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from mjx_walk import params as P
from mjx_walk import policy_io, scenario
from mjx_walk.metrics import acceptance
from mjx_walk.optim import fitness as F

# Each stage: table entry -> ("set", values) or ("add", offsets to the base value).
STAGES = {
    # 1: gait shape: step angle x swing-knee touchdown angle, straight stance knee
    1: {"step_angle": ("set", (0.1, 0.15, 0.2, 0.25, 0.3, 0.35)),
        "sw_knee": ("set", (0.15, 0.35, 0.55)), "st_knee": ("set", (0.05,))},
    # 2: where stage 1 left knots unaccepted: torso lean x ankle bias x step angle nudges
    2: {"torso": ("add", (-0.1, 0.0, 0.1, 0.2)), "vel_bias": ("add", (-10.0, 0.0, 10.0)),
        "step_angle": ("add", (-0.05, 0.0, 0.05))},
    # 3 (for --vary latency): torso lean x step angle x stance knee nudges
    3: {"torso": ("add", (-0.1, 0.0, 0.1)), "step_angle": ("add", (-0.05, 0.0, 0.05)),
        "st_knee": ("add", (0.0, 0.05))},
    # 4 (for --vary latency, uphill knots): a smaller torso lean x ankle bias x step angle
    4: {"torso": ("add", (-0.3, -0.2, -0.1, 0.0)), "vel_bias": ("add", (-10.0, 0.0, 10.0)),
        "step_angle": ("add", (-0.05, 0.0, 0.05))},
    # 5 (for --vary latency, uphill knots that walk slow): the speed trim ([gain, max, error
    # clip]; the first is off) x push-off gain x step angle nudges
    5: {"speed_trim": ("set", ((0.0, 0.4, 0.1), (0.2, 0.6, 0.2), (0.4, 0.6, 0.3))),
        "po_gain": ("add", (0.0, 1.5)), "step_angle": ("add", (0.0, 0.05))},
    # 6 (for --vary latency, knots off speed or crouched): stance knee x ankle bias x step angle
    6: {"st_knee": ("add", (-0.05, 0.0, 0.05)), "vel_bias": ("add", (-10.0, 0.0, 10.0)),
        "step_angle": ("add", (-0.05, 0.0, 0.05))},
    # 7 (for --vary latency, knots crouched or slow uphill: the soft knee loop of a latency
    # policy straightens a knee that lands flexed slowly): swing-knee touchdown angle x step
    # angle x torso lean
    7: {"sw_knee": ("add", (-0.3, -0.15, 0.0)), "step_angle": ("add", (-0.05, 0.0, 0.05)),
        "torso": ("add", (-0.1, 0.0, 0.1))},
}
STARTS = (("walking", 0), ("rest", 1))
# --vary latency: issue 13's combined variation (8 ms delay, observation noise 0.02, mass
# x U(0.85, 1.15) and friction U(0.5, 1.2) drawn per knot and run), three walking starts
VARY_STARTS = (("walking", 0), ("walking", 1), ("walking", 2))


def latency_variation(draw: int, friction: tuple[float, float] | None = None,
                      mass: tuple[float, float] | None = None) -> dict:
    """``scenario.make`` keywords of issue 13's combined variation for the numpy seed ``draw``:
    mass x U(0.85, 1.15), friction U(0.5, 1.2) (or U(lo, hi) for ``friction`` / ``mass`` =
    (lo, hi), from the same draw), 8 ms delay, observation noise 0.02."""
    u = np.random.default_rng(draw).uniform(size=2)
    fr = 0.5 + 0.7 * u[1] if friction is None else friction[0] + (friction[1] - friction[0]) * u[1]
    ms = 0.85 + 0.3 * u[0] if mass is None else mass[0] + (mass[1] - mass[0]) * u[0]
    return dict(mass_scale=ms, friction=fr, delay_ms=8.0, obs_noise=0.02)


def _job(args):
    from mjx_walk import cpu

    base, i, j, combo, start, seed, duration, vary = args
    p = _apply(base, i, j, combo)
    v, s = P.SPEED_KNOTS[i], P.SLOPE_KNOTS_DEG[j]
    kw = {}
    if vary == "latency":  # the same draw for every candidate of a knot and run
        kw = latency_variation(1000 * i + 10 * j + seed)
    r, _ = cpu.replay_json(_job.runner, p, scenario.make(v, s, None, start, seed, **kw),
                           duration, policy="sweep")
    keep = ("fell", "fall_time_s", "mean_speed", "cost_of_transport", "mean_stance_knee_deg",
            "cadence_steps_per_s", "mean_step_length_m", "torque_use", "torque_chatter",
            "speed_cmd", "slope_deg")
    return dict({k: r[k] for k in keep}, i=i, j=j, combo=combo, start=start, seed=seed,
                accepted=acceptance(r))


def _apply(base: dict, i: int, j: int, combo: tuple) -> dict:
    """``base`` with knot (i, j) of each swept table entry set or offset (``combo``: one
    (name, mode, value) per entry)."""
    p = {k: v.copy() for k, v in base.items()}
    for name, mode, val in combo:
        p[name][i, j] = val if mode == "set" else p[name][i, j] + val
        lo, hi = P.SPEC[name].arrays()[1:]
        p[name][i, j] = np.clip(p[name][i, j], lo[i, j], hi[i, j])
    return p


def parse_knots(text: str) -> list[tuple[int, int]]:
    """``SPEED:SLOPE_DEG[,...]`` on the table knots -> [(speed index, slope index)]."""
    try:
        return [(P.speed_index(float(v)), P.slope_index(float(sl)))
                for v, sl in (kv.split(":") for kv in text.split(","))]
    except ValueError:
        print(f"--knots: {text!r} is not SPEED:SLOPE pairs on the knots {P.SPEED_KNOTS} x "
              f"{P.SLOPE_KNOTS_DEG}", file=sys.stderr)
        raise SystemExit(2) from None


def combos(stage: int) -> list[tuple]:
    spec = STAGES[stage]
    return [tuple((n, spec[n][0], v) for n, v in zip(spec, vals, strict=True))
            for vals in itertools.product(*[spec[n][1] for n in spec])]


def _init():
    from mjx_walk import cpu

    _job.runner = cpu.Runner()


def score(runs: list[dict], duration: float) -> float:
    return F.of_runs(runs, duration)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--base", required=True)
    ap.add_argument("--out", default="experiments/results/seed_sweep")
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count())
    ap.add_argument("--stage", type=int, default=1, choices=sorted(STAGES))
    ap.add_argument("--only-failing", default=None,
                    help="sweep.json of an earlier stage (or a grid_results grid.json): sweep "
                         "only the knots with unaccepted runs")
    ap.add_argument("--vary", default=None, choices=["latency"],
                    help="latency: every run under 8 ms delay, noise 0.02 and a mass and "
                         "friction draw (three walking starts per knot)")
    ap.add_argument("--knots", default=None,
                    help="sweep only these knots, SPEED:SLOPE_DEG[,...] (e.g. 1.6:-10,1.6:10)")
    a = ap.parse_args()
    base, meta, _ = policy_io.load_policy(a.base)
    knots = [(i, j) for i in range(P.NV) for j in range(P.NS)]
    if a.only_failing and a.only_failing.endswith("grid.json"):  # knots with a failing run
        runs0 = json.loads(Path(a.only_failing).read_text())["runs"]["cpu"]
        knots = sorted({(P.speed_index(r["speed_cmd"]),
                         P.slope_index(r["slope_deg"])) for r in runs0
                        if r["slope_deg"] in P.SLOPE_KNOTS_DEG and not acceptance(r)})
    elif a.only_failing:
        prev = json.loads(Path(a.only_failing).read_text())["picks"]
        knots = [(P.speed_index(pk["speed"]), P.slope_index(pk["slope_deg"]))
                 for pk in prev if pk["accepted"] < pk["of"]]
    if a.knots:
        knots = parse_knots(a.knots)
    cands = combos(a.stage) + [()]  # () = keep the base: a pick is never worse than it
    starts = VARY_STARTS if a.vary else STARTS
    jobs = [(base, i, j, c, st, seed, a.duration, a.vary) for i, j in knots for c in cands
            for st, seed in starts]
    t0 = time.perf_counter()
    with get_context("spawn").Pool(a.workers, initializer=_init) as pool:
        runs = pool.map(_job, jobs, chunksize=4)
    wall = time.perf_counter() - t0
    chosen = {k: v.copy() for k, v in base.items()}
    picks = []
    for i, j in knots:
        best = None
        for c in cands:
            rs = [r for r in runs if (r["i"], r["j"], r["combo"]) == (i, j, c)]
            sc = score(rs, a.duration)
            if best is None or sc > best[0]:
                best = (sc, c, sum(r["accepted"] for r in rs))
        sc, c, n_ok = best
        chosen = _apply(chosen, i, j, c)
        picks.append({"speed": P.SPEED_KNOTS[i], "slope_deg": P.SLOPE_KNOTS_DEG[j],
                      "combo": [list(x) for x in c], "score": sc, "accepted": n_ok,
                      "of": len(starts)})
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    policy_io.atomic_write_text(out / "sweep.json", json.dumps(
        {"base": a.base, "stage": a.stage, "vary": a.vary, "duration_s": a.duration,
         "runs": len(runs),
         "wall_s": round(wall, 1), "picks": picks, "all": runs}, indent=1))
    policy_io.save_policy(out / "policy.npz", chosen, dict(
        {k: meta[k] for k in meta if k in ("optimiser", "seed", "fitness", "grid")},
        note=f"seed sweep stage {a.stage} ({', '.join(STAGES[a.stage])}) on {a.base}"
        + (f", under --vary {a.vary}" if a.vary else "")))
    for pk in picks:
        print(pk)
    print(f"{len(runs)} runs, {wall:.0f} s; accepted picks: "
          f"{sum(pk['accepted'] for pk in picks)}/{len(picks) * len(starts)}")


if __name__ == "__main__":
    main()
