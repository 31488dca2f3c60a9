"""Does extrapolating the controller's view by the actuation delay (a predictor) let the shipped
policy walk under 8 ms of delay?

The controller sees joint angles and torso pitch moved ahead by ``lead`` seconds at their
measured rates (``q + lead * qd``, ``pitch + lead * pitch_vel``; rates left as measured, or with
``ORDER=2`` predicted too from the last period's acceleration): a prediction of the state at
the time the torque will act. Done here by wrapping
``mjx_walk.controller.step`` in each worker (the library is not changed). Whole default grid
(speeds 0.2:2.0:0.2 m/s x slopes -10:10:5 deg), walking start, seed 0, 10 s, plain MuJoCo;
accepted by the grid's acceptance. Conditions: a delay in ms, or ``all`` (mass x U(0.85, 1.15),
friction U(0.5, 1.2), 8 ms, noise 0.02, drawn per cell with numpy seed 0, as
``../gain_scale_2026-12-17/probe.py``).

    python experiments/results/delay_predict_2026-12-18/probe.py COND LEAD_MS [LEAD_MS ...]

Environment: ``POLICY`` (default ``checkpoints/default.npz``), ``GAINS=KP,KD`` (the five PD
groups' stiffness and damping scaled by these factors), ``ORDER`` (1 or 2), ``SEED``
(the start seed, default 0). Appends one JSON
line per (condition, lead) to ``runs.jsonl`` here.
"""

import json
import os
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

OUT = Path(__file__).parent
CELLS = [
    (v, s) for v in np.round(np.arange(0.2, 2.01, 0.2), 2) for s in (-10.0, -5.0, 0.0, 5.0, 10.0)
]
DUR = 10.0
POLICY = os.environ.get("POLICY", "checkpoints/default.npz")
# GAINS="KP,KD": the five PD groups' stiffness and damping times these factors (default 1,1)
GAINS = tuple(float(x) for x in os.environ.get("GAINS", "1,1").split(","))
# ORDER=2: also predict the rates, from the acceleration of the last control period (finite
# difference, clipped to +-200 rad/s^2): q + lead qd + lead^2 qdd / 2, qd + lead qdd
ORDER = int(os.environ.get("ORDER", "1"))
SEED = int(os.environ.get("SEED", "0"))  # the runs' start seed (past 0: perturbed walking starts)
GROUPS = ("torso_pd", "swing_hip_pd", "knee_pd", "swing_knee_pd", "ankle_pd")
_S = {}


def scenario_of(v, s, cond, n):
    from mjx_walk import scenario

    if cond == "all":
        u = np.random.default_rng(0).uniform(size=(len(CELLS), 2))[n]
        return scenario.make(
            v,
            s,
            start="walking",
            seed=SEED,
            mass_scale=0.85 + 0.3 * u[0],
            friction=0.5 + 0.7 * u[1],
            delay_ms=8.0,
            obs_noise=0.02,
        )
    return scenario.make(v, s, start="walking", seed=SEED, delay_ms=float(cond))


def work(a):
    from mjx_walk import controller, cpu, metrics
    from mjx_walk.policy_io import load_policy

    lead, cond, n = a
    if not _S:
        _S["runner"] = cpu.Runner()
        p = {k: np.array(v, dtype=np.float64) for k, v in load_policy(POLICY)[0].items()}
        for k in GROUPS:
            p[k][..., 0] *= GAINS[0]
            p[k][..., 1] *= GAINS[1]
        _S["p"] = p
        _S["step"] = controller.step
    lead_s = lead / 1000.0
    prev = {}

    def step(xp, p, cs, obs, v_des, slope, dt, mass):
        qd = np.concatenate([np.ravel(obs.qd), [obs.pitch_vel]])
        acc = np.zeros_like(qd)
        if ORDER == 2 and "qd" in prev:
            acc = np.clip((qd - prev["qd"]) / dt, -200.0, 200.0)
        prev["qd"] = qd
        a6, ap, h = acc[:6].reshape(2, 3), acc[6], 0.5 * lead_s**2
        obs = obs._replace(
            q=obs.q + lead_s * obs.qd + h * a6,
            qd=obs.qd + lead_s * a6,
            pitch=obs.pitch + lead_s * obs.pitch_vel + h * ap,
            pitch_vel=obs.pitch_vel + lead_s * ap,
        )
        return _S["step"](xp, p, cs, obs, v_des, slope, dt, mass)

    controller.step = step
    v, s = CELLS[n]
    out, _ = cpu.replay_json(_S["runner"], _S["p"], scenario_of(v, s, cond, n), DUR, policy="probe")
    return bool(metrics.acceptance(out)), not out["fell"], out["mean_speed"]


def main():
    cond, leads = sys.argv[1], [float(x) for x in sys.argv[2:]]
    with get_context("spawn").Pool(2) as pool:
        for lead in leads:
            t0 = time.time()
            res = pool.map(work, [(lead, cond, n) for n in range(len(CELLS))])
            row = {
                "cond": cond,
                "lead_ms": lead,
                "gains": list(GAINS),
                "order": ORDER,
                "seed": SEED,
                "policy": POLICY,
                "accepted": sum(r[0] for r in res),
                "no_fall": sum(r[1] for r in res),
                "cells": len(CELLS),
                "fail": [list(CELLS[n]) for n, r in enumerate(res) if not r[0]],
                "wall_s": round(time.time() - t0, 1),
            }
            print(
                json.dumps(
                    {
                        k: row[k]
                        for k in (
                            "cond",
                            "gains",
                            "order",
                            "lead_ms",
                            "accepted",
                            "no_fall",
                            "wall_s",
                        )
                    }
                ),
                flush=True,
            )
            with open(OUT / "runs.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
