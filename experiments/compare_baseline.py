"""Descriptive vs prescriptive, measured side by side on the same robot and CPU runner.

For every (controller, speed, slope) cell: one unpushed run from a walking start (mean stance knee
flexion, cost of transport, speed error, torque use), then the largest forward and backward push
survived: bisection on the impulse of a ``push_duration_s`` push on the torso at ``push_start_s``.
Writes ``OUT.json`` (one row per cell), ``OUT.md`` (tables) and ``OUT.png`` (metrics vs speed and
vs slope).

    python experiments/compare_baseline.py [--out experiments/results/descriptive_vs_prescriptive]
        [--speeds 0.2,0.4,0.65,1.0,1.5,2.0] [--slopes -10,-5,0,5,10] [--slope-speed 0.65]
        [--duration S] [--push-run S] [--push-start S] [--bisect-iters N] [--max-impulse NS]
        [--controllers descriptive,lipm] [--policy checkpoints/default.npz] [--workers N]

Speed error is the grid acceptance's: ``|mean_speed - speed_cmd| / speed_cmd`` with the mean speed
over the last 5 s along the ground (``metrics.summarize``'s ``mean_speed``), computed by
:func:`mjx_walk.metrics.speed_error`, the one definition.
A cell whose unpushed run falls has null metrics and null pushes (``walks`` false).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from mjx_walk import host

CONFIG = {
    "speeds": [0.2, 0.4, 0.65, 1.0, 1.5, 2.0],  # m/s, flat ground
    "slopes": [-10.0, -5.0, 0.0, 5.0, 10.0],  # deg, at slope_speed
    "slope_speed": 0.65,
    "start": "walking",
    "duration_s": 20.0,  # unpushed run
    "push_run_s": 10.0,  # pushed runs: survive = no fall until this time
    "push_start_s": 4.0,
    "push_duration_s": 0.2,
    "max_impulse_ns": 60.0,  # bisection bracket [0, max]; 60 N s = 300 N for 0.2 s
    "bisect_iters": 6,  # resolution max / 2^iters
    "controllers": ["descriptive", "lipm"],
    "policy": "checkpoints/default.npz",
}
KEYS = ("controller", "speed_cmd", "slope_deg", "mean_stance_knee_deg", "cost_of_transport",
        "speed_error", "max_push_forward_ns", "max_push_backward_ns")

_RUNNER = None  # one cpu.Runner per worker process


def speed_error(mean_speed: float, speed_cmd: float) -> float:
    """|mean_speed - speed_cmd| / speed_cmd: :func:`mjx_walk.metrics.speed_error`."""
    from mjx_walk import metrics

    return float(metrics.speed_error(np, float(mean_speed), float(speed_cmd)))


def _agent(controller: str, policy: str, runner):
    if controller == "lipm":
        from mjx_walk.baseline import LipmAgent

        return LipmAgent(runner.m)
    from mjx_walk import cpu, policy_io

    params, _, _ = policy_io.load_policy(policy)
    return cpu.Descriptive(params)


def _run(controller: str, policy: str, speed: float, slope: float, start: str, duration: float,
         push: tuple[float, float, float] | None) -> dict:
    global _RUNNER
    from mjx_walk import cpu, scenario

    if _RUNNER is None:
        _RUNNER = cpu.Runner()
    warnings.filterwarnings("ignore", module="qpsolvers")
    s, _, _ = _RUNNER.run(_agent(controller, policy, _RUNNER),
                          scenario.make(speed, slope, push, start), duration)
    return {k: float(np.asarray(v)) for k, v in s.items() if np.ndim(v) == 0}


def _survives(cell: dict, c: dict, impulse: float) -> bool:
    """True if the controller survives a push of ``impulse`` N s (sign = direction)."""
    force = impulse / c["push_duration_s"]
    s = _run(cell["controller"], c["policy"], cell["speed_cmd"], cell["slope_deg"], c["start"],
             c["push_run_s"], (force, c["push_duration_s"], c["push_start_s"]))
    return not bool(s["fell"])


def max_push(cell: dict, c: dict, sign: float) -> tuple[float, int]:
    """Largest impulse (N s, magnitude) survived in direction ``sign``, by bisection on
    [0, max_impulse_ns]; and the number of pushed runs it took. 0 where even the smallest
    tested push fells it; ``max_impulse_ns`` where the bracket's top is survived."""
    lo, hi = 0.0, float(c["max_impulse_ns"])
    n = 1
    if _survives(cell, c, sign * hi):
        return hi, n
    for _ in range(int(c["bisect_iters"])):
        mid = 0.5 * (lo + hi)
        n += 1
        if _survives(cell, c, sign * mid):
            lo = mid
        else:
            hi = mid
    return lo, n


def evaluate_cell(args: tuple[dict, dict]) -> dict:
    """One row: the unpushed run's metrics and both push limits (null where it falls)."""
    cell, c = args
    t0 = time.perf_counter()
    s = _run(cell["controller"], c["policy"], cell["speed_cmd"], cell["slope_deg"], c["start"],
             c["duration_s"], None)
    walks = not bool(s["fell"])
    row = dict(cell)
    row.update(walks=walks, fall_time_s=s["fall_time_s"] if not walks else None,
               mean_speed=s["mean_speed"] if walks else None,
               mean_stance_knee_deg=s["mean_stance_knee_deg"] if walks else None,
               cost_of_transport=s["cost_of_transport"] if walks else None,
               speed_error=speed_error(s["mean_speed"], cell["speed_cmd"]) if walks else None,
               torque_use=s["torque_use"] if walks else None,
               cadence_steps_per_s=s["cadence_steps_per_s"] if walks else None,
               max_push_forward_ns=None, max_push_backward_ns=None, push_runs=0)
    if walks:
        fw, n1 = max_push(cell, c, 1.0)
        bw, n2 = max_push(cell, c, -1.0)
        row.update(max_push_forward_ns=fw, max_push_backward_ns=bw, push_runs=n1 + n2)
    row["wall_s"] = time.perf_counter() - t0
    print(_line(row), flush=True)
    return row


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _line(r: dict) -> str:
    return (f"{r['controller']:11s} v={r['speed_cmd']:.2f} slope={r['slope_deg']:+.0f}: "
            f"walks={r['walks']} speed={_fmt(r['mean_speed'], '.3f')} "
            f"err={_fmt(r['speed_error'], '.3f')} knee={_fmt(r['mean_stance_knee_deg'], '.1f')} "
            f"CoT={_fmt(r['cost_of_transport'], '.3f')} tau={_fmt(r['torque_use'], '.4f')} "
            f"push +{_fmt(r['max_push_forward_ns'], '.1f')}"
            f"/-{_fmt(r['max_push_backward_ns'], '.1f')} N s ({r['wall_s']:.0f} s)")


def cells(c: dict) -> list[dict]:
    """The (controller, speed, slope) cells: the speed sweep on flat ground and the slope sweep at
    ``slope_speed`` (their shared cell once)."""
    pts = [(float(v), 0.0) for v in c["speeds"]]
    pts += [(float(c["slope_speed"]), float(s)) for s in c["slopes"]
            if (float(c["slope_speed"]), float(s)) not in pts]
    return [{"controller": k, "speed_cmd": v, "slope_deg": s} for k in c["controllers"]
            for v, s in pts]


def to_markdown(rows: list[dict], c: dict) -> str:
    """Tables of every row, speeds then slopes."""
    head = ("| controller | speed (m/s) | slope (deg) | walks | mean speed | speed error | "
            "stance knee (deg) | CoT | torque use | push fwd (N s) | push back (N s) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")
    out = [f"# Descriptive vs prescriptive (`{c['policy']}` vs the LIPM MPC + task-space QP)\n",
           f"Plain MuJoCo CPU runner, {c['start']} start, {c['duration_s']:.0f} s unpushed runs; "
           f"pushes of {c['push_duration_s']} s on the torso at {c['push_start_s']} s, "
           f"survived = no fall within {c['push_run_s']:.0f} s; bisection on "
           f"[0, {c['max_impulse_ns']}] N s in "
           f"{c['bisect_iters']} halvings. Speed error = |mean speed over the last 5 s - command| /"
           f" command. '-' = the unpushed run fell.\n"]
    for title, sel in (("Speed sweep (flat)", lambda r: r["slope_deg"] == 0.0),
                       (f"Slope sweep ({c['slope_speed']} m/s)",
                        lambda r: r["speed_cmd"] == c["slope_speed"])):
        out.append(f"\n## {title}\n\n" + head)
        for r in sorted((r for r in rows if sel(r)),
                        key=lambda r: (r["speed_cmd"], r["slope_deg"], r["controller"])):
            out.append(f"| {r['controller']} | {r['speed_cmd']:.2f} | {r['slope_deg']:+.0f} | "
                       f"{'yes' if r['walks'] else 'no'} | {_fmt(r['mean_speed'], '.3f')} | "
                       f"{_fmt(r['speed_error'], '.3f')} | "
                       f"{_fmt(r['mean_stance_knee_deg'], '.1f')} | "
                       f"{_fmt(r['cost_of_transport'], '.3f')} | {_fmt(r['torque_use'], '.4f')} | "
                       f"{_fmt(r['max_push_forward_ns'], '.1f')} | "
                       f"{_fmt(r['max_push_backward_ns'], '.1f')} |\n")
    return "".join(out)


def plot(rows: list[dict], c: dict, path: Path) -> None:
    """Metrics vs speed (flat) and vs slope (at slope_speed), one line per controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = (("mean_stance_knee_deg", "stance knee (deg)"), ("cost_of_transport", "CoT"),
               ("speed_error", "speed error"), ("torque_use", "torque use"),
               ("max_push_forward_ns", "push fwd (N s)"), ("max_push_backward_ns",
                                                           "push back (N s)"))
    fig, axes = plt.subplots(2, len(metrics), figsize=(3.2 * len(metrics), 6.0))
    for row_i, (xkey, sel, xlabel) in enumerate((
            ("speed_cmd", lambda r: r["slope_deg"] == 0.0, "speed (m/s)"),
            ("slope_deg", lambda r: r["speed_cmd"] == c["slope_speed"], "slope (deg)"))):
        for col, (key, label) in enumerate(metrics):
            ax = axes[row_i, col]
            for ctrl, mk in zip(c["controllers"], ("o-", "s--"), strict=False):
                pts = sorted((r[xkey], r[key]) for r in rows if sel(r) and r["controller"] == ctrl)
                xs = [p[0] for p in pts]
                ys = [np.nan if p[1] is None else p[1] for p in pts]
                ax.plot(xs, ys, mk, label=ctrl)
                fell = [p[0] for p in pts if p[1] is None]
                ax.plot(fell, [0.0] * len(fell), "x", color=ax.lines[-1].get_color())
            ax.set_xlabel(xlabel)
            ax.set_title(label, fontsize=9)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("descriptive vs prescriptive (x on the axis = fell without a push)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


class _Parser(argparse.ArgumentParser):
    """Bad flags exit 2 with one line on stderr (argparse alone prints the usage too)."""

    def error(self, message: str):  # noqa: D102
        print(f"compare_baseline: {message}", file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    """Parse flags, evaluate every cell (``--workers`` processes) and write JSON, Markdown, PNG."""
    ap = _Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="experiments/results/descriptive_vs_prescriptive",
                    help="output path without suffix")
    ap.add_argument("--speeds", help="comma-separated speeds (m/s)")
    ap.add_argument("--slopes", help="comma-separated slopes (deg)")
    ap.add_argument("--slope-speed", type=float)
    ap.add_argument("--duration", type=float, dest="duration_s")
    ap.add_argument("--push-run", type=float, dest="push_run_s")
    ap.add_argument("--push-start", type=float, dest="push_start_s")
    ap.add_argument("--bisect-iters", type=int)
    ap.add_argument("--max-impulse", type=float, dest="max_impulse_ns")
    ap.add_argument("--controllers")
    ap.add_argument("--policy")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--keep-others", action="store_true",
                    help="keep the rows of the other controllers from the existing OUT.json (its "
                         "grid must be this one): re-measure one side, e.g. after a new policy")
    a = ap.parse_args(argv)
    c = dict(CONFIG)
    try:
        for k in ("speeds", "slopes"):
            if getattr(a, k) is not None:
                c[k] = [float(x) for x in getattr(a, k).split(",") if x.strip()]
        for k in ("slope_speed", "duration_s", "push_run_s", "push_start_s", "bisect_iters",
                  "max_impulse_ns", "policy"):
            if getattr(a, k) is not None:
                c[k] = getattr(a, k)
        if a.controllers is not None:
            c["controllers"] = [x.strip() for x in a.controllers.split(",") if x.strip()]
    except ValueError as e:
        print(f"compare_baseline: bad number: {e}", file=sys.stderr)
        return 2
    nums = c["speeds"] + c["slopes"] + [c["slope_speed"], c["duration_s"], c["push_run_s"],
                                        c["push_start_s"], c["max_impulse_ns"]]
    bad = (not c["speeds"] or not all(np.isfinite(nums)) or min(c["speeds"]) <= 0
           or c["slope_speed"] <= 0 or c["duration_s"] <= 0 or c["push_run_s"] <= 0
           or c["max_impulse_ns"] <= 0 or c["bisect_iters"] < 0 or a.workers < 1
           or not set(c["controllers"]) <= {"descriptive", "lipm"} or not c["controllers"])
    if bad:
        print("compare_baseline: speeds/slope-speed/durations/max-impulse must be finite and > 0,"
              " bisect-iters >= 0, workers >= 1, controllers from descriptive,lipm",
              file=sys.stderr)
        return 2
    if "descriptive" in c["controllers"] and not Path(c["policy"]).exists():
        print(f"compare_baseline: policy file {c['policy']!r} does not exist", file=sys.stderr)
        return 2
    todo = cells(c)
    out = Path(a.out)
    kept = []
    if a.keep_others and out.with_suffix(".json").exists():  # checked before any run
        old = json.loads(out.with_suffix(".json").read_text())
        kept = [r for r in old["rows"] if r["controller"] not in c["controllers"]]
        mine = {(r["speed_cmd"], r["slope_deg"]) for r in todo}
        if {(r["speed_cmd"], r["slope_deg"]) for r in kept} != mine:
            print(f"compare_baseline: --keep-others: {out}.json has another grid", file=sys.stderr)
            return 2
        order = old["meta"]["config"]["controllers"]
        c["controllers"] = order + [k for k in c["controllers"] if k not in order]
    t0 = time.perf_counter()
    if a.workers == 1:
        rows = [evaluate_cell((cell, c)) for cell in todo]
    else:
        with Pool(a.workers) as pool:
            rows = pool.map(evaluate_cell, [(cell, c) for cell in todo], chunksize=1)
    rows = sorted(rows + kept, key=lambda r: c["controllers"].index(r["controller"]))
    out.parent.mkdir(parents=True, exist_ok=True)
    meta = {"config": c, "machine": host.cpu_description(),
            "cpu_count": __import__("os").cpu_count(), "wall_s": time.perf_counter() - t0,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    from mjx_walk.policy_io import atomic_write_text

    atomic_write_text(out.with_suffix(".json"), json.dumps({"meta": meta, "rows": rows},
                                                           indent=1))
    atomic_write_text(out.with_suffix(".md"), to_markdown(rows, c))
    plot(rows, c, out.with_suffix(".png"))
    print(f"wrote {out}.json, .md, .png ({meta['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
