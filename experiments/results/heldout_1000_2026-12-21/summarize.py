"""Accepted runs per policy and draw, and the shipped policy's misses per grid cell over its
draws, from this folder's grid JSONs (``{backend}_{policy}_draw{D}_seeds{N}.json``, ``policy``
the policy file's folder and stem, as ``experiments/gpu_eval.sh`` names them); also writes
``at_scale.json`` (per file: backend, draw, accepted, runs, the policy file and its sha256, for
``experiments/robustness.py``'s report):

    python experiments/results/heldout_1000_2026-12-21/summarize.py [FOLDER]
"""

import collections
import hashlib
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def policy_file(name: str) -> Path:
    """``checkpoints_latency_8ms`` -> checkpoints/latency_8ms.npz, ``knot_es_..._base_x`` ->
    experiments/results/knot_es_.../base_x.npz: the split of the name at an underscore that
    names an existing file."""
    for i in [m.start() for m in re.finditer("_", name)]:
        for top in (ROOT, ROOT / "experiments" / "results"):
            f = top / name[:i] / f"{name[i + 1:]}.npz"
            if f.exists():
                return f
    raise SystemExit(f"no policy file for {name!r}")

here = Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent)
runs = collections.defaultdict(dict)  # (backend, policy) -> draw -> runs
for f in sorted(here.glob("*_draw*_seeds*.json")):
    m = re.match(r"(cpu|mjx)_(.+)_draw(\d+)_seeds\d+\.json", f.name)
    runs[(m[1], m[2])][int(m[3])] = json.loads(f.read_text())
entries = []
for (be, pol), by in sorted(runs.items()):
    f = policy_file(pol)
    sha = hashlib.sha256(f.read_bytes()).hexdigest()
    for d, rs in sorted(by.items()):
        entries.append({"backend": be, "draw_seed": d, "accepted": sum(r["accepted"] for r in rs),
                        "runs": len(rs), "policy": str(f.relative_to(ROOT)), "sha256": sha})
(here / "at_scale.json").write_text(json.dumps(entries, indent=1) + "\n")
draws = sorted({d for by in runs.values() for d in by})
print("| backend | policy | " + " | ".join(f"draw {d}" for d in draws) + " | all |")
print("|---" * (3 + len(draws)) + "|")
for (be, pol), by in sorted(runs.items()):
    cells = [f"{sum(r['accepted'] for r in by[d])} / {len(by[d])}" if d in by else ""
             for d in draws]
    n = sum(len(v) for v in by.values())
    acc = sum(r["accepted"] for v in by.values() for r in v)
    print(f"| {be} | {pol} | " + " | ".join(cells) + f" | {acc} / {n} ({100 * acc / n:.1f} %) |")
for key in sorted(runs):
    if key[0] != "mjx" or key[1] not in ("checkpoints_latency_8ms",
                                         "knot_es_2026-12-21c_base_latency_8ms"):
        continue
    allr = [r for v in runs[key].values() for r in v]
    miss = collections.Counter((r["speed_cmd"], r["slope_deg"]) for r in allr if not r["accepted"])
    fell = collections.Counter((r["speed_cmd"], r["slope_deg"]) for r in allr if r["fell"])
    low = collections.Counter((r["speed_cmd"], r["slope_deg"]) for r in allr
                              if not r["accepted"] and r["friction"] < 0.7)
    n = collections.Counter((r["speed_cmd"], r["slope_deg"]) for r in allr)
    print(f"\n{key[1]} ({key[0]}, {len(allr)} runs): misses per cell (falls, friction < 0.7)")
    for c, k in sorted(miss.items(), key=lambda x: -x[1]):
        print(f"  {c[0]:.1f} m/s {c[1]:+.0f} deg: {k} of {n[c]} ({fell[c]} falls, {low[c]} low)")
