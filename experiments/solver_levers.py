"""The shipped policy's grid under cheaper MuJoCo solver settings (issue 43's levers).

    python experiments/solver_levers.py [--backend cpu|mjx] [--workers 2]
        [--policy checkpoints/default.npz] [--out experiments/results]

For each lever of :data:`LEVERS` (``mjx-walk grid --solver``), the grid of the README's claim
(10 speeds x 5 slopes x rest and walking starts x seeds 0-2, 20 s: 300 runs) with the policy as
it is, and its acceptance, beside the nominal settings; writes ``OUT/solver_levers.json`` (the
counts, the misses, the machine) and ``solver_levers.md``. The physics speed of each lever is
``mjx-walk bench --levers`` on a GPU (BENCHMARKS.md); this measures what each costs in walking.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mjx_walk import cli, evaluate, host
from mjx_walk.policy_io import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
# the nominal settings (4 Newton iterations, 8 line-search iterations, pyramidal cone, Euler)
# first, then one lever at a time
LEVERS = {
    "nominal": None,
    "iterations 2, ls 4": "iterations=2,ls_iterations=4",
    "iterations 1, ls 4": "iterations=1,ls_iterations=4",
    "elliptic cone": "cone=elliptic",
    "implicitfast integrator": "integrator=implicitfast",
}
FLAGS = ["--start", "both", "--seeds", "3", "--duration", "20"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="checkpoints/default.npz")
    ap.add_argument("--backend", choices=("cpu", "mjx"), default="cpu")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"))
    a = ap.parse_args()
    rows = {}
    for name, solver in LEVERS.items():
        flags = ["--policy", a.policy, "--backend", a.backend, *FLAGS]
        if a.backend == "cpu":
            flags += ["--workers", str(a.workers)]
        if solver:
            flags += ["--solver", solver]
        t0 = time.perf_counter()
        runs = cli.grid_runs(flags)
        s = evaluate.summarize(runs)
        rows[name] = {"solver": solver, "wall_s": round(time.perf_counter() - t0, 1), **s,
                      "misses": [{k: r[k] for k in ("speed_cmd", "slope_deg", "start", "seed",
                                                    "fell", "mean_speed")}
                                 for r in runs if not r["accepted"]]}
        print(f"{name}: {s['accepted']}/{s['runs']} accepted, {s['no_fall']} without a fall",
              flush=True)
    machine = (host.cpu_description() + ", plain MuJoCo" if a.backend == "cpu"
               else "MJX (see the device)")
    data = {"policy": a.policy, "backend": a.backend, "machine": machine,
            "grid_flags": " ".join(FLAGS), "levers": rows}
    out = Path(a.out)
    atomic_write_text(out / "solver_levers.json", json.dumps(data, indent=1) + "\n")
    md = ["# The shipped policy under cheaper solver settings", "",
          f"`{a.policy}` on the grid (`mjx-walk grid {' '.join(FLAGS)} --backend {a.backend} "
          f"--solver ...`: 300 runs), {machine}. Regenerate: `python "
          "experiments/solver_levers.py`. The physics speed of each lever: `mjx-walk bench "
          "--levers` (BENCHMARKS.md).", "",
          "| lever | `--solver` | accepted | no fall | wall (s) |", "|---|---|---|---|---|"]
    for name, r in rows.items():
        md.append(f"| {name} | `{r['solver'] or '(nominal)'}` | {r['accepted']}/{r['runs']} | "
                  f"{r['no_fall']}/{r['runs']} | {r['wall_s']:.0f} |")
    atomic_write_text(out / "solver_levers.md", "\n".join(md) + "\n")
    print(f"wrote {out}/solver_levers.json and .md")


if __name__ == "__main__":
    main()
