"""The evidence for the grid claim: a policy over the paper's whole grid, 20 s runs from rest and
from a walking start, seeds 0, 1, 2, in plain MuJoCo (CPU) and in MJX; plus every off-grid point
of the 0.1 m/s x 2.5 deg lattice (CPU, seed 0, both starts).

    python experiments/grid_results.py [--policy checkpoints/default.npz]
        [--out experiments/results] [--backends cpu,mjx] [--duration 20]

Writes ``OUT/grid.json`` ({policy, machine, runs: {cpu: [...], mjx: [...]}, off_grid: [...],
summary}), ``OUT/grid.md`` (the README's results table) and ``OUT/grid.png`` (heat maps of the CPU
runs). A run is accepted (:func:`mjx_walk.metrics.acceptance`) when it does not fall, its mean
speed over the last 5 s is within 10 % of the command, its mean stance-knee flexion is at most
10 deg and its cadence over the last 5 s at most 2.5 steps/s.
"""

import argparse
from pathlib import Path

import numpy as np

from mjx_walk import cli, evaluate, host, report
from mjx_walk.metrics import SPEED_TOL, acceptance, speed_error
from mjx_walk.policy_io import atomic_write_text
from mjx_walk.scenario import parse_range

ROOT = Path(__file__).resolve().parent.parent


def off_grid_ranges(speeds: str, slopes: str) -> list[tuple[str, str]]:
    """(speeds, slopes) ranges covering every point of the half-step lattice of the grid
    ``speeds`` x ``slopes`` (START:STOP:STEP each) that is not a grid point: the half-way
    speeds at every lattice slope, and the grid speeds at the half-way slopes."""
    v, s = parse_range(speeds), parse_range(slopes)
    dv, ds = v[1] - v[0], s[1] - s[0]
    return [(f"{v[0] + dv / 2:g}:{v[-1] - dv / 2:g}:{dv:g}", f"{s[0]:g}:{s[-1]:g}:{ds / 2:g}"),
            (speeds, f"{s[0] + ds / 2:g}:{s[-1] - ds / 2:g}:{ds:g}")]


def run_grid(policy: str, backend: str, speeds: str, slopes: str, duration: float, start: str,
             seeds: int) -> list[dict]:
    runs = cli.grid_runs(["--policy", policy, "--backend", backend, f"--speeds={speeds}",
                          f"--slopes={slopes}", "--duration", str(duration), "--start", start,
                          "--seeds", str(seeds)])
    n = evaluate.summarize(runs)
    print(f"{n['accepted']}/{n['runs']} accepted ({backend}: {speeds} m/s x {slopes} deg)")
    return runs


def summarize(runs: list[dict]) -> dict:
    flat = [r for r in runs if r["slope_deg"] == 0.0 and not r["fell"]]
    by_speed = {}
    for r in flat:
        by_speed.setdefault(r["speed_cmd"], []).append(r["mean_step_length_m"])
    lengths = [float(np.mean(by_speed[v])) for v in sorted(by_speed)]
    return {
        "runs": len(runs),
        "accepted": int(sum(acceptance(r) for r in runs)),
        "fell": int(sum(r["fell"] for r in runs)),
        "within_10pct": int(sum((not r["fell"]) and speed_error(np, r["mean_speed"], r["speed_cmd"])
                                <= SPEED_TOL for r in runs)),
        "max_stance_knee_deg": max(r["mean_stance_knee_deg"] for r in runs),
        "max_cadence": max(r["cadence_steps_per_s"] for r in runs),
        "flat_step_length_by_speed": dict(zip([f"{v:g}" for v in sorted(by_speed)], lengths,
                                              strict=True)),
        "flat_step_length_rises": bool(np.all(np.diff(lengths) > 0)) if lengths else False,
    }


def paper_claims(policy: str) -> dict:
    """The demo's claims with this policy: 60 s at 0.65 m/s from rest in plain MuJoCo and in MJX,
    and the paper's 100 N x 0.2 s push at 5 s (plain MuJoCo)."""
    from mjx_walk import cpu, metrics, policy_io, rollout, scenario

    p = policy_io.load_policy(policy)[0]
    runner = cpu.Runner()
    scn = scenario.make(0.65, 0.0, None, "rest", 0)
    c, _ = cpu.replay_json(runner, p, scn, 60.0, policy=policy)
    s, acc, _ = rollout.replay(p, scn, 60.0)
    m = metrics.to_json(s, acc, scn, duration=60.0, backend="mjx", controller="descriptive",
                        policy=policy, wall_s=0.0)
    push, _ = cpu.replay_json(runner, p, scenario.make(0.65, 0.0, (100.0, 0.2, 5.0), "rest", 0),
                              12.0, policy=policy)
    keep = ("fell", "mean_speed", "steps", "steps_to_speed", "mean_stance_knee_deg",
            "cost_of_transport", "cadence_steps_per_s", "mean_step_length_m")
    return {"rest_0.65_60s_cpu": {k: c[k] for k in keep},
            "rest_0.65_60s_mjx": {k: m[k] for k in keep},
            "push_100N_0.2s_at_5s_cpu": dict({k: push[k] for k in keep}, push=push["push"])}


def table(runs: list[dict]) -> str:
    return "\n".join(report.grid_table(runs))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", default=str(ROOT / "checkpoints" / "default.npz"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"))
    ap.add_argument("--backends", default="cpu,mjx")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--speeds", default="0.2:2.0:0.2")
    ap.add_argument("--slopes", default="-10:10:5")
    ap.add_argument("--seeds", type=int, default=3)
    a = ap.parse_args()
    out = Path(a.out)
    runs = {b: run_grid(a.policy, b, a.speeds, a.slopes, a.duration, "both", a.seeds)
            for b in a.backends.split(",")}
    off_ranges = off_grid_ranges(a.speeds, a.slopes)
    off = [r for v, s in off_ranges for r in run_grid(a.policy, "cpu", v, s, a.duration, "both", 1)]
    claims = paper_claims(a.policy)
    import jax

    res = {
        "policy": str(Path(a.policy).relative_to(ROOT)) if Path(a.policy).is_relative_to(ROOT)
        else a.policy,
        "machine": f"{host.cpu_description()}, {jax.devices()[0].device_kind}",
        "duration_s": a.duration, "starts": ["rest", "walking"], "seeds": a.seeds,
        "acceptance": "no fall; mean speed over the last 5 s within 10 % of the command; mean "
                      "stance-knee flexion <= 10 deg; cadence over the last 5 s <= 2.5 steps/s",
        "summary": {b: summarize(r) for b, r in runs.items()} | {"off_grid": summarize(off)},
        "paper_claims": claims,
        "runs": runs,
        "off_grid": off,
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "grid.json", report.dumps(res) + "\n")
    md = [f"# Grid results: `{res['policy']}`", "",
          f"{a.duration:g} s runs from rest and from a walking start, seeds 0..{a.seeds - 1}; "
          f"accepted = {res['acceptance']}.", ""]
    for b, r in runs.items():
        s = res["summary"][b]
        md += [f"## {b}: {s['accepted']}/{s['runs']} runs accepted ({s['fell']} falls, "
               f"{s['within_10pct']} within 10 %)", "", table(r), ""]
    s = res["summary"]["off_grid"]
    md += ["## off the grid (CPU, seed 0; speeds x slopes "
           + ", ".join(f"{sp} x {sl}" for sp, sl in off_ranges) + "): "
           f"{s['accepted']}/{s['runs']} accepted ({s['fell']} falls)", "", table(off), ""]
    atomic_write_text(out / "grid.md", "\n".join(md))
    from mjx_walk import plots

    plots.grid_heatmap(runs.get("cpu") or next(iter(runs.values())), out / "grid.png")
    print("\n".join(md))


if __name__ == "__main__":
    main()
