"""How the swing foot lands, and the friction a cell needs (plain MuJoCo, walking start).

    python experiments/results/touchdown_slip_2026-12-21/measure.py POLICY.npz CELLS [FRICTIONS]
        [nominal]

CELLS: ``SPEED:SLOPE_DEG,...``; FRICTIONS: comma-separated foot-floor friction coefficients
(default 0.5,0.55,0.6,0.65,0.7). Every run: mass x1, 8 ms actuation delay, observation noise
0.02 (the latency policy's robot), walking start; ``nominal``: no delay, no noise (the shipped
policy's robot).

Part 1, per cell at friction 1.0 (start seed 0, 6 s): from the third touchdown on, the medians
over touchdowns of the landing foot's forward speed just before contact (its heel and toe
centres, over the last two control periods, m/s), of how far that foot moves forward in the
200 ms after touchdown (cm: the skid, plus the little the heel-to-flat roll moves the centre),
and of the largest tangential / normal contact force of that foot in the first 100 ms with more
than 30 N on it (at the friction coefficient the foot slides); the run's cadence and step
length (``mjx-walk replay`` JSON).

Part 2, per cell and friction: did start seeds 0 and 1 walk 10 s (``.``) or fall (``F``)?
"""

import sys
from multiprocessing import Pool

import mujoco
import numpy as np

from mjx_walk import cpu, policy_io, scenario

VAR = dict(mass_scale=1.0, delay_ms=8.0, obs_noise=0.02)
if sys.argv[-1] == "nominal":
    VAR = dict(mass_scale=1.0, delay_ms=0.0, obs_noise=0.0)


def _runner() -> cpu.Runner:
    """One compiled model per worker process, reused by its runs."""
    if not hasattr(_runner, "r"):
        _runner.r = cpu.Runner()
    return _runner.r


def landing(args):
    pol, v, s = args
    p, _, _ = policy_io.load_policy(pol)
    r = _runner()
    gids = r.mc.foot_geom_ids  # [leg][heel, toe]
    ratio = []  # per control step: (leg 0, leg 1) max |Ft| / Fn of the foot's contacts

    def record(m, d, i):
        row = []
        for leg in range(2):
            fn = ft = 0.0
            for c in range(d.ncon):
                con = d.contact[c]
                if con.geom1 in gids[leg] or con.geom2 in gids[leg]:
                    f6 = np.zeros(6)
                    mujoco.mj_contactForce(m, d, c, f6)
                    fw = con.frame.reshape(3, 3).T @ f6[:3]
                    fn += abs(fw[2])
                    ft += fw[0] * (1 if con.geom2 in gids[leg] else -1)
            row.append(abs(ft) / fn if fn > 30.0 else np.nan)
        ratio.append(row)

    scn = scenario.make(v, s, None, "walking", 0, friction=1.0, **VAR)
    out, tr = cpu.replay_json(r, p, scn, 6.0, policy=pol, trace=True, render_fn=record)
    ratio = np.asarray(ratio)
    st = tr.stance
    tds = np.where(np.diff(st) != 0)[0] + 1
    gx = tr.geom[:, :, 0]  # (T, 4): heel l, toe l, heel r, toe r
    dt = 0.004
    v_td, skid, peak = [], [], []
    for k in tds[2:]:
        leg = st[k]
        c = gx[:, 2 * leg:2 * leg + 2].mean(1)
        if k + 50 >= len(c):
            break
        v_td.append((c[k] - c[k - 2]) / (2 * dt))
        skid.append(c[k + 50] - c[k])
        w = ratio[k - 1:k + 25, leg]
        peak.append(np.nanmax(w) if np.isfinite(w).any() else np.nan)
    return (v, s, out["fell"], out["cadence_steps_per_s"], out["mean_step_length_m"],
            np.median(v_td), 100 * np.median(skid), np.nanmedian(peak), len(v_td))


def walks(args):
    pol, v, s, f, seed = args
    p, _, _ = policy_io.load_policy(pol)
    out, _, _ = _runner().run(p, scenario.make(v, s, None, "walking", seed, friction=f,
                                                  **VAR), 10.0)
    return not out["fell"]


def main() -> None:
    args = [x for x in sys.argv[1:] if x != "nominal"]
    pol = args[0]
    cells = [tuple(float(x) for x in c.split(":")) for c in args[1].split(",")]
    fr = [float(x) for x in args[2].split(",")] if len(args) > 2 else [0.5, 0.55, 0.6, 0.65, 0.7]
    with Pool(2) as pool:
        land = pool.map(landing, [(pol, v, s) for v, s in cells])
        jobs = [(pol, v, s, f, sd) for v, s in cells for f in fr for sd in (0, 1)]
        ok = dict(zip(jobs, pool.map(walks, jobs), strict=True))
    print(f"policy {pol}; mass x1, {VAR['delay_ms']:.0f} ms delay, noise {VAR['obs_noise']}, "
          "walking start")
    print("| cell (m/s, deg) | cadence (steps/s) | step (m) | foot speed at touchdown (m/s) | "
          "foot moves in 200 ms (cm) | peak Ft/Fn, 100 ms | " +
          " | ".join(f"friction {f}" for f in fr) + " |")
    print("|---" * (6 + len(fr)) + "|")
    for (v, s, fell, cad, sl, vt, sk, pk, _n), (cv, cs) in zip(land, cells, strict=True):
        marks = ["".join("." if ok[(pol, cv, cs, f, sd)] else "F" for sd in (0, 1)) for f in fr]
        print(f"| {v:.1f}, {s:+.0f} | {cad:.2f} | {sl:.2f} | {vt:+.2f} | {sk:+.1f} | {pk:.2f} | "
              + " | ".join(marks) + " |" + (" (fell at friction 1.0)" if fell else ""))


if __name__ == "__main__":
    main()
