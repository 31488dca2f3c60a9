"""Learned IP foot-placement tables on the robot vs the analytic one-step search (issue 14).

Builds the controller's foot-placement tables (``ip_mode`` 1, shape ``params.IP_TABLE_SHAPE``:
v_des x slope knots x omega) from the IP MDP solved around the ROBOT policy's own nominal gait on
each slope knot (``ip_dp.robot_target``: its ``step_angle`` table at that slope, omega* and p* of
``controller.nominal``), by exact DP and by PPO (``ip_rl.train_ip`` with ``target_gait``, one run
per slope knot, stacked by ``ip_policy.read_tables``), writes each as ONE policy file (the policy
with ``ip_mode`` 1 and the tables; the controller blends the slope axis to the command's slope,
``params.at_command``), and replays them in plain MuJoCo against the policy itself (``ip_mode``
0, the analytic search) on a sub-grid of speeds x slopes x starts plus the paper's push demo.
Variants:

  analytic     the policy as it is (ip_mode 0: analytic search around theta*(v, slope), measured
               IP leg, fp_gain blend)
  rl_robot     PPO on the MDP around the robot's nominal on each slope knot, fp_gain of its
               correction (the candidate)
  dp_robot     the exact DP optimum of the same MDPs, applied the same way
  analytic_tab the analytic search itself written as a table (per slope knot, l = 0.88 m): what
               the table format alone costs, with no learning in it
  rl_flat      the flat-ground PPO table on every slope (what a table without the slope axis,
               controller_version 2, did)
  dp_ip        the old construction: DP of the paper's MDP around the IP's own reward-optimal gait

With ``--grid`` also the full default grid (10 speeds x 5 slopes x rest and walking starts x seeds
0-2, 20 s, ``mjx-walk grid --backend cpu``) of the analytic policy and of the candidate file, and
a diagnosis: the cells where the candidate loses, replayed with the DP and analytic tables
(``--diagnose`` redoes only that step from an existing result JSON).

Usage: python experiments/ip_on_robot.py [--work DIR] [--no-ppo] [--duration S] [--quick]
                                         [--grid] [--diagnose]
Writes experiments/results/ip_on_robot.json, .md and ip_on_robot.npz (the rl_robot policy, or
dp_robot with --no-ppo); the PPO runs, the other variants' policy files and the grids' full JSON
go to --work.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from mjx_walk import cli, controller, cpu, host, ip, ip_policy, metrics, policy_io, report, scenario
from mjx_walk import params as P
from mjx_walk.optim import ip_dp, ip_rl

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
SPEEDS = (0.4, 0.65, 1.0, 1.4, 1.8)  # m/s
SLOPES = (-10.0, 0.0, 10.0)  # deg
STARTS = ("rest", "walking")
DEMO = {"speed": 0.65, "push": (100.0, 0.2, 5.0), "start": "rest"}  # N, s, s
KEYS = ("fell", "mean_speed", "speed_error", "mean_stance_knee_deg", "cadence_steps_per_s",
        "steps", "steps_to_speed", "cost_of_transport")
# PPO run: the quick preset around the robot's nominal (segments of 300 k steps)
PPO_CONFIG = ip_rl.default_config(quick=True)


def analytic_as_table(policy: dict, slope_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The controller's analytic decision (``controller.ip_decision``, ip_mode 0) tabulated on the
    table grid for one slope (deg) and the IP leg ``ip_policy.IP_LEG`` (the robot measures its
    leg): one slope's (10, 32) slice."""
    w = ip_policy.IP_TABLE_OMEGA
    rows_t, rows_p = [], []
    for v in ip_policy.IP_TABLE_VDES:
        pc = P.at_command(np, {**policy, "ip_mode": np.array(0.0)}, v, np.deg2rad(slope_deg))
        pc["step_angle"] = np.full(w.shape, pc["step_angle"])  # one decision per omega
        th, pu = controller.ip_decision(np, pc, w, np.full(w.shape, v), np.deg2rad(slope_deg),
                                        np.full(w.shape, ip_policy.IP_LEG),
                                        float(ip_dp.MASS))
        rows_t.append(th)
        rows_p.append(np.broadcast_to(pu, w.shape))
    return np.array(rows_t), np.array(rows_p)


def dp_fn(policy: dict, *, robot: bool, slope_deg: float = 0.0):
    """The DP greedy policy ``(omega, v_des) -> (theta_sw, push)``: around the robot's nominal on
    ``slope_deg`` (tracking reward) or, ``robot`` False, of the paper's MDP around the IP's own
    gait (the old construction)."""
    v = ip_policy.IP_TABLE_VDES
    grid = ip_dp.DPGrid(**PPO_CONFIG["dp"])
    if robot:
        sol = ip_dp.solve_dp(v, grid=grid, params=ip.DEFAULT_TRACKING,
                             target=ip_dp.robot_target(policy, v, np.deg2rad(slope_deg)))
    else:
        sol = ip_dp.solve_dp(v, grid=grid)
    return ip_dp.table_policy(sol)


def ppo_run(policy_path: Path, work: Path, slope_deg: float) -> tuple[Path, dict]:
    """PPO around the robot's nominal on ``slope_deg`` (``ip_rl.train_ip``; a finished run in
    ``work`` is re-read, a stopped one resumed): its ``ip_tables.npz`` and report."""
    cfg = dict(PPO_CONFIG, target_gait={"policy": str(policy_path), "slope_deg": slope_deg})
    run = work / f"ppo_slope{slope_deg:+g}"
    report = ip_rl.train_ip(run, config=cfg, seed=0, resume=(run / "config.json").exists(),
                            progress=False)
    return run / "ip_tables.npz", report


def with_tables(policy: dict, th: np.ndarray, pu: np.ndarray) -> dict:
    """The policy with ip_mode 1 and the given foot-placement tables (``params.IP_TABLE_SHAPE``)."""
    return {**policy, "ip_mode": np.array(1.0), "ip_theta_table": th, "ip_push_table": pu}


def measure(runner: cpu.Runner, pol: dict, name: str, duration: float,
            cells: list[tuple[float, float, str]]) -> dict:
    """Replay the sub-grid and the push demo (flat) with one policy; returns
    {"runs": [...], "demo": {...}, summary}."""
    runs = []
    for v, s, start in cells:
        out, _ = cpu.replay_json(runner, pol, scenario.make(v, s, None, start), duration,
                                 policy=name)
        rec = {"speed_cmd": v, "slope_deg": s, "start": start,
               **{k: out[k] for k in KEYS}}
        rec["accepted"] = metrics.acceptance(out)
        runs.append(rec)
    demo_out, _ = cpu.replay_json(runner, pol, scenario.make(DEMO["speed"], 0.0, DEMO["push"],
                                                             DEMO["start"]), duration,
                                  policy=name)
    demo = {**{k: demo_out[k] for k in KEYS}, "peak_speed": demo_out["push"]["peak_speed"],
            "recovery_steps": demo_out["push"]["recovery_steps"]}
    err = [r["speed_error"] for r in runs if not r["fell"]]
    flat = [r for r in runs if r["slope_deg"] == 0.0]
    return {
        "runs": runs, "demo": demo,
        "accepted": sum(r["accepted"] for r in runs), "n": len(runs),
        "accepted_flat": sum(r["accepted"] for r in flat), "n_flat": len(flat),
        "falls": sum(bool(r["fell"]) for r in runs),
        "mean_speed_error": float(np.mean(err)) if err else None,
    }


def rel(path: str | Path) -> str:
    """``path`` relative to the checkout where it lies inside it."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


GRID_KEYS = ("speed_cmd", "slope_deg", "start", "seed", "fell", "mean_speed",
             "mean_stance_knee_deg", "cadence_steps_per_s")


def full_grid(policy_file: Path, out_json: Path, duration: float = 20.0,
              extra: tuple[str, ...] = ()) -> dict:
    """The default grid of ``mjx-walk grid`` on the CPU backend (``--start both --seeds 3``) for
    one policy file (``extra``: more grid flags, e.g. a smaller ``--speeds`` for a check); the
    full JSON goes to ``out_json``; returns the runs (``GRID_KEYS`` and ``accepted``,
    :func:`mjx_walk.metrics.acceptance`), counts, wall time and load average."""
    load0 = os.getloadavg()[0]
    t0 = time.time()
    cmd = ["grid", "--backend", "cpu", "--start", "both", "--seeds", "3", "--duration",
           f"{duration:g}", *extra, "--policy", str(policy_file)]
    full = cli.grid_runs(cmd[1:])
    policy_io.atomic_write_text(out_json, json.dumps(full, indent=1))
    wall = time.time() - t0
    runs = [{**{k: r[k] for k in GRID_KEYS}, "accepted": metrics.acceptance(r)} for r in full]
    falls = [f"{r['speed_cmd']:g} m/s {r['slope_deg']:+g} deg {r['start']} seed {r['seed']}"
             for r in runs if r["fell"]]
    return {"command": " ".join(["python", "-m", "mjx_walk.cli", *cmd[:-2], "--policy",
                                 rel(policy_file), "--json", "OUT.json"]),
            "accepted": sum(r["accepted"] for r in runs), "n": len(runs),
            "falls": len(falls), "fell": falls,
            "accepted_flat": sum(r["accepted"] for r in runs if r["slope_deg"] == 0.0),
            "n_flat": sum(r["slope_deg"] == 0.0 for r in runs),
            "wall_s": round(wall, 1), "load_avg_1min_at_start": round(load0, 2),
            "load_avg_1min_at_end": round(os.getloadavg()[0], 2), "runs": runs}


def grid_table(runs: list[dict]) -> list[str]:
    """Accepted / runs per (slope, speed) cell as Markdown lines (falls marked ``F``)."""
    return report.grid_table(runs, mark_falls=True)


DIAG_VARIANTS = ("dp_robot", "analytic_tab")


def diagnose(res: dict, files: dict[str, Path], duration: float) -> dict:
    """The grid cells (speed, slope) where the pick accepts fewer runs than the analytic search
    or falls more often, replayed (every start and seed of the grid) with the other table variants
    (:data:`DIAG_VARIANTS`): whether the exact DP of the same MDP or the analytic search written
    as a table walk them, i.e. whether the loss is the learned policy's, the MDP's or the table
    format's. Returns {"cells": [...], "variants": {name: [[code per run], ...]}} with run codes
    ``A`` accepted, ``x`` not accepted, ``F`` fell (rest seeds 0-2, then walking seeds 0-2)."""
    g = res["grid"]
    pick = res["pick"]

    def by_cell(runs):
        out = {}
        for r in runs:
            out.setdefault((r["speed_cmd"], r["slope_deg"]), []).append(r)
        return out

    an, pk = by_cell(g["analytic"]["runs"]), by_cell(g[pick]["runs"])
    def worse(c):
        return (sum(r["accepted"] for r in pk[c]) < sum(r["accepted"] for r in an[c])
                or sum(r["fell"] for r in pk[c]) > sum(r["fell"] for r in an[c]))

    cells = sorted(c for c in pk if worse(c))
    order = [(st, sd) for st in STARTS for sd in range(3)]

    def code(r):
        return "F" if r["fell"] else ("A" if r["accepted"] else "x")

    def from_grid(cell_runs):
        idx = {(r["start"], r["seed"]): r for r in cell_runs}
        return [code(idx[k]) for k in order]

    table = {"analytic": [from_grid(an[c]) for c in cells], pick: [from_grid(pk[c]) for c in cells]}
    runner = cpu.Runner()
    for name in DIAG_VARIANTS:
        if name == pick or name not in files:
            continue
        pol = policy_io.load_policy(files[name])[0]
        rows = []
        for v, sl in cells:
            row = []
            for st, sd in order:
                out, _ = cpu.replay_json(runner, pol, scenario.make(v, sl, None, st, sd),
                                         duration, policy=name)
                row.append(code({"fell": out["fell"], "accepted": metrics.acceptance(out)}))
            rows.append(row)
        table[name] = rows
    return {"cells": [list(c) for c in cells], "variants": table}


def markdown(res: dict) -> str:
    """The comparison as a Markdown report."""
    names = list(res["variants"])
    lines = [
        "# Learned IP foot-placement tables on the robot", "",
        f"Machine: {res['machine']}; plain MuJoCo (`mjx_walk.cpu`), {res['duration_s']:g} s "
        f"per run, seed 0; base policy `{res['policy']}`. Regenerate with "
        "`python experiments/ip_on_robot.py --grid`.", "",
        "A run is accepted as in the grid (`mjx_walk.metrics.acceptance`: no fall, mean speed "
        "over the last 5 s within 10 %, stance knee <= 10 deg, cadence <= 2.5 steps/s). The "
        "tables have a slope axis (controller_version 3: v_des x slope knots -10/0/+10 deg x "
        "omega, blended to the command's slope by the posture tables' tent weights); each "
        "variant is ONE policy file replayed on every slope. Variants: " + "; ".join(
            f"`{k}` {v['what']}" for k, v in res["variants"].items()) + ". The demo push lands "
        "at a different phase of the step in each variant (their touchdowns before it differ), "
        "so its peak speed does not rank them.", ""]
    if res.get("grid"):
        lines += [f"## The full default grid ({res['grid_spec']})", "",
                  "CPU backend, 2 worker processes on this machine while the background run "
                  "takes about one core; load average (1 min) at the start and end of each "
                  "grid in the table.", "",
                  "| policy | file | accepted | flat | falls | wall | load avg |",
                  "|---|---|---|---|---|---|---|"]
        for k, g in res["grid"].items():
            lines.append(f"| {k} | `{g['policy']}` | {g['accepted']}/{g['n']} | "
                         f"{g['accepted_flat']}/{g['n_flat']} | {g['falls']} | "
                         f"{g['wall_s']:.0f} s | {g['load_avg_1min_at_start']:.1f}, "
                         f"{g['load_avg_1min_at_end']:.1f} |")
        for k, g in res["grid"].items():
            lines += ["", f"`{k}`: accepted / runs per cell (`nF`: n falls); falls: "
                      + (", ".join(g["fell"]) or "none") + ".", "", *grid_table(g["runs"])]
        lines += ["", f"Command: `{next(iter(res['grid'].values()))['command']}`.", ""]
    if res.get("grid_diagnosis"):
        d = res["grid_diagnosis"]
        names_d = list(d["variants"])
        lines += ["### Where the learned tables lose to the analytic search", "",
                  f"The grid cells where `{res['pick']}` accepts fewer runs than `analytic` or "
                  "falls more often, replayed "
                  "with the other tables (same starts and seeds; per run `A` accepted, `x` not "
                  "accepted, `F` fell; rest seeds 0-2, then walking seeds 0-2):", "",
                  "| speed | slope | " + " | ".join(names_d) + " |",
                  "|---|---|" + "---|" * len(names_d)]
        for i, (v, sl) in enumerate(d["cells"]):
            lines.append(f"| {v:g} | {sl:+g} | " + " | ".join(
                "".join(d["variants"][k][i]) for k in names_d) + " |")
        lines.append("")
    lines += ["## The sub-grid and the push demo", "",
              "| variant | accepted | flat | falls | mean speed error | demo push: fell, peak, "
              "recovery steps |", "|---|---|---|---|---|---|"]
    for k in names:
        m = res["variants"][k]
        d = m["demo"]
        err = "-" if m["mean_speed_error"] is None else f"{100 * m['mean_speed_error']:.1f} %"
        lines.append(f"| {k} | {m['accepted']}/{m['n']} | {m['accepted_flat']}/{m['n_flat']} | "
                     f"{m['falls']} | {err} | {'yes' if d['fell'] else 'no'}, "
                     f"{d.get('peak_speed', float('nan')):.2f} m/s, "
                     f"{d.get('recovery_steps', '-')} |")
    lines += ["", "Mean speed (m/s) per run (`F` fell, `*` not accepted):", "",
              "| speed | slope | start | " + " | ".join(names) + " |",
              "|---|---|---|" + "---|" * len(names)]
    base = res["variants"][names[0]]["runs"]
    for i, r in enumerate(base):
        cells = []
        for k in names:
            q = res["variants"][k]["runs"][i]
            mark = "F" if q["fell"] else ("" if q["accepted"] else "*")
            cells.append(f"{q['mean_speed']:.3f}{mark}")
        lines.append(f"| {r['speed_cmd']:g} | {r['slope_deg']:+g} | {r['start']} | "
                     + " | ".join(cells) + " |")
    if res.get("ppo"):
        lines += ["", "PPO on the IP MDP around the robot's nominal (quick preset, seed 0), one "
                  "run per slope knot of the target: " + "; ".join(
                      f"{s} deg: return {p['rl_return']:.3f} vs DP {p['dp_return']:.3f} "
                      f"(ratio {p['ratio']:.3f}), {p['env_steps']:,} env steps, "
                      f"{p['wall_s']:.0f} s" for s, p in res["ppo"].items()) + "."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default=str(policy_io.SHIPPED), help="base policy .npz")
    ap.add_argument("--work", default="runs/ip_on_robot", help="PPO runs, variant policies, grids")
    ap.add_argument("--out", default=str(RESULTS / "ip_on_robot"), help="result path stem")
    ap.add_argument("--duration", type=float, default=20.0, help="s per run")
    ap.add_argument("--no-ppo", action="store_true", help="skip PPO (the DP table is the pick)")
    ap.add_argument("--quick", action="store_true", help="flat ground, 0.65 and 1.4 m/s only")
    ap.add_argument("--grid", action="store_true",
                    help="also the full default grid (CPU, 300 runs) of analytic and the pick")
    ap.add_argument("--diagnose", action="store_true",
                    help="only redo the grid diagnosis of an existing OUT.json (policy files "
                         "from --work) and rewrite OUT.json and OUT.md")
    a = ap.parse_args(argv)
    if a.diagnose:
        res = json.loads(Path(f"{a.out}.json").read_text())
        if not res.get("grid"):
            print(f"{a.out}.json has no grid: run with --grid first", file=sys.stderr)
            return 2
        files = {k: Path(a.work) / f"{k}.npz" for k in DIAG_VARIANTS}
        res["grid_diagnosis"] = diagnose(res, files, res["duration_s"])
        policy_io.atomic_write_text(f"{a.out}.json", json.dumps(res, indent=1, default=float))
        policy_io.atomic_write_text(f"{a.out}.md", markdown(res))
        print(f"wrote {a.out}.json, .md")
        return 0
    if not (np.isfinite(a.duration) and 1.0 <= a.duration <= 120.0):
        print("--duration must be in [1, 120] s", file=sys.stderr)
        return 2
    try:
        base, meta, controller_name = policy_io.load_policy(a.policy)
    except policy_io.PolicyError as e:
        print(str(e), file=sys.stderr)
        return 2
    if controller_name != "descriptive":
        print(f"--policy: controller {controller_name!r}, expected 'descriptive'", file=sys.stderr)
        return 2
    policy_name = rel(a.policy)
    meta = {k: v for k, v in meta.items() if k != "converted_from"}
    base = {**base, "ip_mode": np.array(0.0)}
    work = Path(a.work)
    speeds, slopes = ((0.65, 1.4), (0.0,)) if a.quick else (SPEEDS, SLOPES)
    cells = [(v, s, st) for v in speeds for s in slopes for st in STARTS]
    knots = P.SLOPE_KNOTS_DEG

    # name -> (policy, what it is); every table variant is one policy file for all slopes
    variants: dict[str, tuple[dict, str]] = {"analytic": (base, "ip_mode 0, the analytic search")}
    ppo_reports = {}
    if not a.no_ppo:
        paths = []
        for s in knots:
            path, ppo_reports[s] = ppo_run(Path(a.policy), work, s)
            paths.append(path)
        variants["rl_robot"] = (with_tables(base, *ip_policy.read_tables(paths)),
                                "PPO around the robot's nominal on each slope knot, fp_gain of "
                                "its correction")
    t0 = time.time()
    dp_tabs = ip_dp.robot_tables_by_slope(
        [dp_fn(base, robot=True, slope_deg=s) for s in knots], base)
    t_dp = (time.time() - t0) / len(knots)
    variants["dp_robot"] = (with_tables(base, *dp_tabs),
                            "exact DP around the robot's nominal on each slope knot, fp_gain of "
                            "its correction")
    an = [analytic_as_table(base, s) for s in knots]
    variants["analytic_tab"] = (with_tables(base, P.ip_tables_by_slope([q[0] for q in an]),
                                            P.ip_tables_by_slope([q[1] for q in an])),
                                "the analytic search as a table on each slope knot (l = 0.88 m)")
    if not a.no_ppo:
        variants["rl_flat"] = (with_tables(base, *ip_policy.read_tables(
            [paths[knots.index(0.0)]])), "the flat-ground PPO table on every slope (no slope "
            "axis: what controller_version 2 could hold)")
    old = ip_policy.tabulate(dp_fn(base, robot=False))
    variants["dp_ip"] = (with_tables(base, *(P.ip_tables_by_slope([t] * P.NS) for t in old)),
                         "old: DP of the paper's MDP around the IP's own gait, every slope")

    pick = "dp_robot" if a.no_ppo else "rl_robot"
    files = {}
    for name, (pol, what) in variants.items():
        if name == "analytic":
            files[name] = Path(a.policy)
            continue
        path = Path(f"{a.out}.npz") if name == pick else work / f"{name}.npz"
        policy_io.save_policy(path, pol, dict(
            meta, ip_tables=name, note=f"experiments/ip_on_robot.py variant {name} on "
            f"{policy_name}", optimiser=f"{meta.get('optimiser', '')}; foot placement: {what}"))
        files[name] = path

    runner = cpu.Runner()
    res = {"machine": f"{host.cpu_description()} (shared with a background ES run on the same "
                      "cores)",
           "policy": policy_name, "duration_s": a.duration, "pick": pick,
           "pick_file": rel(files[pick]), "dp_solve_s_per_slope": round(t_dp, 1),
           "slope_knots_deg": list(knots), "variants": {}}
    if ppo_reports:
        res["ppo"] = {f"{s:+g}": {k: r[k] for k in ("rl_return", "dp_return", "ratio",
                                                     "env_steps", "wall_s")}
                      for s, r in ppo_reports.items()}
    for name, (pol, what) in variants.items():
        t0 = time.time()
        m = measure(runner, pol, name, a.duration, cells)
        res["variants"][name] = {"what": what, **m, "wall_s": round(time.time() - t0, 1)}
        print(f"{name}: {m['accepted']}/{m['n']} accepted, {m['falls']} falls, demo fell "
              f"{m['demo']['fell']}", flush=True)
    if a.grid:
        res["grid_spec"] = ("10 speeds 0.2..2.0 m/s x 5 slopes -10..+10 deg x rest and walking "
                            "starts x seeds 0-2, 20 s each")
        res["grid"] = {}
        work.mkdir(parents=True, exist_ok=True)
        for name in ("analytic", pick):
            g = full_grid(files[name], work / f"grid_{name}.json")
            res["grid"][name] = {"policy": rel(files[name]), **g}
            print(f"grid {name}: {g['accepted']}/{g['n']} accepted, {g['falls']} falls, "
                  f"{g['wall_s']:.0f} s", flush=True)
        res["grid_diagnosis"] = diagnose(res, files, a.duration)
    policy_io.atomic_write_text(f"{a.out}.json", json.dumps(res, indent=1, default=float))
    policy_io.atomic_write_text(f"{a.out}.md", markdown(res))
    print(f"wrote {a.out}.json, .md, {pick} policy {a.out}.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
