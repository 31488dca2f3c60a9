"""A Smith predictor against actuation delay: does it let the stiff shipped loops walk at 8 ms?

The joint loops of the controller (its ``predict`` view: joint angles, rates, torso pitch) see
the state predicted ``k`` control periods ahead (``k`` = the delay in periods, ``LEAD`` env), at
the instant the torque commanded now will act. Unlike ``../delay_predict_2026-12-18/`` (the
last period's acceleration held over the lead), the prediction adds what the torques already
commanded but not yet acting will change: period j of the lead accelerates by
``a_meas + B (u_{k-d+j} - u_{k-1-d})``, with ``a_meas`` the finite-difference acceleration of
the last period (which acted under ``u_{k-1-d}``) and ``B`` = d(joint and pitch acceleration) /
d(torque) of the robot in single stance (MuJoCo, contacts on), averaged over instants of
nominal walks (``B.json``), in the stance/swing frame. The torque history is the controller's
own commands (it knows what it sent). Done by wrapping ``mjx_walk.controller.step`` and
``predict`` in each worker (the library is not changed).

Whole default grid (speeds 0.2:2.0:0.2 m/s x slopes -10:10:5 deg), walking start, 10 s, plain
MuJoCo, the grid's acceptance; conditions as ``../delay_predict_2026-12-18/probe.py`` (a delay
in ms, or ``all``: mass x U(0.85, 1.15), friction U(0.5, 1.2), 8 ms, noise 0.02, per cell,
numpy seed 0).

    python experiments/results/smith_2026-12-18/probe.py B          # writes B.json
    python experiments/results/smith_2026-12-18/probe.py COND LEAD_PERIODS [...]

Environment: ``POLICY`` (default ``checkpoints/default.npz``), ``SEED`` (start seed, 0),
``BSCALE`` (B times this, default 1), ``GAINS=KP,KD`` (the five PD groups scaled).
Appends one JSON line per (condition, lead) to ``runs.jsonl`` here.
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
SEED = int(os.environ.get("SEED", "0"))
BSCALE = float(os.environ.get("BSCALE", "1"))
GAINS = tuple(float(x) for x in os.environ.get("GAINS", "1,1").split(","))
# BMODE: "mean" (B.json's B_mean), "diag" (its diagonal only), "reg" (B_reg.json: the
# regression of the change of finite-difference acceleration on the change of torque)
BMODE = os.environ.get("BMODE", "mean")
# KNEE=KP,KD: the stance-knee group (knee_pd) scaled by these instead of GAINS;
# OVR="GROUP:KP,KD;GROUP:KP,KD": any group so
KNEE = os.environ.get("KNEE")
OVR = {
    g: tuple(float(x) for x in v.split(","))
    for g, _, v in (t.partition(":") for t in os.environ.get("OVR", "").split(";") if t)
}
GROUPS = ("torso_pd", "swing_hip_pd", "knee_pd", "swing_knee_pd", "ankle_pd")
# DRAW: the numpy seed of the per-cell draws of "all" (default 0); LIB=1: no wrapping, the
# policy's own pred_lead / pred_smith through the library's predictor (controller_version 8)
DRAW = int(os.environ.get("DRAW", "0"))
LIB = os.environ.get("LIB", "0") == "1"
# ACC=0: no finite-difference acceleration (the acceleration under the torque acting over the
# last period taken as 0; only the torques in flight accelerate the prediction)
ACC = int(os.environ.get("ACC", "1"))
# ACCWIN=2: the acceleration over the last two periods (half the noise; it acted under the mean
# of the commands of k + 1 and k + 2 periods ago)
ACCWIN = int(os.environ.get("ACCWIN", "1"))
# HOLD=1 (a diagnostic of the benchmark's start, not its conditions): the delay line starts
# full of the first command instead of zero torque (the robot held before the episode)
HOLD = os.environ.get("HOLD", "0") == "1"
ACC_LIMIT = 200.0
_S = {}


def frame(stance):
    """Actuator-order indices of (stance hip, knee, ankle, swing hip, knee, ankle)."""
    return np.array([0, 1, 2, 3, 4, 5]) if stance == 0 else np.array([3, 4, 5, 0, 1, 2])


def measure_b():
    """d(qacc of the 6 joints and pitch)/d(ctrl) in single stance of nominal walks, stance frame."""
    import mujoco

    from mjx_walk import cpu, episode, scenario
    from mjx_walk.policy_io import load_policy

    p = load_policy(POLICY)[0]
    r = cpu.Runner()
    m, d, mc = r.m, r.d, r.mc
    d2 = mujoco.MjData(m)
    bs, meta = [], []
    for speed in (0.4, 0.8, 1.2, 1.6):
        scn = scenario.make(speed, 0.0, start="walking")
        agent = cpu.Descriptive(p)
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = episode.initial_state(scn, r.spec)
        mujoco.mj_forward(m, d)
        cs, _ = agent.start(mc, d, scn, 10.0)
        dt = m.opt.timestep * episode.CTRL_SUBSTEPS
        for i in range(750):
            obs, ctrl, cs, _ = agent.act(mc, cs, d, scn, dt)
            d.ctrl[:] = ctrl
            if i >= 250 and i % 7 == 0 and int(obs.contact.sum()) == 1:
                st = int(np.argmax(obs.contact))
                d2.qpos[:], d2.qvel[:], d2.ctrl[:] = d.qpos, d.qvel, d.ctrl
                mujoco.mj_forward(m, d2)
                a0 = d2.qacc.copy()
                b = np.zeros((7, 6))
                for j in range(6):
                    d2.ctrl[:] = d.ctrl
                    d2.ctrl[j] += 1.0
                    mujoco.mj_forward(m, d2)
                    da = d2.qacc - a0
                    b[:6, j] = da[3:9]
                    b[6, j] = da[2]
                f = frame(st)
                rows = np.r_[f, 6]
                bs.append(b[rows][:, f])
                meta.append((speed, i))
            for _ in range(episode.CTRL_SUBSTEPS):
                mujoco.mj_step(m, d)
    bs = np.array(bs)
    res = {
        "policy": POLICY,
        "samples": len(bs),
        "B_mean": bs.mean(0).tolist(),
        "B_std": bs.std(0).tolist(),
        "rows": "stance hip, knee, ankle, swing hip, knee, ankle, pitch (rad/s^2)",
        "cols": "torque at stance hip, knee, ankle, swing hip, knee, ankle (N m)",
    }
    (OUT / "B.json").write_text(json.dumps(res, indent=1))
    np.set_printoptions(precision=2, suppress=True, linewidth=150)
    print(len(bs), "samples\nmean\n", bs.mean(0), "\nstd\n", bs.std(0))


def scenario_of(v, s, cond, n):
    from mjx_walk import scenario

    if cond == "all":
        u = np.random.default_rng(DRAW).uniform(size=(len(CELLS), 2))[n]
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
            g = tuple(float(x) for x in KNEE.split(",")) if KNEE and k == "knee_pd" else GAINS
            g = OVR.get(k, g)
            p[k][..., 0] *= g[0]
            p[k][..., 1] *= g[1]
        _S["p"] = p
        _S["step"] = controller.step
        if BMODE == "reg":
            b = np.array(json.loads((OUT / "B_reg.json").read_text())["B_reg"])
        else:
            b = np.array(json.loads((OUT / "B.json").read_text())["B_mean"])
            if BMODE == "diag":
                b = np.r_[np.diag(np.diag(b[:6])), np.zeros((1, 6))]
        _S["B"] = BSCALE * b
    B = _S["B"]
    k = int(lead)
    hist = [np.zeros(6) for _ in range(k + 2)]  # hist[-1] = u_{i-1}, ..., hist[-(k+2)] = u_{i-2-k}
    vh = []  # the rates seen at the last two control steps (ACCWIN=2)

    def predict(xp, p, cs, obs, dt):
        if k == 0:
            return obs
        x = np.r_[np.ravel(obs.q), obs.pitch]
        xd = np.r_[np.ravel(obs.qd), obs.pitch_vel]
        xd_prev = np.r_[np.ravel(cs.qd_prev), cs.pitch_vel_prev]
        a_meas = ACC * np.clip((xd - xd_prev) / dt, -ACC_LIMIT, ACC_LIMIT)
        if ACCWIN == 2 and len(vh) == 2:
            a_meas = ACC * np.clip((xd - vh[0]) / (2 * dt), -ACC_LIMIT, ACC_LIMIT)
        f = frame(int(cs.stance))
        b_act = np.zeros((7, 6))  # actuator-order rows (joints, pitch) and columns
        rows = np.r_[f, 6]
        b_act[np.ix_(rows, f)] = B
        u_old = hist[-(k + 1)]  # acted over the last period (a_meas)
        if ACCWIN == 2:
            u_old = 0.5 * (hist[-(k + 1)] + hist[-(k + 2)])
        for j in range(k):
            a = a_meas + b_act @ (hist[-k + j] - u_old)
            x = x + dt * xd + 0.5 * dt * dt * a
            xd = xd + dt * a
        return obs._replace(
            q=x[:6].reshape(2, 3), qd=xd[:6].reshape(2, 3), pitch=x[6], pitch_vel=xd[6]
        )

    def step(xp, p, cs, obs, v_des, slope, dt, mass):
        ctrl, cs2, info = _S["step"](xp, p, cs, obs, v_des, slope, dt, mass)
        hist.append(np.asarray(ctrl, float).copy())
        del hist[0]
        vh.append(np.r_[np.ravel(obs.qd), obs.pitch_vel])
        del vh[:-2]
        return ctrl, cs2, info

    if HOLD and "delay" not in _S:
        from mjx_walk import variation

        _S["delay"] = variation.delay

        def held(xp, hist, ctrl, k):
            if not np.any(hist):
                hist = np.repeat(np.asarray(ctrl, float)[None], hist.shape[0], axis=0)
            return _S["delay"](xp, hist, ctrl, k)

        variation.delay = held
    if not LIB:
        controller.step = step
        controller.predict = predict
    v, s = CELLS[n]
    out, _ = cpu.replay_json(_S["runner"], _S["p"], scenario_of(v, s, cond, n), DUR, policy="probe")
    return bool(metrics.acceptance(out)), not out["fell"], out["mean_speed"]


def main():
    if sys.argv[1] == "B":
        measure_b()
        return
    cond, leads = sys.argv[1], [int(x) for x in sys.argv[2:]]
    with get_context("spawn").Pool(2) as pool:
        for lead in leads:
            t0 = time.time()
            res = pool.map(work, [(lead, cond, n) for n in range(len(CELLS))])
            row = {
                "cond": cond,
                "lead_periods": lead,
                "bscale": BSCALE,
                "bmode": BMODE,
                "gains": list(GAINS),
                "seed": SEED,
                "draw": DRAW,
                "lib": LIB,
                "acc": ACC,
                "accwin": ACCWIN,
                "knee": KNEE,
                "ovr": os.environ.get("OVR"),
                "hold": HOLD,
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
                            "lead_periods",
                            "bscale",
                            "bmode",
                            "gains",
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
