"""Write a policy file with the Smith latency predictor on (controller_version 8).

    python experiments/results/smith_2026-12-18/make_policy.py BASE OUT --lead-ms 8
        --smith S [--gains KP,KD] [--rows JSON]

``--gains``: the five PD groups' stiffness and damping (torso, swing hip, stance knee, swing
knee, swing ankle) times these factors at every speed knot (clipped to the parameter bounds);
``--rows``: per speed knot overrides, a JSON object ``{"speed": [kp, kd, smith], ...}``.
"""

import argparse
import json

import numpy as np

from mjx_walk import params as P
from mjx_walk.policy_io import load_policy, save_policy

GROUPS = ("torso_pd", "swing_hip_pd", "knee_pd", "swing_knee_pd", "ankle_pd")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("base")
    ap.add_argument("out")
    ap.add_argument("--lead-ms", type=float, default=8.0)
    ap.add_argument("--smith", type=float, default=0.6)
    ap.add_argument("--gains", default="1,1")
    ap.add_argument("--rows", default="{}")
    a = ap.parse_args()
    p, meta, ctrl = load_policy(a.base)
    p = {k: np.array(v, dtype=np.float64) for k, v in p.items()}
    kp, kd = (float(x) for x in a.gains.split(","))
    row = {i: (kp, kd, a.smith) for i in range(P.NV)}
    for v, r in json.loads(a.rows).items():
        row[int(np.argmin(np.abs(np.asarray(P.SPEED_KNOTS) - float(v))))] = tuple(r)
    lo, hi = P.bounds()
    for i, (gp, gd, s) in row.items():
        for k in GROUPS:
            p[k][i, 0] *= gp
            p[k][i, 1] *= gd
        p["pred_smith"][i] = s
        p["pred_lead"][i] = a.lead_ms / 1000.0
    p = {k: np.clip(v, lo[k], hi[k]) if k in lo else v for k, v in p.items()}
    note = (
        f"{a.base}, PD gains x({kp}, {kd}), Smith latency predictor {a.lead_ms} ms x {a.smith}"
        + (f", rows {a.rows}" if row and a.rows != "{}" else "")
    )
    keep = {
        k: v
        for k, v in meta.items()
        if k not in ("created", "model_hash", "controller_version", "converted_from")
    }
    save_policy(
        a.out, p, dict(keep, note=note, previous_created=meta.get("created")), controller=ctrl
    )
    print("wrote", a.out)


if __name__ == "__main__":
    main()
