"""Two policies on one speed x slope grid, side by side: runs accepted (%) and worst speed error
(%) for policy A, policy B and B - A.

    python experiments/compare_grids.py POLICY_A POLICY_B --out compare.png
        [--speeds 0.2:2.0:0.2] [--slopes -10:10:5] [--duration S] [--start walking|rest|both]
        [--seeds N] [--backend cpu|mjx] [--workers N] [--keep-json DIR]

POLICY_A / POLICY_B are policy files (``.npz``: each is run through ``mjx-walk grid --json``) or
the ``--json`` output of an earlier ``mjx-walk grid`` (``.json``: drawn as it is). Grid flags not
given take ``mjx-walk grid``'s defaults, except ``--backend`` (cpu here).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mjx_walk import cli, plots, policy_io
from mjx_walk.metrics import acceptance

GRID_FLAGS = ("speeds", "slopes", "duration", "start", "seeds", "backend", "workers")


def grid_cells(policy: str, a: argparse.Namespace, keep: Path | None, tag: str) -> list[dict]:
    """The per-run objects of ``mjx-walk grid`` for one policy (or a saved grid JSON)."""
    if policy.endswith(".json"):
        return json.loads(Path(policy).read_text())
    flags = ["--policy", policy]
    for k in GRID_FLAGS:
        v = getattr(a, k)
        if v is not None:
            flags.append(f"--{k}={v}")  # '=' keeps negative ranges (--slopes=-10:10:5) whole
    print(f"[{tag}] mjx-walk grid {' '.join(flags)}", flush=True)
    try:
        runs = cli.grid_runs(flags)
    except cli.UsageError as e:
        sys.exit(f"error: {e}")
    if keep:
        policy_io.atomic_write_text(keep / f"grid_{tag}.json", json.dumps(runs, indent=1))
    return runs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy_a")
    ap.add_argument("policy_b")
    ap.add_argument("--out", required=True, help="figure (.png)")
    ap.add_argument("--speeds", default=None)
    ap.add_argument("--slopes", default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--start", choices=("rest", "walking", "both"), default=None)
    ap.add_argument("--seeds", type=int, default=None)
    ap.add_argument("--backend", choices=("cpu", "mjx"), default="cpu")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--keep-json", default=None, help="folder for the two grids' JSON")
    a = ap.parse_args(argv)
    keep = Path(a.keep_json) if a.keep_json else None
    if keep:
        keep.mkdir(parents=True, exist_ok=True)
    cells = [grid_cells(pol, a, keep, tag) for pol, tag in ((a.policy_a, "A"), (a.policy_b, "B"))]
    labels = (Path(a.policy_a).name, Path(a.policy_b).name)
    try:
        plots.grid_compare(cells[0], cells[1], labels, a.out)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for lab, c in zip(labels, cells, strict=True):
        ok = sum(bool(acceptance(r)) for r in c)
        print(f"{lab}: {ok}/{len(c)} runs accepted")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
