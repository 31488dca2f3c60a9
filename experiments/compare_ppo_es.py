"""PPO beside ES on the same grid (issue 11): one row per method in
``experiments/results/ppo_vs_es.{json,md}``.

Both optimisers start from the same base policy and tune on the same speed x slope grid with a
similar budget; every policy is then evaluated the same way: the MJX environment of
:mod:`mjx_walk.env` (a zero residual for descriptive policies), every grid cell from a walking
start, ``--eval-s`` seconds, no push. Methods:

* ``base``: the starting policy itself (no tuning);
* ``es``: ``train_es`` (evosax CMA-ES, the project's ES) from the base on the grid;
* ``ppo``: ``train_ppo`` (Brax PPO, an MLP residual over the base) on the grid;
* ``es_shipped`` (optional, ``--shipped``): checkpoints/default.npz, the ES campaign's policy,
  with the campaign's own cost from its metadata;
* ``ppo_over_shipped`` (optional, ``--ppo-run DIR``): a finished train-ppo run whose base is the
  shipped policy (e.g. the GPU run).

On the 2-core CPU this runs a CPU-sized sub-grid (the default); on one GPU pass the full grid
(``--speeds 0.2:2.0:0.2 --slopes -10:10:5``) and larger budgets, in resumable chunks
(``--time-budget``; run folders under ``--runs`` are resumed). The JSON says which device ran it.

    python experiments/compare_ppo_es.py            # CPU sub-grid, ~15 min on 2 cores
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CAVEATS = [
    "Caveats: speed error, stance knee and CoT are means over the cells each method walked (not "
    "the same cells). PPO's policy is its best segment by evaluation return on these same cells "
    "(optimistic: its per-segment returns are in runs/compare_ppo_es/ppo/metrics.csv and swing "
    "widely); ES's best candidate is chosen by its training fitness on the same cells (2 seeds, "
    "one pushed). Wall times include compiling (PPO: about 4 min of its 615 s) on a CPU shared "
    "with two other jobs. es_shipped's cost is only the last stage of its campaign.",
]
RESULTS = ROOT / "experiments" / "results"


def device_name() -> str:
    """The machine in words (accelerator if any, else the CPU)."""
    import jax

    d = jax.devices()[0]
    if d.platform != "cpu":
        return f"{d.device_kind} ({d.platform})"
    from mjx_walk import host

    return f"{host.cpu_description()} (no GPU), MJX on CPU"


def evaluate(cfg_ppo: dict, base: dict, weights: dict | None) -> dict:
    """Evaluation row of one policy (base + MLP weights, or base alone)."""
    from mjx_walk import env as walk_env
    from mjx_walk.optim import ppo

    ev = ppo.Evaluator(cfg_ppo, base)
    w = weights if weights is not None else walk_env.zero_policy(
        tuple(cfg_ppo["ppo"]["policy_hidden"]))
    out = ev(w)
    row = ppo.summary_row(out)
    cells = {}
    for i in range(out["return"].size):
        key = (float(out["speed_cmd"][i]), float(np.rad2deg(out["slope"][i])))
        cells[key] = cells.get(key, True) and not bool(out["fell"][i])
    row["cells_walked"] = int(sum(cells.values()))
    row["cells_total"] = len(cells)
    row["per_cell"] = [{"speed": k[0], "slope_deg": round(k[1], 3), "walked": v}
                       for k, v in cells.items()]
    return row


def train_rows(a, cfg_p: dict, base: dict, speeds: list, slopes: list, runs: Path, add) -> None:
    """Train ES and PPO from ``base`` on the grid (resumable run folders) and add their rows."""
    from mjx_walk import policy_io
    from mjx_walk.optim import es, ppo
    from mjx_walk.residual import MLP

    cfg_e = es.resolve_config("quick")
    cfg_e.update(speeds=speeds, slopes_deg=slopes, generations=a.es_generations,
                 popsize=a.es_popsize, duration=a.eval_s, seeds=2, push_force=[0.0, 60.0],
                 push_start=2.0, start=["walking", "walking"])
    t0 = time.perf_counter()
    r_es = es.train_es(runs / "es", config=cfg_e, seed=0, resume=True, progress=False,
                       base=base, time_budget_s=a.time_budget)
    wall_es = r_es["wall_s"] if r_es["wall_s"] else time.perf_counter() - t0
    add("es", f"evosax CMA-ES, {r_es['generations']} generations x {a.es_popsize} candidates "
        f"on the grid (2 seeds per cell, one pushed), from {a.base}",
        evaluate(cfg_p, r_es["params"], None), r_es["env_steps"] // 2, r_es["env_steps"],
        wall_es)

    # --- PPO on the grid ----------------------------------------------------------------------
    r_p = ppo.train_ppo(runs / "ppo", config=cfg_p, seed=0, resume=True, progress=False,
                        time_budget_s=a.time_budget)
    pb, pm, _ = policy_io.load_policy(runs / "ppo" / "policy.npz")
    mlp = MLP(pm["mlp"])
    w = {"w": mlp.weights, "mean": mlp.obs_mean, "std": mlp.obs_std}
    w = {"w": [(x.astype(np.float32), y.astype(np.float32)) for x, y in w["w"]],
         "mean": w["mean"].astype(np.float32), "std": w["std"].astype(np.float32)}
    add("ppo", f"brax PPO, residual MLP {cfg_p['ppo']['policy_hidden']} over {a.base}, "
        f"{r_p['segments']} segments, best segment by eval return",
        evaluate(cfg_p, pb, w), r_p["env_steps"], 2 * r_p["env_steps"],
        float(r_p["rows"][-1]["wall_s"]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speeds", default="0.6,1.0,1.4,1.8", help="comma list, m/s")
    ap.add_argument("--slopes", default="-10,0,10", help="comma list, deg")
    ap.add_argument("--base", default="default", help="'default' (hand-set) or 'shipped'")
    ap.add_argument("--eval-s", type=float, default=4.0)
    ap.add_argument("--ppo-segments", type=int, default=4)
    ap.add_argument("--ppo-steps", type=int, default=98_304, help="env steps per segment")
    ap.add_argument("--es-generations", type=int, default=6)
    ap.add_argument("--es-popsize", type=int, default=8)
    ap.add_argument("--num-envs", type=int, default=32)
    ap.add_argument("--runs", default=str(ROOT / "runs" / "compare_ppo_es"))
    ap.add_argument("--shipped", action="store_true", help="add the shipped ES policy's row")
    ap.add_argument("--ppo-run", default=None, help="add a finished train-ppo run's row")
    ap.add_argument("--no-train", action="store_true",
                    help="skip the es and ppo training rows (e.g. to evaluate a GPU --ppo-run)")
    ap.add_argument("--time-budget", type=float, default=None, help="per training call, s")
    ap.add_argument("--out", default=str(RESULTS / "ppo_vs_es"))
    a = ap.parse_args(argv)

    from mjx_walk import params as P
    from mjx_walk import policy_io
    from mjx_walk.optim import ppo

    speeds = [float(x) for x in a.speeds.split(",")]
    slopes = [float(x) for x in a.slopes.split(",")]
    runs = Path(a.runs)
    from mjx_walk.model import RobotSpec

    n_eval = int(round(a.eval_s / RobotSpec().control_dt))
    dev = device_name()

    cfg_p = ppo.default_config(quick=True)
    cfg_p["base"] = a.base
    cfg_p["env"].update(speeds=speeds, slopes_deg=slopes, episode_length=n_eval,
                        push_prob=0.25)
    cfg_p["segments"] = a.ppo_segments
    cfg_p["timesteps_per_segment"] = a.ppo_steps
    cfg_p["ppo"]["num_envs"] = a.num_envs
    cfg_p["ppo"]["batch_size"] = a.num_envs  # batch x minibatches must be a multiple of it
    cfg_p["eval"].update(speeds=speeds, slopes_deg=slopes, push_force=[0.0])
    ppo.validate(cfg_p)
    base = ppo.base_params(cfg_p)
    rows = []

    def add(method, note, ev, env_steps, physics_steps, wall_s):
        r = {"method": method, "cells_walked": ev["cells_walked"],
             "cells_total": ev["cells_total"], "env_steps": env_steps,
             "physics_steps": physics_steps, "wall_s": round(float(wall_s), 1), "device": dev,
             "speed_error": ev["speed_error"], "stance_knee_deg": ev["stance_knee_deg"],
             "cost_of_transport": ev["cost_of_transport"], "eval_return": ev["eval_return"],
             "note": note, "per_cell": ev["per_cell"]}
        rows.append(r)
        print(json.dumps({k: v for k, v in r.items() if k != "per_cell"}), flush=True)

    add("base", f"the starting policy ({a.base}), untuned", evaluate(cfg_p, base, None), 0, 0,
        0.0)

    from mjx_walk.residual import MLP

    if not a.no_train:
        train_rows(a, cfg_p, base, speeds, slopes, runs, add)
    if a.shipped:
        sb, sm, _ = policy_io.load_policy(policy_io.SHIPPED)
        note = sm.get("note", "")
        add("es_shipped", "checkpoints/default.npz (CPU ES campaign; cost of its last stage "
            "only, from its metadata: " + note[-80:] + ")", evaluate(cfg_p, sb, None),
            40_500_000, 81_000_000, 3291.0)
    if a.ppo_run:
        pb, pm, _ = policy_io.load_policy(Path(a.ppo_run) / "policy.npz")
        mlp = MLP(pm["mlp"])
        w = {"w": [(x.astype(np.float32), y.astype(np.float32)) for x, y in mlp.weights],
             "mean": mlp.obs_mean.astype(np.float32), "std": mlp.obs_std.astype(np.float32)}
        import csv

        with open(Path(a.ppo_run) / "metrics.csv") as f:
            last = list(csv.DictReader(f))[-1]
        add("ppo_run", f"train-ppo run {a.ppo_run}", evaluate(cfg_p, pb, w),
            int(float(last["env_steps"])), 2 * int(float(last["env_steps"])),
            float(last["wall_s"]))

    out = {"grid": {"speeds": speeds, "slopes_deg": slopes}, "eval_s": a.eval_s,
           "evaluation": "MJX WalkEnv, walking start, no push, one episode per cell; a cell is "
                         "walked if it did not fall", "device": dev, "rows": rows,
           "sub_grid": len(speeds) * len(slopes) < P.NV * 5,
           "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    base_out = Path(a.out)
    policy_io.atomic_write_text(base_out.with_suffix(".json"), json.dumps(out, indent=1))
    lines = [f"# PPO beside ES ({'CPU sub-grid' if out['sub_grid'] else 'full grid'})", "",
             f"Grid: speeds {speeds} m/s x slopes {slopes} deg; evaluation {a.eval_s} s per "
             f"cell in the MJX env, walking start, no push. Device: {dev}.", "",
             "| method | cells walked | env steps (4 ms) | wall s | speed error | stance knee "
             "deg | CoT | eval return |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['cells_walked']}/{r['cells_total']} | "
                     f"{r['env_steps']:,} | {r['wall_s']:.0f} | {r['speed_error']:.3f} | "
                     f"{r['stance_knee_deg']:.1f} | {r['cost_of_transport']:.3f} | "
                     f"{r['eval_return']:.3f} |")
    lines += ["", *[f"- **{r['method']}**: {r['note']}" for r in rows], "", *CAVEATS, ""]
    policy_io.atomic_write_text(base_out.with_suffix(".md"), "\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
