"""What a fresh process spends compiling: one ``mjx-walk`` command run in new processes that share
one persistent compilation cache (the first fills it, the next ones load from it).

    python experiments/fresh_compile.py [--runs 2] [--cache DIR] [--out FILE.json] -- COMMAND...
    e.g. python experiments/fresh_compile.py --out experiments/results/fresh_compile.json -- \
        grid --backend mjx --policy checkpoints/fast.npz --start both --seeds 3 --duration 20

Each run records its process wall and JAX's own compile events (``jax.monitoring``: tracing,
lowering to MLIR, XLA backend compile, persistent-cache retrieval and the compile time it saved),
summed over every program the command compiled; ``compile_s`` is tracing + lowering + backend
compile + cache retrieval. ``--out FILE.json`` holds a list, one record per command (its runs
and the machine): this command's record is added, or replaces the one of the same command.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import collections, json, sys, time
t0 = time.perf_counter()
import jax
D, N = collections.defaultdict(float), collections.Counter()
def on(e, s, **k):
    D[e] += s; N[e] += 1
jax.monitoring.register_event_duration_secs_listener(on)
from mjx_walk import cli
rc = cli.main(sys.argv[1:])
ev = {k.rsplit("/", 1)[-1]: [round(v, 2), N[k]] for k, v in D.items() if v > 0.05}
print("FRESH_COMPILE " + json.dumps({"rc": rc, "wall_s": round(time.perf_counter() - t0, 2),
                                     "events": ev}), flush=True)
"""
PARTS = ("jaxpr_trace_duration", "jaxpr_to_mlir_module_duration", "backend_compile_duration",
         "cache_retrieval_time_sec")


def one(cmd: list[str], env: dict) -> dict:
    p = subprocess.run([sys.executable, "-c", CHILD, *cmd], env=env, capture_output=True,
                       text=True)
    lines = [x for x in p.stdout.splitlines() if x.startswith("FRESH_COMPILE ")]
    if not lines:
        raise SystemExit(f"error: the command failed (rc {p.returncode}): "
                         f"{(p.stderr.strip().splitlines() or ['?'])[-1]}")
    r = json.loads(lines[-1].split(" ", 1)[1])
    r["compile_s"] = round(sum(r["events"].get(k, [0.0])[0] for k in PARTS), 2)
    return r


def main() -> None:
    argv = sys.argv[1:]
    if "--" not in argv:
        raise SystemExit("error: usage: fresh_compile.py [options] -- COMMAND...")
    i = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--cache", default=None, help="cache folder (default: a new empty one)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv[:i])
    cmd = argv[i + 1:]
    cache = a.cache or tempfile.mkdtemp(prefix="jaxcache_")
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=cache)
    from mjx_walk import host

    runs = []
    for k in range(a.runs):
        r = one(cmd, env)
        print(f"run {k + 1}: wall {r['wall_s']} s, compile {r['compile_s']} s", flush=True)
        runs.append(r)
    rec = {"command": ["mjx-walk", *cmd], "runs": runs, "device": host.device_description()}
    if not a.out:
        print(json.dumps(rec, indent=1))
        return
    from mjx_walk.policy_io import atomic_write_text

    path = Path(a.out)
    old = json.loads(path.read_text()) if path.exists() else []
    recs = [r for r in old if r.get("command") != rec["command"]] + [rec]
    atomic_write_text(path, json.dumps(recs, indent=1) + "\n")


if __name__ == "__main__":
    main()
