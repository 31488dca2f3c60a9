"""po_gain at the 1.2 m/s knot vs the robustness it costs (README.md): the 1.2 m/s basin and
1.3 m/s at +5/+7.5/+10 deg (walking, 20 s). Run from the repository root with policy paths."""

import json
import sys

import numpy as np

from mjx_walk import basin, cpu, policy_io, scenario

if __name__ == "__main__":
    for path in sys.argv[1:]:
        p = policy_io.load_policy(path)[0]
        spec = basin.BasinSpec(speed=1.2, impulses=tuple(np.round(np.arange(-60, 60.001, 10.0), 6)))
        r = basin.measure(p, spec, backend="cpu", policy=path, workers=2)
        s = r["summary"]
        run = cpu.Runner()
        off = []
        for sl in (5.0, 7.5, 10.0):
            o, _ = cpu.replay_json(
                run, p, scenario.make(1.3, sl, start="walking"), 20.0, policy=path
            )
            off.append(round(o["mean_speed"], 3))
        print(
            json.dumps(
                {
                    "policy": path,
                    "fwd_worst": s["forward_min_over_phases_ns"],
                    "bwd_worst": s["backward_min_over_phases_ns"],
                    "fwd_best": s["forward_max_best_phase_ns"],
                    "v1.3_up": off,
                }
            ),
            flush=True,
        )
