"""Learned IP foot-placement tables on the robot vs the analytic one-step search (issue 14).

Builds the controller's foot-placement tables (``ip_mode`` 1) from the IP MDP solved around the
ROBOT policy's own nominal gait (``ip_dp.robot_target``: its ``step_angle`` table on flat ground,
omega* and p* of ``controller.nominal``), by exact DP and by PPO (``ip_rl.train_ip`` with
``target_gait``), writes each as a policy file (the policy with ``ip_mode`` 1 and the tables), and
replays them in plain MuJoCo against the policy itself (``ip_mode`` 0, the analytic search) on a
sub-grid of speeds x slopes x starts plus the paper's push demo. Variants:

  analytic     the policy as it is (ip_mode 0: analytic search around theta*(v, slope), measured
               IP leg, fp_gain blend)
  rl_robot     PPO on the MDP around the robot's nominal, fp_gain of its correction (the candidate)
  dp_robot     the exact DP optimum of the same MDP, applied the same way
  analytic_tab the analytic search itself written as a table (flat ground, l = 0.88 m): what the
               table format alone costs, with no learning in it
  dp_ip        the old construction: DP of the paper's MDP around the IP's own reward-optimal gait
  *_slope      rl_robot, dp_robot, analytic_tab built for each slope's own nominal (the policy's
               step_angle at that slope) and replayed on that slope: not one policy file under
               the current controller, whose table mode has no slope input, but what a table read
               around theta*(v, slope) would do at the slope knots

Usage: python experiments/ip_on_robot.py [--work DIR] [--no-ppo] [--duration S] [--quick]
                                         [--no-per-slope]
Writes experiments/results/ip_on_robot.json, .md and ip_on_robot.npz (the rl_robot policy, or
dp_robot with --no-ppo); the PPO run and the other variants' policy files go to --work.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time
from pathlib import Path

import numpy as np

from mjx_walk import controller, cpu, host, ip, ip_policy, metrics, policy_io, scenario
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
    leg)."""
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


def dp_tables(policy: dict, *, robot: bool,
              slope_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray, float]:
    """DP tables: around the robot's nominal on ``slope_deg`` (tracking reward, fp_gain blend)
    or, ``robot`` False, the paper's MDP around the IP's own gait (the old construction).
    Returns the tables and the solve time (s)."""
    t0 = time.time()
    v = ip_policy.IP_TABLE_VDES
    grid = ip_dp.DPGrid(**PPO_CONFIG["dp"])
    if robot:
        s = np.deg2rad(slope_deg)
        sol = ip_dp.solve_dp(v, grid=grid, params=ip.DEFAULT_TRACKING,
                             target=ip_dp.robot_target(policy, v, s))
        th, pu = ip_dp.robot_tables(ip_dp.table_policy(sol), policy, slope=s)
    else:
        sol = ip_dp.solve_dp(v, grid=grid)
        th, pu = ip_policy.tabulate(ip_dp.table_policy(sol))
    return th, pu, time.time() - t0


def ppo_tables(policy_path: Path, work: Path,
               slope_deg: float = 0.0) -> tuple[np.ndarray, np.ndarray, dict]:
    """PPO around the robot's nominal on ``slope_deg`` (``ip_rl.train_ip``; a finished run in
    ``work`` is re-read, a stopped one resumed)."""
    cfg = dict(PPO_CONFIG, target_gait={"policy": str(policy_path), "slope_deg": slope_deg})
    run = work / f"ppo_slope{slope_deg:+g}"
    report = ip_rl.train_ip(run, config=cfg, seed=0, resume=(run / "config.json").exists(),
                            progress=False)
    with np.load(run / "ip_tables.npz", allow_pickle=False) as z:
        return np.asarray(z["theta_table"]), np.asarray(z["push_table"]), report


def with_tables(policy: dict, th: np.ndarray, pu: np.ndarray) -> dict:
    """The policy with ip_mode 1 and the given foot-placement tables."""
    return {**policy, "ip_mode": np.array(1.0), "ip_theta_table": th, "ip_push_table": pu}


def measure(runner: cpu.Runner, pols: dict[float, dict], name: str, duration: float,
            cells: list[tuple[float, float, str]]) -> dict:
    """Replay the sub-grid (``pols[slope_deg]`` on each slope) and the push demo (flat);
    returns {"runs": [...], "demo": {...}, summary}."""
    runs = []
    for v, s, start in cells:
        out, _ = cpu.replay_json(runner, pols[s], scenario.make(v, s, None, start), duration,
                                 policy=name)
        rec = {"speed_cmd": v, "slope_deg": s, "start": start,
               **{k: out[k] for k in KEYS}}
        rec["accepted"] = metrics.acceptance(out)
        runs.append(rec)
    demo_out, _ = cpu.replay_json(runner, pols[0.0], scenario.make(DEMO["speed"], 0.0, DEMO["push"],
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


def markdown(res: dict) -> str:
    """The comparison as a Markdown report."""
    names = list(res["variants"])
    lines = [
        "# Learned IP foot-placement tables on the robot (issue 14)", "",
        f"Machine: {res['machine']}; plain MuJoCo (`mjx_walk.cpu`), {res['duration_s']:g} s "
        f"per run, seed 0; base policy `{res['policy']}`. Regenerate with "
        "`python experiments/ip_on_robot.py`.", "",
        "A run is accepted as in the grid (no fall, mean speed over the last 5 s within 10 %, "
        "stance knee <= 10 deg, cadence <= 2.5 steps/s). Variants: " + "; ".join(
            f"`{k}` {v['what']}" for k, v in res["variants"].items()) + ". The `*_slope` "
        "variants are one pair of tables per slope, each replayed on its own slope: no single "
        "policy file can hold them while the controller's table mode has no slope input; they "
        "show what a table read at the slope knots would do. The demo push lands at a different "
        "phase of the step in each variant (their touchdowns before it differ), so its peak "
        "speed does not rank them.", "",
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
        lines += ["", "PPO on the IP MDP around the robot's nominal (quick preset, seed 0), per "
                  "slope of the target: " + "; ".join(
                      f"{s} deg: return {p['rl_return']:.3f} vs DP {p['dp_return']:.3f} "
                      f"(ratio {p['ratio']:.3f}), {p['env_steps']:,} env steps, "
                      f"{p['wall_s']:.0f} s" for s, p in res["ppo"].items()) + "."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", default=str(policy_io.SHIPPED), help="base policy .npz")
    ap.add_argument("--work", default="runs/ip_on_robot", help="PPO run and variant policies")
    ap.add_argument("--out", default=str(RESULTS / "ip_on_robot"), help="result path stem")
    ap.add_argument("--duration", type=float, default=20.0, help="s per run")
    ap.add_argument("--no-ppo", action="store_true", help="skip PPO (the DP table is the pick)")
    ap.add_argument("--quick", action="store_true", help="flat ground, 0.65 and 1.4 m/s only")
    ap.add_argument("--no-per-slope", action="store_true", help="skip the *_slope variants")
    a = ap.parse_args(argv)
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
    try:
        policy_name = str(Path(a.policy).resolve().relative_to(ROOT))
    except ValueError:
        policy_name = str(a.policy)
    base = {**base, "ip_mode": np.array(0.0)}
    work = Path(a.work)
    speeds, slopes = ((0.65, 1.4), (0.0,)) if a.quick else (SPEEDS, SLOPES)
    cells = [(v, s, st) for v in speeds for s in slopes for st in STARTS]

    # name -> (policy per slope, what it is)
    variants: dict[str, tuple[dict[float, dict], str]] = {}

    def add(name: str, pol_at, what: str, per_slope: bool = False) -> None:
        if per_slope:
            variants[name] = ({s: pol_at(s) for s in slopes}, what)
        else:
            pol = pol_at(0.0)
            variants[name] = (dict.fromkeys(slopes, pol), what)

    add("analytic", lambda s: base, "ip_mode 0, the analytic search")
    ppo_reports = {}
    if not a.no_ppo:
        @functools.cache
        def rl(s: float) -> dict:
            th, pu, ppo_reports[s] = ppo_tables(Path(a.policy), work, s)
            return with_tables(base, th, pu)

        add("rl_robot", rl, "PPO around the robot's nominal, fp_gain of its correction")
    t_dp = {}

    @functools.cache
    def dp(s: float) -> dict:
        th, pu, t_dp[s] = dp_tables(base, robot=True, slope_deg=s)
        return with_tables(base, th, pu)

    @functools.cache
    def an(s: float) -> dict:
        return with_tables(base, *analytic_as_table(base, s))

    add("dp_robot", dp, "exact DP around the robot's nominal, fp_gain of its correction")
    add("analytic_tab", an, "the analytic search as a table (flat ground, l = 0.88 m)")
    old = dp_tables(base, robot=False)
    add("dp_ip", lambda s: with_tables(base, *old[:2]),
        "old: DP of the paper's MDP around the IP's own gait")
    if not a.no_per_slope and len(slopes) > 1:
        for name, fn in (("rl_robot", None if a.no_ppo else rl), ("dp_robot", dp),
                         ("analytic_tab", an)):
            if fn is not None:
                add(f"{name}_slope", fn, f"{name} built for each slope's own nominal",
                    per_slope=True)

    pick = "dp_robot" if a.no_ppo else "rl_robot"
    for name, (pols, what) in variants.items():
        if name == "analytic":
            continue
        for s, pol in pols.items():
            if name.endswith("_slope"):
                path = work / f"{name}{s:+g}.npz"
            elif s != 0.0:
                continue
            else:
                path = Path(f"{a.out}.npz") if name == pick else work / f"{name}.npz"
            policy_io.save_policy(path, pol, dict(
                meta, ip_tables=name, note=f"experiments/ip_on_robot.py variant {name} "
                f"(slope {s:+g} deg) on {policy_name}",
                optimiser=f"{meta.get('optimiser', '')}; foot placement: {what}"))

    runner = cpu.Runner()
    res = {"machine": f"{host.cpu_description()} (shared with a background run)",
           "policy": policy_name, "duration_s": a.duration, "pick": pick,
           "dp_solve_s": round(t_dp[0.0], 1), "variants": {}}
    if ppo_reports:
        res["ppo"] = {f"{s:+g}": {k: r[k] for k in ("rl_return", "dp_return", "ratio",
                                                     "env_steps", "wall_s")}
                      for s, r in ppo_reports.items()}
    for name, (pols, what) in variants.items():
        t0 = time.time()
        m = measure(runner, pols, name, a.duration, cells)
        res["variants"][name] = {"what": what, **m, "wall_s": round(time.time() - t0, 1)}
        print(f"{name}: {m['accepted']}/{m['n']} accepted, {m['falls']} falls, demo fell "
              f"{m['demo']['fell']}", flush=True)
    policy_io.atomic_write_text(f"{a.out}.json", json.dumps(res, indent=1, default=float))
    policy_io.atomic_write_text(f"{a.out}.md", markdown(res))
    print(f"wrote {a.out}.json, .md, {pick} policy {a.out}.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
