"""The hand-made variants of this folder's logs (run from the repository root; written to runs/)."""
import numpy as np

from mjx_walk import params as P
from mjx_walk import policy_io

G = "experiments/results/gpu_2026-12-17"
i12, i14, i16 = P.speed_index(1.2), P.speed_index(1.4), P.speed_index(1.6)


def editable(src):
    """The parameters of policy file ``src`` as writable arrays, with its meta and controller."""
    a, meta, ctrl = policy_io.load_policy(src)
    return {k: np.array(v) for k, v in a.items()}, meta, ctrl


def copy_row(p, dst, src, keys=P.TUNABLE):
    """Set the ``keys`` entries of speed knot ``dst`` (m/s) to those of knot ``src`` (in place)."""
    for k in keys:
        p[k][P.speed_index(dst)] = p[k][P.speed_index(src)]
    return p


def variant(src, out, edit):
    p, meta, ctrl = editable(src)
    edit(p)
    policy_io.save_policy(out, p, meta, controller=ctrl)


def _lin(p):
    for k in P.TUNABLE:
        p[k][i14] = 0.5 * (p[k][i12] + p[k][i16])


def _po12(gain):
    def edit(p):
        p["po_gain"][i12] = gain
        p["po_phase"][i12] = p["po_phase"][i14]
    return edit


def _po14(scale):
    def edit(p):
        p["po_gain"][i14] *= scale
    return edit


if __name__ == "__main__":
    variant(f"{G}/chunk2/base.npz", "runs/po0.npz", _po14(0.0))  # eval_po0.log
    variant("experiments/results/gpu_2026-12-15b/chunk3/policy.npz", "runs/lin14.npz", _lin)
    for name, edit in [("A1", _po12(1.0)), ("A2", _po12(2.0)), ("A3", _po12(3.0)),
                       ("B6", _po14(0.6)), ("B8", _po14(0.8))]:  # po_variants.log
        variant(f"{G}/chunk2/policy.npz", f"runs/v_{name}.npz", edit)
