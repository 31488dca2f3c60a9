"""The grid campaign behind the shipped policy (issue 10): regional CMA-ES over the paper's whole
speed x slope grid, in resumable chunks.

One CMA-ES per grid speed (``regions: "speed"``), all of them in one vmapped call per generation:
10 speeds x population x (5 slopes x 4 seeds) episodes (see the ``grid_regions`` preset of
:mod:`mjx_walk.optim.es`). Each chunk runs ``--time-budget`` seconds and stops after a checkpoint;
``--resume`` continues exactly. ``--pack FILE.tgz`` packs the run folder into one archive (for the
GPU machine: carry it into the next call, ``--unpack`` it, resume).

    python experiments/grid_campaign.py --out runs/grid_campaign --time-budget 420 [--resume]
        [--preset grid_regions|robust_regions] [--base checkpoints/default.npz] [--popsize 64]
        [--pack OUT.tgz] [--unpack IN.tgz]

On a 2-core CPU the same campaign runs with a smaller population (``--popsize 8``) and shorter
chunks in the background; the machine that ran each chunk is recorded in ``chunks.jsonl``.
"""

import argparse
import json
import subprocess
import tarfile
import time
from pathlib import Path

from mjx_walk import policy_io
from mjx_walk.optim import es


def device_name() -> str:
    import jax

    d = jax.devices()[0]
    if d.platform == "gpu":
        return f"{d.device_kind} x{len(jax.devices())}"
    from mjx_walk import host

    return f"{host.cpu_description()} CPU ({jax.device_count()} JAX device)"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="runs/grid_campaign")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--time-budget", type=float, default=None)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--preset", default="grid_regions",
                    help="es preset: grid_regions (nominal) or robust_regions (issue 13: varied "
                         "mass, friction, delay, observation noise in the fitness)")
    ap.add_argument("--base", default=None, help="policy .npz to start from (default: shipped)")
    ap.add_argument("--popsize", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--generations", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=JSON",
                    help="override a config key, e.g. --set seeds=2 --set 'push_force=[0,40]'")
    ap.add_argument("--pack", default=None, help="write the run folder to this .tgz at the end")
    ap.add_argument("--unpack", default=None, help="unpack this .tgz (a packed run) first")
    a = ap.parse_args()
    out = Path(a.out)
    if a.unpack and Path(a.unpack).exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        with tarfile.open(a.unpack) as t:
            t.extractall(out.parent, filter="data")
    cfg = es.resolve_config(a.preset)
    for k in ("popsize", "duration", "generations"):
        if getattr(a, k) is not None:
            cfg[k] = getattr(a, k)
    for kv in a.set:
        k, _, v = kv.partition("=")
        if k not in cfg and k not in es.KNOT_KEYS:
            raise SystemExit(f"--set: unknown config key {k!r}")
        cfg[k] = json.loads(v)
    cfg = es.validate(cfg)
    resume = a.resume and (out / "checkpoints").exists()
    if resume:  # a resumed chunk keeps the run's own config
        cfg = json.loads((out / "config.json").read_text())["config"]
        if a.generations is not None:
            cfg["generations"] = a.generations
    base = policy_io.load_policy(a.base)[0] if a.base else None
    t0 = time.perf_counter()
    r = es.train_es(out, config=cfg, seed=a.seed, resume=resume, time_budget_s=a.time_budget,
                    base=base, progress=False)
    rec = {k: r[k] for k in ("fitness_best", "generations", "env_steps")}
    rec.update(chunk_wall_s=round(time.perf_counter() - t0, 1), device=device_name(),
               popsize=cfg["popsize"], regions=len(es.region_labels(cfg)) or 1,
               date=time.strftime("%Y-%m-%d %H:%M:%S"))
    with open(out / "chunks.jsonl", "a") as f:
        f.write(json.dumps(rec) + "\n")
    print(json.dumps(rec))
    if a.pack:
        with tarfile.open(a.pack, "w:gz") as t:
            t.add(out, arcname=out.name)
        subprocess.run(["ls", "-la", a.pack], check=False)


if __name__ == "__main__":
    main()
