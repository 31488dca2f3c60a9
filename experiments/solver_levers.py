"""The shipped policy's grid under cheaper MuJoCo solver settings (issue 43's levers).

    python experiments/solver_levers.py [--backend cpu|mjx] [--workers 2] [--bench-batch N]
        [--policy checkpoints/default.npz] [--lever NAME ...] [--out experiments/results]

For each lever of :data:`mjx_walk.model.SOLVER_LEVERS` (``mjx-walk grid --solver``), the grid
of the README's claim (10 speeds x 5 slopes x rest and walking starts x seeds 0-2, 20 s: 300
runs) with the policy as it is, and its acceptance, beside the nominal settings; writes
``OUT/solver_levers.json`` (the counts, the misses, the machine) and ``solver_levers.md``
(``solver_levers_mjx.*`` with ``--backend mjx``; another policy than the shipped one adds its
name: ``solver_levers_fast.json``). The physics speed of each lever is
``mjx-walk bench --levers`` on a GPU (BENCHMARKS.md); this measures what each costs in walking.
``--bench-batch N`` (with ``--backend mjx``) also times each lever in the same process at batch N
(the closed loop and MJX physics alone, as ``bench``), so one file holds both.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from mjx_walk import cli, evaluate, host
from mjx_walk import model as robot
from mjx_walk.policy_io import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
LEVERS = robot.SOLVER_LEVERS  # nominal first, then one lever at a time
FLAGS = ["--start", "both", "--seeds", "3", "--duration", "20"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="checkpoints/default.npz")
    ap.add_argument("--backend", choices=("cpu", "mjx"), default="cpu")
    ap.add_argument("--workers", type=int, default=0)
    ap.add_argument("--bench-batch", type=int, default=0,
                    help="with --backend mjx: also the lever's steps/s at this batch")
    ap.add_argument("--lever", action="append", default=None,
                    help="a lever name to run (repeatable; default all)")
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"))
    a = ap.parse_args()
    names = a.lever or list(LEVERS)
    unknown = sorted(set(names) - set(LEVERS))
    if unknown:
        raise SystemExit(f"solver_levers.py: unknown levers {unknown}; known: {list(LEVERS)}")
    rows = _earlier(a) if a.lever else {}  # a subset of the levers adds to the earlier file
    for name in names:
        solver = LEVERS[name]
        flags = ["--policy", a.policy, "--backend", a.backend, *FLAGS]
        if a.backend == "cpu":
            flags += ["--workers", str(a.workers)]
        flags += ["--solver", solver]  # '' the nominal settings (not the policy's own)
        t0 = time.perf_counter()
        runs = cli.grid_runs(flags)
        s = evaluate.summarize(runs)
        rows[name] = {"solver": solver, "wall_s": round(time.perf_counter() - t0, 1), **s,
                      "misses": [{k: r[k] for k in ("speed_cmd", "slope_deg", "start", "seed",
                                                    "fell", "mean_speed")}
                                 for r in runs if not r["accepted"]]}
        if a.bench_batch and a.backend == "mjx":
            from mjx_walk import bench

            sv = robot.parse_solver(solver)
            closed = bench.rollout_throughput(a.bench_batch, 1.0, solver=sv)
            ref = bench.physics_only_throughput(a.bench_batch, 1.0, solver=sv)
            rows[name]["bench"] = {"batch": a.bench_batch, "episode_s": 1.0,
                                   "device": closed["device"],
                                   "closed_loop_steps_per_s": round(closed["physics_steps_per_s"]),
                                   "physics_only_steps_per_s": round(ref["physics_steps_per_s"]),
                                   "compile_s": round(closed["compile_s"], 1)}
        print(f"{name}: {s['accepted']}/{s['runs']} accepted, {s['no_fall']} without a fall"
              + (f", {rows[name]['bench']['closed_loop_steps_per_s'] / 1e6:.2f} M steps/s"
                 if "bench" in rows[name] else ""), flush=True)
        _write(a, rows)  # after every lever: a run cut short keeps what it measured


def _stem(a) -> str:
    stem = "solver_levers" + ("_mjx" if a.backend == "mjx" else "")
    if Path(a.policy).resolve() != (ROOT / "checkpoints" / "default.npz").resolve():
        stem += "_" + Path(a.policy).stem
    return stem


def _earlier(a) -> dict:
    """The levers an earlier run of the same policy and backend wrote, in LEVERS order."""
    path = Path(a.out) / f"{_stem(a)}.json"
    if not path.exists():
        return {}
    old = json.loads(path.read_text())
    if old.get("policy") != a.policy or old.get("backend") != a.backend:
        return {}
    return {k: dict(old["levers"][k], machine=old["levers"][k].get("machine", old["machine"]))
            for k in LEVERS if k in old["levers"]}


def _write(a, rows: dict) -> None:
    machine = (host.cpu_description() + ", plain MuJoCo" if a.backend == "cpu"
               else "MJX on " + host.device_description())
    rows = {k: rows[k] for k in LEVERS if k in rows}
    for r in rows.values():  # each lever says where it was measured (a subset run adds rows)
        r.setdefault("machine", machine)
    data = {"policy": a.policy, "backend": a.backend, "machine": machine,
            "grid_flags": " ".join(FLAGS), "levers": rows}
    out = Path(a.out)
    stem = _stem(a)
    atomic_write_text(out / f"{stem}.json", json.dumps(data, indent=1) + "\n")
    md = ["# The shipped policy under cheaper solver settings", "",
          f"`{a.policy}` on the grid (`mjx-walk grid {' '.join(FLAGS)} --backend {a.backend} "
          f"--solver ...`: 300 runs). Regenerate: `python "
          "experiments/solver_levers.py`. The physics speed of each lever: `mjx-walk bench "
          "--levers` (BENCHMARKS.md).", "",
          "| lever | `--solver` | accepted | no fall | wall (s) | closed loop (M steps/s) "
          "| physics alone (M steps/s) | machine |", "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        b = r.get("bench")
        speed = (f"{b['closed_loop_steps_per_s'] / 1e6:.2f} | "
                 f"{b['physics_only_steps_per_s'] / 1e6:.2f}" if b else "- | -")
        md.append(f"| {name} | `{r['solver'] or '(nominal)'}` | {r['accepted']}/{r['runs']} | "
                  f"{r['no_fall']}/{r['runs']} | {r['wall_s']:.0f} | {speed} | {r['machine']} |")
    if any("bench" in r for r in rows.values()):
        b = next(r["bench"] for r in rows.values() if "bench" in r)
        md += ["", f"Steps/s: batch {b['batch']}, {b['episode_s']:.0f} s episodes, the shipped "
               "policy (as `mjx-walk bench`), on " + b["device"] + "."]
    atomic_write_text(out / f"{stem}.md", "\n".join(md) + "\n")
    print(f"wrote {out}/{stem}.json and .md")


if __name__ == "__main__":
    main()
