"""Why an actuation delay breaks the gait (issue 13): the sampled closed loop, linearised.

At a few instants of single stance of a nominal walk (plain MuJoCo), the plant is linearised
over one 4 ms control period (``mujoco.mjd_transitionFD`` over its two 2 ms physics steps, the
torque held) and the controller by finite differences of its own torque in the state
(:func:`mjx_walk.episode.act`, saturated torques held); with a delay of k control periods the
loop carries the k torques in flight. The spectral radius of that map says whether the loop is
stable at the period's rate: about 1.01 is the pendulum's own slow fall (the gait's balance
acts step to step, not within a period); anything larger is a fast mode the joint loops make
unstable. Each row scales every PD rate gain (and the stance-ankle damping) of the policy by a
factor, to show how far the gains must come down for one and two periods of delay.

    python experiments/delay_modes.py [--policy checkpoints/default.npz]
        [--speeds 0.2,0.6,1.2,1.6,2.0] [--factors 1,0.7,0.5,0.35,0.25]
        [--out experiments/results/delay_modes] [--write-policy F:PATH]

Writes ``OUT.json`` (per speed x factor: spectral radius and fast-mode frequency for 0, 1, 2
periods of delay, the joints that mode moves) and ``OUT.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import mujoco
import numpy as np

from mjx_walk import cpu, episode, host, scenario
from mjx_walk.policy_io import atomic_write_text, load_policy

RATE_GAINS = ("torso_pd", "swing_hip_pd", "knee_pd", "swing_knee_pd", "ankle_pd")
DOF_NAMES = ("x", "z", "pitch", "hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r")
SAMPLE_STEPS = (270, 300, 330)  # control steps (4 ms) of the walk at which to linearise
EPS = 1e-6


def scaled(p: dict, factor: float) -> dict:
    """``p`` with every PD rate gain and the stance-ankle damping times ``factor``."""
    q = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    for k in RATE_GAINS:
        q[k][..., 1] *= factor
    q["st_ankle_damp"] = q["st_ankle_damp"] * factor
    return q


def closed_loop(a2, b2, k_x, delay: int) -> np.ndarray:
    """The one-period map of state and torques in flight, ``delay`` periods of delay."""
    n, nu = a2.shape[0], b2.shape[1]
    if delay == 0:
        return a2 + b2 @ k_x
    z = np.zeros((n + delay * nu, n + delay * nu))
    z[:n, :n] = a2
    z[:n, n + (delay - 1) * nu:] = b2  # the oldest torque acts
    z[n:n + nu, :n] = k_x  # the newest is commanded
    for s in range(1, delay):
        z[n + s * nu:n + (s + 1) * nu, n + (s - 1) * nu:n + s * nu] = np.eye(nu)
    return z


def linearise(p: dict, speed: float) -> list[dict]:
    """Spectral radius (and the fast mode) of the loop at each of :data:`SAMPLE_STEPS`."""
    r = cpu.Runner()
    m, d, mc = r.m, r.d, r.mc
    scn = scenario.make(speed, 0.0, start="walking")
    agent = cpu.Descriptive(p)
    mujoco.mj_resetData(m, d)
    d.qpos[:], d.qvel[:] = episode.initial_state(scn, r.spec)
    mujoco.mj_forward(m, d)
    cs, _ = agent.start(mc, d, scn, 10.0)
    dt = m.opt.timestep * episode.CTRL_SUBSTEPS
    nv, nu = m.nv, m.nu
    lim = np.abs(m.actuator_ctrlrange[:, 1])
    d2 = mujoco.MjData(m)

    def torque(qpos, qvel):
        d2.qpos[:], d2.qvel[:], d2.time = qpos, qvel, d.time
        mujoco.mj_forward(m, d2)
        return np.asarray(agent.act(mc, cs, d2, scn, dt)[1], dtype=np.float64)

    out = []
    for i in range(max(SAMPLE_STEPS) + 1):
        if i in SAMPLE_STEPS:
            q0, v0 = d.qpos.copy(), d.qvel.copy()
            u0 = torque(q0, v0)
            k_x = np.zeros((nu, 2 * nv))
            for j in range(nv):
                dq = np.zeros(nv)
                dq[j] = EPS
                qp = q0.copy()
                mujoco.mj_integratePos(m, qp, dq, 1.0)
                k_x[:, j] = (torque(qp, v0) - u0) / EPS
                vp = v0.copy()
                vp[j] += EPS
                k_x[:, nv + j] = (torque(q0, vp) - u0) / EPS
            k_x[np.abs(u0) >= lim - 1e-9] = 0.0  # a saturated torque does not respond
            d.ctrl[:] = u0
            a = np.zeros((2 * nv, 2 * nv))
            b = np.zeros((2 * nv, nu))
            mujoco.mjd_transitionFD(m, d, EPS, True, a, b, None, None)
            a2, b2 = a @ a, a @ b + b  # two physics steps, the torque held
            row = {"t_s": round(i * dt, 3), "stance": int(cs.stance), "delays": []}
            for k in (0, 1, 2):
                ev, vec = np.linalg.eig(closed_loop(a2, b2, k_x, k))
                j = int(np.argmax(np.abs(ev)))
                vel = np.abs(vec[nv:2 * nv, j])
                row["delays"].append({
                    "delay_periods": k, "spectral_radius": float(np.abs(ev[j])),
                    "mode_hz": float(abs(np.angle(ev[j])) / (2 * np.pi * dt)),
                    "mode_joints": [DOF_NAMES[n] for n in np.argsort(-vel)[:3]]})
            out.append(row)
        _, ctrl, cs, _ = agent.act(mc, cs, d, scn, dt)
        d.ctrl[:] = ctrl
        d.xfrc_applied[:] = episode.external_forces(np, mc, scn, i * dt)
        for _ in range(episode.CTRL_SUBSTEPS):
            mujoco.mj_step(m, d)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="checkpoints/default.npz")
    ap.add_argument("--speeds", default="0.2,0.6,1.2,1.6,2.0")
    ap.add_argument("--factors", default="1,0.7,0.5,0.35,0.25")
    ap.add_argument("--out", default="experiments/results/delay_modes")
    ap.add_argument("--write-policy", default=None, metavar="F:PATH",
                    help="also write the policy with rate gains x F to PATH (for a grid run)")
    a = ap.parse_args()
    if a.write_policy:
        f, _, path = a.write_policy.partition(":")
        p0, meta, ctrl = load_policy(a.policy)
        from mjx_walk.policy_io import save_policy

        save_policy(path, scaled(p0, float(f)), dict(meta, note=f"{a.policy}, rate gains x{f}"),
                    controller=ctrl)
    p = load_policy(a.policy)[0]
    t0 = time.perf_counter()
    rows = []
    for v in (float(x) for x in a.speeds.split(",")):
        for f in (float(x) for x in a.factors.split(",")):
            samples = linearise(scaled(p, f), v)
            worst = [max(s["delays"][k]["spectral_radius"] for s in samples) for k in (0, 1, 2)]
            rows.append({"speed": v, "rate_gain_factor": f, "worst_radius": worst,
                         "samples": samples})
            print(f"{v} m/s, rate gains x{f}: worst spectral radius with 0/1/2 periods of "
                  f"delay {worst[0]:.3f} / {worst[1]:.3f} / {worst[2]:.3f}", flush=True)
    res = {"policy": a.policy, "machine": host.cpu_description(), "control_period_s": 0.004,
           "wall_s": time.perf_counter() - t0, "rows": rows}
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out.with_suffix(".json"), json.dumps(res, indent=1))
    md = ["# The sampled loop under actuation delay, linearised", "",
          f"Policy `{a.policy}`; {res['machine']}; `python experiments/delay_modes.py`. "
          "Flat ground, walking start, linearised at "
          f"{len(SAMPLE_STEPS)} instants of single stance (t = "
          + ", ".join(f"{s * 0.004:.2f}" for s in SAMPLE_STEPS) + " s); worst spectral radius "
          "of the 4 ms closed loop (about 1.01 = the pendulum's slow fall; more = a fast "
          "unstable mode, its frequency and the joints it moves most).", "",
          "| speed (m/s) | rate gains x | no delay | 1 period (4 ms) | 2 periods (8 ms) | "
          "unstable mode at 1 period (radius > 1.05) |", "|---|---|---|---|---|---|"]
    for r in rows:
        s1 = max(r["samples"], key=lambda s: s["delays"][1]["spectral_radius"])["delays"][1]
        mode = (f"{s1['mode_hz']:.0f} Hz, {', '.join(s1['mode_joints'])}"
                if s1["spectral_radius"] > 1.05 else "none")
        md.append(f"| {r['speed']} | {r['rate_gain_factor']} | "
                  + " | ".join(f"{x:.3f}" for x in r["worst_radius"]) + f" | {mode} |")
    atomic_write_text(out.with_suffix(".md"), "\n".join(md) + "\n")
    print(f"wrote {out.with_suffix('.json')} and .md ({res['wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
