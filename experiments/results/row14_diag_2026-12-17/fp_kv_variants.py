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
# name: (fp_kv at 1.2, fp_kv at 1.4 or None, po_gain at 1.2 or None)
VARIANTS = {"kvm1": (-0.1, None, None), "kv0": (0.0, None, None), "kv1": (0.1, None, None),
            "kv2": (0.2, None, None), "kv3": (0.3, None, None), "kv45": (0.45, None, None),
            "k6_m07": (0.6, None, None), "k45_1": (0.45, 0.1, None), "k6_2": (0.6, 0.2, None),
            "k6_po1": (0.6, None, 1.0), "k6_po2": (0.6, None, 2.0)}
CELLS = {"k45_1": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_2": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_m07": [(1.3, 2.5), (1.3, 7.5), (1.5, 7.5), (1.4, 10)],
         "k6_po1": [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 0)],
         "k6_po2": [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 0)]}
DEFAULT_CELLS = [(1.3, 2.5), (1.3, 7.5), (1.2, 10), (1.2, 5)]


def build(name: str) -> str:
    kv12, kv14, po = VARIANTS[name]
    p, meta, ctrl = editable("checkpoints/default.npz")
    p["fp_kv"][I12] = kv12
    if kv14 is not None:
        p["fp_kv"][I14] = kv14
    if po is not None:
        p["po_gain"][I12] = po
        p["po_phase"][I12] = p["po_phase"][I14]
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
