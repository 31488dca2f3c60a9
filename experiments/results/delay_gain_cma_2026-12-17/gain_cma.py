"""Can PD-gain multipliers alone (the posture tables as they are) walk under 8 ms of actuation
delay? CMA-ES (evosax) over 11 log-multipliers, one per stiffness and per damping of each joint PD
group and one for the stance-ankle damping, applied to every speed knot of the shipped policy.

Scored in plain MuJoCo on 10 cells (0.4, 0.8, 1.2, 1.6, 2.0 m/s x -5, +5 deg), walking start,
seed 0, 6 s, 8 ms delay: per run survival (time to fall / 6 s) plus, if it did not fall,
1 - |speed error|; the mean over the cells (at most 2). No knee or cadence term: this asks only
whether the loop can survive the delay. Run from the repository root:

    python experiments/results/delay_gain_cma_2026-12-17/gain_cma.py 8 60

Writes ``result_8ms.json`` here (every generation's best, the best log-multipliers).
"""

import json
import sys
from multiprocessing import get_context

import numpy as np

OUT = "experiments/results/delay_gain_cma_2026-12-17"
GROUPS = ("torso_pd", "swing_hip_pd", "knee_pd", "swing_knee_pd", "ankle_pd")
CELLS = [(v, s) for v in (0.4, 0.8, 1.2, 1.6, 2.0) for s in (-5.0, 5.0)]
DUR = 6.0
_STATE = {}


def apply(p: dict, z) -> dict:
    """``p`` with kp, kd of each of GROUPS times exp(z[2i]), exp(z[2i+1]); stance-ankle damping
    times exp(z[10])."""
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    for i, k in enumerate(GROUPS):
        q[k][..., 0] *= np.exp(z[2 * i])
        q[k][..., 1] *= np.exp(z[2 * i + 1])
    q["st_ankle_damp"] = q["st_ankle_damp"] * np.exp(z[10])
    return q


def work(args):
    from mjx_walk import cpu, scenario, variation
    from mjx_walk.policy_io import load_policy

    z, dl = args
    if not _STATE:
        _STATE["r"] = cpu.Runner()
        _STATE["p"] = load_policy("checkpoints/default.npz")[0]
    q = apply(_STATE["p"], z)
    f, acc = 0.0, 0
    for v, s in CELLS:
        scn = scenario.make(v, s, start="walking")._replace(
            delay_steps=np.asarray(variation.delay_steps(dl)))
        out, _, _ = _STATE["r"].run(q, scn, DUR)
        surv = (out["fall_time_s"] if out["fell"] else DUR) / DUR
        ms = out.get("mean_speed", 0.0) or 0.0
        acc += int((not out["fell"]) and abs(ms - v) <= 0.1 * v)
        f += surv + (0.0 if out["fell"] else max(0.0, 1.0 - abs(ms - v) / v))
    return float(f / len(CELLS)), acc


def main() -> None:
    import jax
    import jax.numpy as jnp
    from evosax.algorithms import CMA_ES

    dl, gens, pop = float(sys.argv[1]), int(sys.argv[2]), 12
    es = CMA_ES(population_size=pop, solution=jnp.zeros(11))
    hp = es.default_params.replace(std_init=0.4)
    key = jax.random.key(0)
    st = es.init(key, jnp.zeros(11), hp)
    pool = get_context("spawn").Pool(2)
    best, log = (-1.0, None, 0), []
    for g in range(gens):
        k1, k2 = jax.random.split(jax.random.fold_in(key, g))
        z, st = es.ask(k1, st, hp)
        if g == 0:
            z = z.at[0].set(0.0)  # the shipped gains are a candidate
        zn = np.asarray(z, dtype=np.float64)
        res = pool.map(work, [(x, dl) for x in zn])
        fit = np.array([r[0] for r in res])
        st, _ = es.tell(k2, z, -jnp.asarray(fit), st, hp)
        i = int(np.argmax(fit))
        if fit[i] > best[0]:
            best = (float(fit[i]), zn[i].tolist(), res[i][1])
        log.append({"g": g, "best": float(fit[i]), "acc": res[i][1], "mean": float(fit.mean())})
        print(g, round(fit[i], 3), res[i][1], "mult", np.round(np.exp(zn[i]), 2).tolist(),
              flush=True)
        with open(f"{OUT}/result_{int(dl)}ms.json", "w") as fh:
            json.dump({"delay_ms": dl, "cells": CELLS, "duration": DUR, "best": best,
                       "log": log}, fh)


if __name__ == "__main__":
    main()
