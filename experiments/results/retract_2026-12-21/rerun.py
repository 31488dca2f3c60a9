"""Replay the runs of grid JSONs (each run's speed, slope, start seed, mass scale and friction;
8 ms delay, noise 0.02, walking start, 10 s) under a patched controller, plain MuJoCo, 2 workers:

    TRACTION=S0:S1 python rerun.py POLICY.npz OUT.json GRID.json... [--fmax F] [--slopes a,b]

prints accepted / fell over the runs (those with friction < F, on those slopes) and writes them."""

import json
import sys
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import traction  # noqa: E402,F401

from mjx_walk import cpu, metrics, policy_io, scenario  # noqa: E402


def _runner():
    if not hasattr(_runner, "r"):
        _runner.r = cpu.Runner()
    return _runner.r


def one(a):
    pol, r = a
    p, _, _ = policy_io.load_policy(pol)
    scn = scenario.make(r["speed_cmd"], r["slope_deg"], None, "walking", r["seed"],
                        mass_scale=r["mass_scale"], friction=r["friction"], delay_ms=8.0,
                        obs_noise=0.02)
    out, _, _ = _runner().run(p, scn, 10.0)
    keep = {k: r[k] for k in ("speed_cmd", "slope_deg", "seed", "mass_scale", "friction")}
    keep.update(fell=bool(out["fell"]), mean_speed=float(out["mean_speed"]),
                mean_stance_knee_deg=float(out["mean_stance_knee_deg"]),
                cadence_steps_per_s=float(out["cadence_steps_per_s"]))
    keep["accepted"] = metrics.acceptance(keep)
    keep["was_accepted"] = bool(r["accepted"])
    return keep


def main():
    args = sys.argv[1:]
    fmax, slopes = 9.0, None
    if "--fmax" in args:
        i = args.index("--fmax")
        fmax = float(args[i + 1])
        del args[i:i + 2]
    if "--slopes" in args:
        i = args.index("--slopes")
        slopes = [float(x) for x in args[i + 1].split(",")]
        del args[i:i + 2]
    pol, out = args[0], args[1]
    runs = [r for f in args[2:] for r in json.load(open(f))]
    runs = [r for r in runs
            if r["friction"] < fmax and (slopes is None or r["slope_deg"] in slopes)]
    with Pool(2) as pool:
        res = pool.map(one, [(pol, r) for r in runs], chunksize=1)
    acc = sum(r["accepted"] for r in res)
    was = sum(r["was_accepted"] for r in res)
    fell = sum(r["fell"] for r in res)
    print(f"{len(res)} runs: accepted {acc} (grid JSON said {was}), fell {fell}; "
          f"gained {sum(r['accepted'] and not r['was_accepted'] for r in res)}, "
          f"lost {sum(r['was_accepted'] and not r['accepted'] for r in res)}")
    Path(out).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
