"""python eval_rows.py POLICY SPEEDS [OFFSPEEDS]: plain MuJoCo, 20 s. Knot speeds (comma list) at
the five grid slopes, rest and walking, seeds 0-2; off-grid speeds at -7.5, -2.5, 2.5, 7.5 deg,
rest and walking, seed 0. Prints every run and the accepted count."""
import sys
from multiprocessing import get_context

from mjx_walk import cpu, policy_io, scenario
from mjx_walk.metrics import acceptance


def job(a):
    pol, v, s, start, seed = a
    p, _, _ = policy_io.load_policy(pol)
    out, _ = cpu.replay_json(cpu.Runner(), cpu.Descriptive(p),
                             scenario.make(v, s, None, start, seed), 20.0, policy="x")
    return (v, s, start, seed, round(out["mean_speed"], 3), out["fell"],
            round(out["mean_step_length_m"], 3), out["cadence_steps_per_s"],
            round(out["mean_stance_knee_deg"], 1), acceptance(out))


if __name__ == "__main__":
    pol = sys.argv[1]
    speeds = [float(x) for x in sys.argv[2].split(",")] if sys.argv[2] else []
    offs = [float(x) for x in sys.argv[3].split(",")] if len(sys.argv) > 3 else []
    jobs = [(pol, v, s, st, sd) for v in speeds for s in [-10, -5, 0, 5, 10]
            for st in ["rest", "walking"] for sd in range(3)]
    jobs += [(pol, v, s, st, 0) for v in offs for s in [-7.5, -2.5, 2.5, 7.5]
             for st in ["rest", "walking"]]
    n = ok = 0
    with get_context("spawn").Pool(2) as pool:
        for r in pool.imap(job, jobs):
            n += 1
            ok += r[-1]
            print(*r, flush=True)
    print("ACCEPTED", ok, "/", n)
