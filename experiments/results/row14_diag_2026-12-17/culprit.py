"""python culprit.py POLICY DST SRC V SLOPES: for each tunable entry, copy row SRC into row DST
(speed knots, m/s) and replay V m/s at SLOPES (deg, comma list): walking start, seed 0, 20 s,
plain MuJoCo."""
import sys
from multiprocessing import get_context

import numpy as np

from mjx_walk import cpu, policy_io, scenario
from mjx_walk import params as P
from mjx_walk.metrics import acceptance

BASE, DST, SRC, V = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
SLOPES = [float(x) for x in sys.argv[5].split(",")]


def job(a):
    k, s = a
    p, _, _ = policy_io.load_policy(BASE)
    p = {q: np.array(v) for q, v in p.items()}
    if k != "none":
        p[k][P.speed_index(DST)] = p[k][P.speed_index(SRC)]
    out, _ = cpu.replay_json(cpu.Runner(), cpu.Descriptive(p),
                             scenario.make(V, s, None, "walking", 0), 20.0, policy="x")
    return (k, s, round(out["mean_speed"], 3), out["fell"], round(out["mean_step_length_m"], 3),
            out["cadence_steps_per_s"], acceptance(out))


if __name__ == "__main__":
    jobs = [(k, s) for k in ["none"] + list(P.TUNABLE) for s in SLOPES]
    with get_context("spawn").Pool(2) as pool:
        for r in pool.imap(job, jobs):
            print(*r, flush=True)
