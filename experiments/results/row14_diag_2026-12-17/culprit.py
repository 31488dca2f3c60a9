"""python culprit.py POLICY DST SRC V SLOPES: for each tunable entry, copy row SRC into row DST
(speed knots, m/s) and replay V m/s at SLOPES (deg, comma list): walking start, seed 0, 20 s,
plain MuJoCo."""
import sys
from multiprocessing import get_context

from make_variants import copy_row, editable

from mjx_walk import cpu, scenario
from mjx_walk import params as P
from mjx_walk.metrics import acceptance

BASE, DST, SRC, V = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
SLOPES = [float(x) for x in sys.argv[5].split(",")]


def job(a):
    k, s = a
    p = editable(BASE)[0]
    if k != "none":
        copy_row(p, DST, SRC, [k])
    out, _ = cpu.replay_json(cpu.Runner(), cpu.Descriptive(p),
                             scenario.make(V, s, None, "walking", 0), 20.0, policy="x")
    return (k, s, round(out["mean_speed"], 3), out["fell"], round(out["mean_step_length_m"], 3),
            out["cadence_steps_per_s"], acceptance(out))


if __name__ == "__main__":
    jobs = [(k, s) for k in ["none"] + list(P.TUNABLE) for s in SLOPES]
    with get_context("spawn").Pool(2) as pool:
        for r in pool.imap(job, jobs):
            print(*r, flush=True)
