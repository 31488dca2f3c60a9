"""python row_swap.py [POLICY]: the 1.4 and 1.6 m/s rows swapped either way (16to14: the 1.6 row
copied into the 1.4 row; 14to16 the reverse); 1.4-1.6 m/s at five slopes, walking start, 20 s,
plain MuJoCo. POLICY defaults to the 2026-12-15 d policy."""
import sys
from multiprocessing import get_context

from make_variants import copy_row, editable

from mjx_walk import cpu, scenario
from mjx_walk.metrics import acceptance

D_POLICY = "experiments/results/gpu_2026-12-15b/chunk3/policy.npz"
POLICY = sys.argv[1] if len(sys.argv) > 1 else D_POLICY


def variant(name):
    p = editable(POLICY)[0]
    if name != "base":
        copy_row(p, *((1.4, 1.6) if name == "16to14" else (1.6, 1.4)))
    return p


def job(args):
    name, v, s = args
    out, _ = cpu.replay_json(cpu.Runner(), cpu.Descriptive(variant(name)),
                             scenario.make(v, s, None, "walking", 0), 20.0, policy="x")
    return (name, v, s, out["mean_speed"], out["fell"], out["mean_step_length_m"],
            out["cadence_steps_per_s"], acceptance(out))


if __name__ == "__main__":
    jobs = [(n, v, s) for n in ["base", "16to14", "14to16"] for v in [1.4, 1.5, 1.6]
            for s in [-10, -2.5, 2.5, 7.5, 10]]
    with get_context("spawn").Pool(2) as pool:
        for r in pool.imap(job, jobs):
            print(*[round(x, 3) if isinstance(x, float) else x for x in r], flush=True)
