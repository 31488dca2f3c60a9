"""Robustness beyond the paper, measured in plain MuJoCo on the CPU:

1. push-recovery basins (impulse x push phase) at three speeds, with the IP model's prediction;
2. the speed x slope grid under model and sensing variations, each alone at the ends of its
   range and all drawn at random per run (mass x0.85-1.15, friction 0.5-1.2, 8 ms actuation
   delay, 0.02 rad observation noise);
3. 60 s walks on every grid cell;
4. step-ups and step-downs of up to 5 cm at 0.6-1.2 m/s (``--terrain``, plain MuJoCo), and
   random kerbs and rough ground (each run its own) at 0.4-1.4 m/s from both starts;
5. the policy for a robot of known 8 ms actuation latency (``checkpoints/latency_8ms.npz``:
   its latency predictor, with the Smith term, set to 8 ms) under section 2's combined
   variation and under delays that are not its latency, and its at-scale counts
   (``experiments/results/at_scale.json``: thousands of MJX runs on a GPU, written by
   ``experiments/grid_counts.py`` from ``experiments/gpu_eval.sh`` grids).

    python experiments/robustness.py [--policy checkpoints/default.npz] [--out experiments/results]
        [--only basins,variations,long,terrain,terrain_random,latency] [--reuse] [--workers 2]
        [--latency-policy checkpoints/latency_8ms.npz]

Each section is saved as soon as it finishes under ``OUT/robustness_parts/`` (a local cache,
not committed); the sections outside ``--only`` are kept from there or from
``OUT/robustness.json``, and ``--reuse`` keeps the saved ones inside it too. Then
``OUT/robustness.json`` ({machine, policy, sections...}),
``robustness.md`` and figures ``robustness_basins.png``, ``robustness_variations.png``,
``robustness_long.png`` are (re)written from all saved sections (``--reuse`` with every section
saved: only the report and figures are rewritten). Every grid section calls
``mjx-walk grid --backend cpu``; ``robustness.json`` keeps :data:`RUN_KEYS` of each run.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from mjx_walk import cli, evaluate, host, report
from mjx_walk.metrics import acceptance
from mjx_walk.policy_io import atomic_write_text

ROOT = Path(__file__).resolve().parent.parent
SPEEDS = "0.2:2.0:0.2"
SLOPES = "-10:10:5"
BASIN_SPEEDS = (0.4, 0.65, 1.2)
# the combined variation, by its name in the report
ALL_FOUR = "all (mass 0.85-1.15, friction 0.5-1.2, 8 ms, noise 0.02)"
# One factor at a time at the ends of the ranges, then all of them at once.
VARIATIONS = {
    "nominal": [],
    "mass x0.85": ["--mass-scale", "0.85"],
    "mass x1.15": ["--mass-scale", "1.15"],
    "friction 0.5": ["--friction", "0.5"],
    "friction 1.2": ["--friction", "1.2"],
    "delay 4 ms": ["--delay-ms", "4"],
    "delay 8 ms": ["--delay-ms", "8"],
    "obs noise 0.02": ["--obs-noise", "0.02"],
    ALL_FOUR: [
        "--mass-scale", "0.85:1.15", "--friction", "0.5:1.2", "--delay-ms", "8",
        "--obs-noise", "0.02"],
    "all but delay (mass 0.85-1.15, friction 0.5-1.2, noise 0.02)": [
        "--mass-scale", "0.85:1.15", "--friction", "0.5:1.2", "--obs-noise", "0.02"],
}
VARIATION_DURATION = 10.0  # s: the acceptance window is the last 5 s
LATENCY_POLICY = "checkpoints/latency_8ms.npz"
# Committed counts of 1,000-run grids (MJX on a GPU, or the CPU runner) per policy and draw
# seed, with the sha256 of each policy's parameters (experiments/grid_counts.py)
AT_SCALE = (ROOT / "experiments" / "results" / "at_scale.json",)
# Per run, the keys that robustness.json keeps: what the report, its figures and a reader's check
# of a miss need (the rest of a run's keys: `mjx-walk grid --json`), the heat maps' cost of
# transport among them; the file stays small.
RUN_KEYS = ("speed_cmd", "slope_deg", "start", "seed", "fell", "fall_time_s", "steps",
            "mean_speed", "mean_stance_knee_deg", "cadence_steps_per_s", "cost_of_transport",
            "mass_scale", "friction", "delay_ms", "obs_noise", "terrain", "accepted")
HELD_OUT = "all, held-out draw (`--draw-seed 1`)"
HELD_OUT_3 = "all, held-out draws, 3 per cell (`--draw-seed 1 --seeds 3`, 150 runs)"
HELD_OUT_3B = "all, held-out draws, 3 per cell (`--draw-seed 2 --seeds 3`, 150 runs)"
LOW_FRICTION = "friction 0.55 (mass x1, 8 ms, noise 0.02): a stress test"
# The latency policy under the combined variation (its target), its own latency alone,
# and delays it was not set for (its predictor then mispredicts).
LATENCY_VARIATIONS = {
    ALL_FOUR: VARIATIONS[ALL_FOUR],
    # the same over three draws per cell (seeds 0-2; seeds 1 and 2 also start perturbed): the
    # first row is one draw per cell, and the knots were retuned where that draw failed
    "all, 3 draws per cell (150 runs)": [*VARIATIONS[ALL_FOUR], "--seeds", "3"],
    # held out: another draw of every run (no round of the knot ES saw these draws)
    HELD_OUT: [*VARIATIONS[ALL_FOUR], "--draw-seed", "1"],
    HELD_OUT_3: [*VARIATIONS[ALL_FOUR], "--seeds", "3", "--draw-seed", "1"],
    HELD_OUT_3B: [*VARIATIONS[ALL_FOUR], "--seeds", "3", "--draw-seed", "2"],
    # the low end of the friction range on every run: the knot ES's --friction stress draws
    LOW_FRICTION: ["--friction", "0.55", "--delay-ms", "8", "--obs-noise", "0.02"],
    "delay 8 ms": ["--delay-ms", "8"],
    "delay 4 ms (not its latency)": ["--delay-ms", "4"],
    "no delay (not its latency)": [],
}
LONG_DURATION = 60.0


def machine() -> str:
    return f"{host.cpu_description()}, no GPU (plain MuJoCo {mujoco_version()})"


def mujoco_version() -> str:
    import mujoco

    return mujoco.__version__


def run_grid(policy: str, extra: list[str], duration: float, workers: int) -> tuple[list, float]:
    """``mjx-walk grid --backend cpu`` on the full grid (walking start, seed 0): its runs."""
    flags = ["--policy", policy, "--backend", "cpu", f"--speeds={SPEEDS}", f"--slopes={SLOPES}",
             "--duration", str(duration), "--start", "walking", "--workers", str(workers),
             *extra]
    t0 = time.perf_counter()
    try:
        runs = cli.grid_runs(flags)
    except cli.UsageError as e:
        raise SystemExit(f"error: {e}") from None
    n = evaluate.summarize(runs)
    print(f"    {n['accepted']}/{n['runs']} accepted", flush=True)
    return runs, time.perf_counter() - t0


def _success(runs: list[dict]) -> dict:
    n = len(runs)
    ok = sum(acceptance(r) for r in runs)
    alive = sum(not r["fell"] for r in runs)
    return {"runs": n, "accepted": ok, "accepted_pct": 100.0 * ok / n, "no_fall": alive,
            "no_fall_pct": 100.0 * alive / n}


# ---- sections ----------------------------------------------------------------------------------
def section_basins(policy: str, workers: int) -> dict:
    from mjx_walk import basin
    from mjx_walk.policy_io import load_policy

    params = load_policy(policy)[0]
    out = []
    for v in BASIN_SPEEDS:
        step = 5.0 if v == 0.65 else 10.0
        spec = basin.BasinSpec(speed=v, impulses=tuple(np.round(np.arange(-60, 60.001, step), 6)))
        r = basin.measure(params, spec, backend="cpu", policy=policy, workers=workers)
        s = r["summary"]
        print(f"    basin {v} m/s: forward {s['forward_max_best_phase_ns']} N s at the best phase, "
              f"{s['forward_min_over_phases_ns']} at every phase; backward "
              f"{s['backward_min_over_phases_ns']} at every phase ({r['wall_s']:.0f} s)",
              flush=True)
        out.append(r)
    return {"basins": out}


def _variation_grids(policy: str, variations: dict, workers: int, label: str) -> dict:
    """The full grid of ``policy`` under each of ``variations`` (name -> grid flags)."""
    out = {}
    for name, extra in variations.items():
        print(f"  {label} {name}", flush=True)
        runs, wall = run_grid(policy, extra, VARIATION_DURATION, workers)
        out[name] = {"flags": extra, "duration_s": VARIATION_DURATION, "wall_s": wall,
                     "success": _success(runs), "runs": runs}
    return out


def section_variations(policy: str, workers: int) -> dict:
    return {"variations": _variation_grids(policy, VARIATIONS, workers, "variation")}


def section_long(policy: str, workers: int) -> dict:
    runs, wall = run_grid(policy, [], LONG_DURATION, workers)
    return {"long": {"duration_s": LONG_DURATION, "wall_s": wall, "success": _success(runs),
                     "runs": runs}}


TERRAINS = {
    "up 2 cm": "steps:0.02@2",
    "up 5 cm": "steps:0.05@2",
    "down 2 cm": "steps:-0.02@2",
    "down 5 cm": "steps:-0.05@2",
    "3 cm platform (up at 2 m, down at 3.5 m)": "steps:0.03@2,-0.03@3.5",
    "5 cm ditch (down at 2 m, up at 3 m)": "steps:-0.05@2,0.05@3",
    "stairs up 3 x 2 cm, 0.6 m apart": "steps:0.02@2,0.02@2.6,0.02@3.2",
    "stairs down 3 x 2 cm, 0.6 m apart": "steps:-0.02@2,-0.02@2.6,-0.02@3.2",
    "kerbs +-5 cm (random, a step every 0.8-1.6 m)": "kerbs:0.05",
    "rough ground, bumps 0-5 cm": "rough:0.05",
}
TERRAIN_SPEEDS = "0.6:1.2:0.2"
TERRAIN_DURATION = 12.0


def section_terrain(policy: str, workers: int) -> dict:
    out = {}
    for name, spec in TERRAINS.items():
        print(f"  terrain {name}", flush=True)
        runs, wall = run_grid(policy, ["--terrain", spec, "--speeds", TERRAIN_SPEEDS,
                                       "--slopes", "0"], TERRAIN_DURATION, workers)
        out[name] = {"terrain": spec, "duration_s": TERRAIN_DURATION, "wall_s": wall,
                     "success": _success(runs), "runs": runs}
    return {"terrain": out}


# Issue 44's measure of the controller on uneven ground: random sequences (each run its own
# ground, drawn from its start seed) at 0.4-1.4 m/s from both starts, 20 s.
TERRAIN_RANDOM = {"kerbs +-5 cm": "kerbs:0.05", "rough ground 0-5 cm": "rough:0.05"}
TERRAIN_RANDOM_FLAGS = ["--speeds", "0.4:1.4:0.2", "--slopes", "0", "--start", "both",
                        "--seeds", "17"]
TERRAIN_RANDOM_DURATION = 20.0


def section_terrain_random(policy: str, workers: int) -> dict:
    out = {}
    for name, spec in TERRAIN_RANDOM.items():
        print(f"  random terrain {name}", flush=True)
        runs, wall = run_grid(policy, ["--terrain", spec, *TERRAIN_RANDOM_FLAGS],
                              TERRAIN_RANDOM_DURATION, workers)
        out[name] = {"terrain": spec, "duration_s": TERRAIN_RANDOM_DURATION, "wall_s": wall,
                     "success": _success(runs), "runs": runs}
    return {"terrain_random": out}


def section_latency(policy: str, workers: int, latency_policy: str = LATENCY_POLICY) -> dict:
    """Section 5: ``latency_policy`` (not ``policy``) under :data:`LATENCY_VARIATIONS`."""
    out = _variation_grids(latency_policy, LATENCY_VARIATIONS, workers, "latency policy,")
    return {"latency": {"policy": latency_policy, "variations": out}}


SECTION_KEYS = {"basins": "basins", "variations": "variations", "long": "long",
                "terrain": "terrain", "terrain_random": "terrain_random", "latency": "latency"}
SECTIONS = {"basins": section_basins, "variations": section_variations, "long": section_long,
            "terrain": section_terrain, "terrain_random": section_terrain_random,
            "latency": section_latency}


# ---- report ------------------------------------------------------------------------------------
def _cell_table(runs: list[dict]) -> list[str]:
    speeds = sorted({r["speed_cmd"] for r in runs})
    slopes = sorted({r["slope_deg"] for r in runs})
    by = {(r["speed_cmd"], r["slope_deg"]): r for r in runs}
    lines = ["| slope \\ speed | " + " | ".join(f"{v:g}" for v in speeds) + " |",
             "|---" * (len(speeds) + 1) + "|"]
    for s in reversed(slopes):
        row = []
        for v in speeds:
            r = by.get((v, s))
            row.append("" if r is None else ("ok" if acceptance(r) else
                                             ("fell" if r["fell"] else f"{r['mean_speed']:.2f}")))
        lines.append(f"| {s:g} | " + " | ".join(row) + " |")
    return lines


def _success_table(head: str, grids: dict) -> list[str]:
    """Markdown rows: accepted, no fall and wall per grid of :func:`_variation_grids`."""
    rows = [f"| {head} | accepted | no fall | wall (s) |", "|---|---|---|---|"]
    for name, v in grids.items():
        s = v["success"]
        rows.append(f"| {name} | {s['accepted']}/{s['runs']} ({s['accepted_pct']:.0f} %) | "
                    f"{s['no_fall']}/{s['runs']} ({s['no_fall_pct']:.0f} %) | "
                    f"{v['wall_s']:.0f} |")
    return rows


def last_stage_line(policy: str) -> str:
    """What the policy's last ES stage was tuned under, from the config its file names."""
    from mjx_walk import policy_io

    path = policy_io.load_policy(policy)[1].get("config")
    try:
        cfg = json.loads(_committed_text(path))
    except (TypeError, OSError, ValueError):
        return "- The policy was not retuned for this report (its file names no ES config)."
    cfg = cfg.get("config", cfg)
    forces = [float(f) for f in cfg.get("push_force", [0.0])]
    dur, t0 = float(cfg.get("push_duration", 0.0)), float(cfg.get("push_start", 0.0))
    pushes = [f for f in forces if f]
    seen = (f"pushes of {', '.join(f'{f:+g} N' for f in pushes)} x {dur:g} s at {t0:g} s "
            f"({', '.join(f'{f * dur:+g} N s' for f in pushes)}; each on one of "
            f"{len(forces)} seeds)" if pushes else "no push")
    var = cfg.get("variation")
    rand = ("no model or sensing randomisation" if not var else "model and sensing "
            "randomisation (" + ", ".join(f"{k} {v}" for k, v in var.items() if k != "seeds")
            + ")")
    where = f"`{path}`" + ("" if (ROOT / path).exists() else ", in the git history")
    return (f"- The policy was not retuned for this report; its last ES stage ({where}) saw "
            f"{seen} and {rand}.")


def _committed_text(path: str) -> str:
    """The text of the repository file ``path``, or, where it was removed from the tree, of its
    last committed version (``git show``; the file named in an older policy's metadata)."""
    f = ROOT / path
    if f.exists():
        return f.read_text()
    rev = subprocess.run(["git", "rev-list", "-1", "HEAD", "--", path], cwd=ROOT,
                         capture_output=True, text=True).stdout.strip()
    for at in (rev, f"{rev}^") if rev else ():  # the last commit to touch it, or the one before
        p = subprocess.run(["git", "show", f"{at}:{path}"], cwd=ROOT, capture_output=True,
                           text=True)
        if p.returncode == 0:
            return p.stdout
    raise OSError(f"{path}: not in the tree or its history")


def params_sha256(path: str | Path) -> str:
    """sha256 of a policy file's parameters (names, shapes, values as float64), not of its bytes:
    a file re-saved with other metadata keeps it. The same digest as ``grid_counts.py``'s."""
    from mjx_walk.policy_io import load_policy

    params = load_policy(path)[0]
    h = hashlib.sha256()
    for k in sorted(params):
        a = np.ascontiguousarray(params[k], dtype=np.float64)
        h.update(f"{k}{a.shape};".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def at_scale_lines(policy: str) -> list[str]:
    """The report's lines on :data:`AT_SCALE` (every file of it that exists): per policy and
    backend, accepted runs per draw seed and in all, the section's ``policy`` first. A count is
    filed under the policy file it names; one whose parameters (``params_sha256``) that file
    no longer holds is marked so."""
    entries = [e for f in AT_SCALE if f.exists() for e in json.loads(f.read_text())]
    if not entries:
        return []

    @functools.cache  # one load per policy file, not per count
    def digest(path: str) -> str:
        return params_sha256(ROOT / path) if (ROOT / path).exists() else ""

    mine = digest(policy)
    groups: dict[tuple, list] = {}
    for e in entries:
        h = e["params_sha256"]
        key = (h != mine, e["policy"], h, h == digest(e["policy"]), e["backend"])
        groups.setdefault(key, []).append(e)
    lines = []
    for (other, pol, h, held, be), es in sorted(groups.items()):
        es = sorted(es, key=lambda e: e["draw_seed"])
        acc, n = sum(e["accepted"] for e in es), sum(e["runs"] for e in es)
        draws = ", ".join(f"{e['accepted']}/{e['runs']} (draw {e['draw_seed']}"
                          + (f", {e['seeds']}/cell" if e.get("seeds", 20) != 20 else "")
                          + (", picked on it" if e.get("selected_on") else "") + ")"
                          for e in es)
        who = f"`{pol}`" + ("" if held else f" as of parameters {h[:12]} (changed since)")
        who += "" if other else " (this section's policy)"
        where = ", ".join(sorted({e["machine"] for e in es if e.get("machine")}))
        where = ("MJX" if be == "mjx" else "CPU runner") + (f" on {where}" if where else "")
        lines.append(f"- {who}, {where}: {draws}; **{acc}/{n} ({100 * acc / n:.1f} %)**")
    return ["At scale: `mjx-walk grid` under all four, walking start, 10 s, 20 runs per cell "
            "unless noted (`--seeds 20`: 1,000 runs per draw seed, on draw seeds that no tuning "
            "step scored; 'picked on it': the draw that chose that policy, a selection's count), "
            "from "
            + ", ".join(f"`{f.relative_to(ROOT)}`" for f in AT_SCALE if f.exists()) + ":", "",
            *lines, ""]


def write_report(out: Path, data: dict) -> None:
    md = ["# Robustness of the shipped policies", "",
          f"Policy `{data['policy']}`; machine: {data['machine']}. Regenerate with "
          "`python experiments/robustness.py`. A run is *accepted* as on the paper's grid "
          "(no fall, mean speed of the last 5 s within 10 % of the command, stance knee <= 10 "
          "deg, cadence <= 2.5 steps/s).", ""]
    if data.get("basins"):
        md += ["## Push-recovery basins", "",
               "Walking start, the push is a 0.1 s horizontal force on the torso in the step that "
               "starts at the first touchdown after 4 s, at a phase of that step (the pushed runs "
               "are the push-free run up to the push); survived = no fall in 12 s. "
               "'Reach' at a phase = the largest impulse survived with every smaller impulse of "
               "the same sign survived too. The IP prediction (`ip_viable`) is the "
               "inverted-pendulum model of `mjx_walk.ip` with free step angle and push-off "
               "within its action bounds (`mjx_walk.basin.ip_viable`).", "",
               "| speed (m/s) | forward reach, best phase (N s) | forward reach, worst phase "
               "| backward reach, best phase | backward reach, worst phase | cells survived "
               "| IP viable | IP agrees | wall (s) |", "|---|---|---|---|---|---|---|---|---|"]
        for r in data["basins"]:
            s = r["summary"]
            md.append(f"| {r['speed_cmd']:g} | {s['forward_max_best_phase_ns']:g} (phase "
                      f"{s['best_phase_forward']:g}) | {s['forward_min_over_phases_ns']:g} | "
                      f"{s['backward_max_best_phase_ns']:g} | {s['backward_min_over_phases_ns']:g}"
                      f" | {100 * s['survived_fraction']:.0f} % | "
                      f"{100 * s['ip_viable_fraction']:.0f} % | {100 * s['ip_agreement']:.0f} % | "
                      f"{r['wall_s']:.0f} |")
        md += ["", "Targets at 0.65 m/s (the paper's 2 m/s = 60 N s claim): 60 N s forward at "
               "the best phase, >= 20 N s forward and backward at every phase.", "",
               "![basins](robustness_basins.png)", ""]
    if data.get("variations"):
        md += ["## Model and sensing variations", "",
               f"Full grid (speeds {SPEEDS} m/s x slopes {SLOPES} deg, walking start, seed 0, "
               f"{VARIATION_DURATION:g} s). Ranges are drawn uniformly per run.", "",
               *_success_table("variation", data["variations"])]
        md += ["", "Target: >= 95 % of cells under all four at once.", "",
               "![variations](robustness_variations.png)", ""]
    if data.get("long"):
        L = data["long"]
        s = L["success"]
        md += ["## 60 s walks", "",
               f"Every grid cell, walking start, {L['duration_s']:g} s: {s['accepted']}/"
               f"{s['runs']} accepted, {s['no_fall']}/{s['runs']} without a fall "
               f"({L['wall_s']:.0f} s wall). ok = accepted, fell, else the mean speed of the last "
               "5 s (m/s):", "", *_cell_table(L["runs"]), "", "![60 s](robustness_long.png)", ""]
    if data.get("terrain"):
        T = data["terrain"]
        speeds = sorted({r["speed_cmd"] for v in T.values() for r in v["runs"]})
        md += ["## Step terrain", "",
               f"Walking start on flat ground, {TERRAIN_DURATION:g} s; the ground steps at the "
               "given distances from the start (`--terrain`, a height field whose step faces are "
               "2 cm ramps; measured in plain MuJoCo; MJX runs the same ground, every terrain "
               "in one compiled batch). The controller "
               "is blind to the ground height; only contact sensing and the fall check measure "
               "from the local ground. ok = accepted, fell, else the mean speed of the last 5 s.",
               "", "| sequence | `--terrain` | " + " | ".join(f"{v:g} m/s" for v in speeds)
               + " | accepted | no fall |", "|---" * (len(speeds) + 4) + "|"]
        tot = ok_n = alive_n = 0
        for name, v in T.items():
            by = {r["speed_cmd"]: r for r in v["runs"]}
            cells = [("ok" if acceptance(by[s]) else "fell" if by[s]["fell"] else
                      f"{by[s]['mean_speed']:.2f}") for s in speeds]
            sc = v["success"]
            tot += sc["runs"]
            ok_n += sc["accepted"]
            alive_n += sc["no_fall"]
            md.append(f"| {name} | `{v['terrain']}` | " + " | ".join(cells)
                      + f" | {sc['accepted']}/{sc['runs']} | {sc['no_fall']}/{sc['runs']} |")
        md += ["", f"Overall: {ok_n}/{tot} accepted ({100 * ok_n / tot:.0f} %), {alive_n}/{tot} "
               "without a fall.", ""]
    else:
        md += ["## Step terrain", "", "Not measured in this report.", ""]
    if data.get("terrain_random"):
        R = data["terrain_random"]
        md += ["## Random uneven ground", "",
               f"Each run on its own ground (drawn from its start seed): "
               f"`{' '.join(TERRAIN_RANDOM_FLAGS)}`, {TERRAIN_RANDOM_DURATION:g} s, plain "
               "MuJoCo. kerbs: a step of uniform(-5, +5) cm every 0.8-1.6 m from 1 m on, the "
               "level within +-10 cm; rough: smooth bumps 0-5 cm (Playground's rough ground "
               "height). Issue 44's target for the shipped policy: >= 90 % of runs.", "",
               "| ground | `--terrain` | accepted | no fall | wall (s) |", "|---|---|---|---|---|"]
        for name, v in R.items():
            sc = v["success"]
            md.append(f"| {name} | `{v['terrain']}` | {sc['accepted']}/{sc['runs']} "
                      f"({sc['accepted_pct']:.0f} %) | {sc['no_fall']}/{sc['runs']} "
                      f"({sc['no_fall_pct']:.0f} %) | {v['wall_s']:.0f} |")
        md.append("")
    if data.get("latency"):
        L = data["latency"]
        md += ["## A policy for a robot of known latency (8 ms)", "",
               f"`{L['policy']}`: the shipped policy's tables with its joint loops softened and "
               "the latency predictor (`pred_lead` 8 ms, with the Smith term `pred_smith`: the "
               "prediction counts the torques commanded and not yet acting) set per speed knot, "
               "then knot cells retuned under the combined variation: coarse sweeps, CMA-ES a "
               "knot at a time in plain MuJoCo, then one CMA-ES per knot on a GPU, 120 MJX "
               "runs per candidate under all four (`mjx_walk.optim.es`, regions \"knot\", "
               "preset `latency_knots`), each speed row taken from the variant that accepted "
               "most on selection grids and graded on other draws (the steps and the scripts "
               "that did them by hand: `CHANGELOG.md`, `docs/history.md`; today each is a stage "
               "of `mjx-walk tune`). The robot's latency is a property of "
               "the robot: this policy is for a robot with 8 ms, the shipped one for a robot "
               "without. Same grid and acceptance as above.", "",
               *_success_table("condition", L["variations"])]
        md += ["", "Target: >= 95 % of cells under all four at once (the first row: one draw "
               "of the variation per cell; the second row: three draws per cell; the knot ES "
               "was aimed at cells these two rows failed, so the held-out rows, other draws "
               "of the same runs that no tuning scored, are the measure, though later knot "
               "rounds chose their knots from the held-out rows' misses). The friction row sets "
               "every run's friction to 0.55, the low end of the range: a third of the "
               "held-out runs have friction below 0.7 and half their misses are there "
               "(the swing foot lands moving forward and skids: `docs/history.md`). The "
               "measure of the target is the at-scale one "
               "below (thousands of runs on draws nothing chose): the rows above, 50-150 runs "
               "each, move by a few runs between draws.", "", *at_scale_lines(L["policy"])]
    md += ["## What this does not measure", "",
           "- Step terrain is measured here in plain MuJoCo only; MJX runs it as well (each "
           "environment its own ground in one compiled batch; `tests/test_robustness.py` "
           "checks that the two agree over a 3 cm step, stairs, kerbs and rough ground, to "
           "centimetres: their height-field collisions pick contacts differently), but no "
           "terrain sweep ran on MJX.",
           "- The actuation delay is applied in whole 4 ms control periods (`--delay-ms` is "
           "rounded), on top of the 2 ms by which both runners' kinematics already lag.",
           "- `ip_viable` is a level-ground point-mass model with an instantaneous push at the "
           "push's midpoint, mapped onto the IP's own steady step; it ignores double support, "
           "ankle torque and a backward step, which is where it disagrees with the robot.",
           last_stage_line(data["policy"]),
           ""]
    atomic_write_text(out / "robustness.md", "\n".join(md) + "\n")


def write_figures(out: Path, data: dict) -> None:
    from mjx_walk import plots, plots_basin

    if data.get("basins"):
        plots_basin.basins_figure(data["basins"], out / "robustness_basins.png")
    if data.get("long"):
        plots.grid_heatmap(data["long"]["runs"], out / "robustness_long.png")
    if data.get("variations"):
        _variations_figure(data["variations"], out / "robustness_variations.png")


def _variations_figure(var: dict, path: Path) -> None:
    from mjx_walk.plots import _save, plt

    names = list(var)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.6 * len(names)), squeeze=False,
                             layout="constrained")
    for ax, name in zip(axes[:, 0], names, strict=True):
        runs = var[name]["runs"]
        speeds = sorted({r["speed_cmd"] for r in runs})
        slopes = sorted({r["slope_deg"] for r in runs})
        val = np.zeros((len(slopes), len(speeds)))
        for r in runs:
            val[slopes.index(r["slope_deg"]), speeds.index(r["speed_cmd"])] = (
                2 if acceptance(r) else (0 if r["fell"] else 1))
        ax.imshow(val, origin="lower", aspect="auto", vmin=0, vmax=2, cmap="RdYlGn")
        ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds], fontsize=7)
        ax.set_yticks(range(len(slopes)), [f"{v:g}" for v in slopes], fontsize=7)
        s = var[name]["success"]
        ax.set_title(f"{name}: {s['accepted']}/{s['runs']} accepted (green), red fell, "
                     "yellow walked off-speed", fontsize=8)
    axes[-1, 0].set_xlabel("speed (m/s)")
    _save(fig, path)


def _slim(x):
    """``x`` with every list of runs (a ``runs`` key) cut to :data:`RUN_KEYS` per run."""
    if isinstance(x, dict):
        return {k: ([{q: r[q] for q in RUN_KEYS if q in r} for r in v]
                    if k == "runs" and isinstance(v, list) else _slim(v)) for k, v in x.items()}
    if isinstance(x, list):
        return [_slim(v) for v in x]
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=str(ROOT / "checkpoints" / "default.npz"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results"))
    ap.add_argument("--only", default=",".join(SECTIONS))
    ap.add_argument("--reuse", action="store_true", help="keep saved sections")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--latency-policy", default=LATENCY_POLICY,
                    help="the policy of section 'latency' (a robot of 8 ms actuation latency)")
    a = ap.parse_args()
    SECTIONS["latency"] = functools.partial(section_latency, latency_policy=a.latency_policy)
    out = Path(a.out)
    parts = out / "robustness_parts"
    parts.mkdir(parents=True, exist_ok=True)
    policy = os.path.relpath(a.policy, ROOT) if Path(a.policy).is_absolute() else a.policy
    # Saved sections: the parts of this machine's runs, else the committed report's (the
    # sections outside --only are kept from there; --reuse also keeps those inside it)
    old_f = out / "robustness.json"
    old = json.loads(old_f.read_text()) if old_f.exists() else {}
    for name in a.only.split(","):
        f = parts / f"{name}.json"
        if a.reuse and (f.exists() or old.get(SECTION_KEYS[name])):
            continue
        print(f"section {name}", flush=True)
        t0 = time.perf_counter()
        res = SECTIONS[name](policy, a.workers)
        res["section_wall_s"] = time.perf_counter() - t0
        atomic_write_text(f, json.dumps(res, indent=1))
    data = {"policy": policy, "machine": old.get("machine") or machine()}
    for name in SECTIONS:
        f = parts / f"{name}.json"
        if f.exists():
            data.update({k: v for k, v in json.loads(f.read_text()).items()
                         if k != "section_wall_s"})
        elif old.get(SECTION_KEYS[name]):
            data[SECTION_KEYS[name]] = old[SECTION_KEYS[name]]
    data = _slim(data)
    atomic_write_text(out / "robustness.json", report.dumps(data) + "\n")
    write_figures(out, data)
    write_report(out, data)
    print(f"wrote {out}/robustness.json, robustness.md and figures")


if __name__ == "__main__":
    main()
