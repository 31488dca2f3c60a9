"""The compact record of at-scale grids: accepted runs per cell and every missed run, from
``mjx-walk grid`` JSONs (the full JSONs, about 0.45 MB per 1,000 runs, stay off the repository:
the device machine's copy of the working tree is limited to 64 MiB).

    python experiments/grid_counts.py OUT.json --policy POLICY.npz [--tag TEXT] [--machine TEXT]
        [--selected] GRID.json [...]
    python experiments/grid_counts.py OUT.json --summary

The first form adds one entry per grid file to OUT.json (replacing an entry of the same tag and
file name): ``tag``, ``file``, ``policy`` (the committed file the runs used, with its sha256 and
``params_sha256``, the digest of its parameters that ``experiments/robustness.py`` matches),
``machine`` (``--machine``), ``backend``, ``draw_seed`` (from the ``_drawD`` in the file
name), ``seeds`` (runs per cell), ``runs``, ``accepted``, ``cells`` (``[speed, slope_deg, runs,
accepted, falls, misses with friction < 0.7]`` per cell), ``misses`` (the missed runs'
scenario, variation and metrics) and ``selected_on`` (``--selected``: the grids the policy was
picked on, so that its count there is a selection's, not a measure).
``--summary`` prints accepted runs per policy and draw, then each policy's misses per cell.
"""

import argparse
import collections
import hashlib
import json
import re
import sys
from pathlib import Path

import numpy as np

from mjx_walk.policy_io import atomic_write_text, load_policy

ROOT = Path(__file__).resolve().parent.parent
MISS_KEYS = ("speed_cmd", "slope_deg", "seed", "mass_scale", "friction", "delay_ms", "obs_noise",
             "fell", "fall_time_s", "mean_speed", "mean_stance_knee_deg", "cadence_steps_per_s")
LOW_FRICTION = 0.7


def params_sha256(path: Path) -> str:
    """sha256 of a policy file's parameters (names, shapes, values as float64), not of its bytes:
    a file re-saved with other metadata keeps it. The same digest as ``robustness.py``'s."""
    params = load_policy(path)[0]
    h = hashlib.sha256()
    for k in sorted(params):
        a = np.ascontiguousarray(params[k], dtype=np.float64)
        h.update(f"{k}{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def entry(grid: Path, policy: Path, tag: str, machine: str = "") -> dict:
    runs = json.loads(grid.read_text())
    m = re.search(r"_draw(\d+)", grid.name)
    cells: dict[tuple, list[int]] = {}
    for r in runs:
        c = cells.setdefault((r["speed_cmd"], r["slope_deg"]), [0, 0, 0, 0])
        low = r["friction"] < LOW_FRICTION
        c[0] += 1
        c[1] += bool(r["accepted"])
        c[2] += bool(r["fell"])
        c[3] += (not r["accepted"]) and low
    seeds = {n for n, *_ in cells.values()}
    rel = policy.resolve().relative_to(ROOT)
    return {"tag": tag, "file": grid.name, "policy": str(rel),
            "sha256": hashlib.sha256(policy.read_bytes()).hexdigest(),
            "params_sha256": params_sha256(policy), "machine": machine,
            "backend": runs[0]["backend"], "draw_seed": int(m[1]) if m else None,
            "seeds": seeds.pop() if len(seeds) == 1 else None, "runs": len(runs),
            "accepted": sum(bool(r["accepted"]) for r in runs),
            "cells": [[v, s, *c] for (v, s), c in sorted(cells.items())],
            "misses": [{k: r[k] for k in MISS_KEYS} for r in runs if not r["accepted"]]}


def summary(entries: list[dict]) -> str:
    by = collections.defaultdict(dict)
    for e in entries:  # a policy's second grid of one draw (a rerun) gets a column of its own
        mine = by[(e["backend"], e["policy"])]
        k = next(k for k in ((e["draw_seed"], e["seeds"], n) for n in range(len(entries) + 1))
                 if k not in mine)
        mine[k] = e
    draws = sorted({k for v in by.values() for k in v})
    heads = [f"draw {d} ({s}/cell)" + (f" rerun {n}" if n else "") for d, s, n in draws]
    lines = ["| backend | policy | " + " | ".join(heads) + " | all |",
             "|---" * (3 + len(draws)) + "|"]
    for (be, pol), es in sorted(by.items()):
        acc, n = sum(e["accepted"] for e in es.values()), sum(e["runs"] for e in es.values())
        lines.append(f"| {be} | {pol} | " + " | ".join(
            f"{es[d]['accepted']} / {es[d]['runs']}" + (" (picked on)" if es[d].get("selected_on")
                                                         else "") if d in es else ""
            for d in draws)
            + f" | {acc} / {n} ({100 * acc / n:.1f} %) |")
    for (be, pol), es in sorted(by.items()):
        tot = collections.Counter()
        for e in es.values():
            for v, s, n, a, f, lo in e["cells"]:
                tot[(v, s, "n")] += n
                tot[(v, s, "miss")] += n - a
                tot[(v, s, "fell")] += f
                tot[(v, s, "low")] += lo
        cells = sorted({(v, s) for v, s, _ in tot}, key=lambda c: -tot[(*c, "miss")])
        runs = sum(e["runs"] for e in es.values())
        lines.append(f"\n{pol} ({be}, {runs} runs): misses per cell (falls, friction < "
                     f"{LOW_FRICTION})")
        lines += [f"  {v:.1f} m/s {s:+.0f} deg: {tot[(v, s, 'miss')]} of {tot[(v, s, 'n')]} "
                  f"({tot[(v, s, 'fell')]} falls, {tot[(v, s, 'low')]} low)"
                  for v, s in cells if tot[(v, s, "miss")]]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("grids", nargs="*")
    ap.add_argument("--policy", default=None, help="the committed policy file the grids ran")
    ap.add_argument("--tag", default="", help="what the grids were for (e.g. 'held-out r2')")
    ap.add_argument("--machine", default="", help="where they ran (e.g. 'NVIDIA H200')")
    ap.add_argument("--selected", action="store_true",
                    help="the grids are the ones the policy was picked on (its count is biased)")
    ap.add_argument("--summary", action="store_true")
    a = ap.parse_intermixed_args()
    out = Path(a.out)
    entries = json.loads(out.read_text()) if out.exists() else []
    if a.grids:
        if a.policy is None:
            ap.error("--policy is needed with grid files")
        new = [dict(entry(Path(g), Path(a.policy), a.tag, a.machine), selected_on=a.selected)
               for g in a.grids]
        names = {(e["tag"], e["file"]) for e in new}
        entries = [e for e in entries if (e["tag"], e["file"]) not in names] + new
        atomic_write_text(out, "[\n" + ",\n".join(json.dumps(e) for e in entries) + "\n]\n")
    if a.summary:
        print(summary(entries))
    return 0


if __name__ == "__main__":
    sys.exit(main())
