"""1.3 m/s uphill and the 1.2 m/s row's speed feedback on the swing target (``fp_kv``): the
shipped policy with the 1.2 (and 1.4) m/s knot's ``fp_kv`` (and push-off) changed by hand;
walking start, seed 0, 20 s, plain MuJoCo. Run from the repository root; prints
``fp_kv_variants.log``'s lines (variant, speed, slope, start, mean speed, fell, accepted)."""
import sys
from multiprocessing import get_context

sys.path.insert(0, "experiments/results/row14_diag_2026-12-17")
from make_variants import editable  # noqa: E402

from mjx_walk import cpu, policy_io, scenario  # noqa: E402
from mjx_walk import params as P  # noqa: E402
from mjx_walk.metrics import acceptance  # noqa: E402

I12, I14 = P.speed_index(1.2), P.speed_index(1.4)
# name: (fp_kv at 1.2, fp_kv at 1.4 or None, po_gain at 1.2 or None[, po_phase at 1.2])
# (po_gain given and no po_phase: the 1.4 knot's po_phase; po_phase acts only where po_gain != 0,
# so at the 1.2 knot, whose po_gain is 0, it acts only between 1.2 and 1.4 m/s)
VARIANTS = {"kvm1": (-0.1, None, None), "kv0": (0.0, None, None), "kv1": (0.1, None, None),
            "kv2": (0.2, None, None), "kv3": (0.3, None, None), "kv45": (0.45, None, None),
            "k6_m07": (0.6, None, None), "k45_1": (0.45, 0.1, None), "k6_2": (0.6, 0.2, None),
            "k6_po1": (0.6, None, 1.0), "k6_po2": (0.6, None, 2.0),
            "P1": (0.6, None, None, 0.73), "P2": (0.45, None, None, 0.73),
            "P3": (0.6, None, None, 1.0), "P4": (0.3, None, None, 0.9),
            "P5": (0.6, None, None, 1.2), "P6": (0.6, None, None, 1.1),
            "P7": (0.45, None, None, 1.2), "P8": (0.6, None, 3.89, 1.2),
            "P9": (0.6, None, 2.0, 1.2), "P10": (0.6, None, 3.0, 1.2),
            "P11": (0.6, None, 2.5, 1.2), "P12": (0.6, None, 3.4, 1.2)}
CELLS = {"k45_1": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_2": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_m07": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_po1": [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 0)],
         "k6_po2": [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 0)]}
CELLS.update({k: [(1.3, 2.5), (1.3, 7.5), (1.3, -2.5), (1.3, -7.5), (1.1, 2.5), (1.1, 7.5)]
              for k in ("P1", "P2", "P3", "P4")})
CELLS.update({k: [(1.3, 2.5), (1.3, 7.5)] for k in ("P5", "P6", "P7")})
CELLS.update({k: [(1.3, 2.5), (1.3, 7.5), (1.2, 0), (1.2, 10)]
              for k in ("P8", "P9", "P10", "P11", "P12")})
DEFAULT_CELLS = [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 5)]


def build(name: str) -> str:
    kv12, kv14, po, *phase = VARIANTS[name]
    p, meta, ctrl = editable("checkpoints/default.npz")
    p["fp_kv"][I12] = kv12
    if kv14 is not None:
        p["fp_kv"][I14] = kv14
    if po is not None:
        p["po_gain"][I12] = po
        p["po_phase"][I12] = p["po_phase"][I14]
    if phase:
        p["po_phase"][I12] = phase[0]
    path = f"runs/fpkv_{name}.npz"
    policy_io.save_policy(path, p, meta, controller=ctrl)
    return path


def job(a):
    name, path, v, s = a
    p = policy_io.load_policy(path)[0]
    out, _ = cpu.replay_json(cpu.Runner(), cpu.Descriptive(p),
                             scenario.make(v, s, None, "walking", 0), 20.0, policy="x")
    return name, v, s, "walking", round(out["mean_speed"], 3), bool(out["fell"]), acceptance(out)


if __name__ == "__main__":
    jobs = [(n, build(n), v, s) for n in VARIANTS for v, s in CELLS.get(n, DEFAULT_CELLS)]
    with get_context("spawn").Pool(2) as pool:
        for r in pool.imap(job, jobs):
            print(*r, flush=True)
