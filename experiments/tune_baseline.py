"""Tune the LIPM baseline's gains on the CPU runner: a (1+1) mutation-only evolution strategy.

The descriptive controller was tuned by CMA-ES over batched MJX rollouts; the baseline's task-space
QP is CPU code (OSQP per control step), so it cannot ride that machinery. This is the same idea at
CPU scale: mutate ~40 % of the parameters (Gaussian, ``sigma`` of each range; log-scale for gains),
play every scenario in plain MuJoCo, keep the candidate if its fitness is lower. Fitness per
scenario: the speed error ``|mean_speed - v| / v`` (capped at 1), or 5 + 5 (1 - t_fall / T) for
a fall. Every candidate is appended to ``OUT.jsonl``; the best so far is ``OUT.best.json`` in
:class:`mjx_walk.baseline.LipmConfig` keyword form (``mpc.*`` / ``qp.*`` for the nested configs).

    python experiments/tune_baseline.py [--out runs/lipm_tune] [--seed 0] [--iters 200]
        [--init BEST.json] [--duration 7]

The shipped ``LipmConfig`` defaults came from runs of this search (see the README's baseline
section for the measured result).
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

# name: (low, high); log-scale search for the gains that span decades
SPACE = {
    "com_height": (0.76, 0.87), "kp_com_x": (0.0, 20.0), "kd_com_x": (0.0, 10.0),
    "kp_com_z": (40.0, 300.0), "kd_com_z": (5.0, 40.0), "w_pitch": (0.05, 5.0),
    "kp_pitch": (20.0, 200.0), "w_swing": (0.5, 10.0), "w_swing_z": (0.5, 10.0),
    "lift": (0.08, 0.35), "descend": (0.2, 0.5), "swing_height": (0.02, 0.08),
    "early": (0.0, 0.05), "dist_gain": (0.0, 0.8), "speed_ki": (0.0, 0.8),
    "mpc.r_step": (0.05, 10.0), "mpc.step_time": (0.35, 0.55), "qp.cop_margin": (0.0, 0.03),
    "kp_swing": (100.0, 600.0), "first_step_time": (0.2, 0.45), "mpc.step_max": (0.4, 0.65),
    "mpc.q_pos": (0.0, 3.0), "land_speed": (0.05, 0.5), "qp.limit_margin": (0.0, 0.1),
    "step_time_slope": (-0.25, 0.0), "accel_max": (0.2, 1.5),
}
LOG_SCALE = ("kp_com_z", "kp_pitch", "kp_swing", "mpc.r_step")
# (speed m/s, start, slope deg): the cases the issue asks the baseline to walk
CASES = [(0.65, "rest", 0.0), (1.0, "walking", 0.0), (0.4, "walking", 0.0), (0.65, "walking", 5.0),
         (1.0, "rest", 0.0)]


def to_config(x: dict):
    """A flat ``{name: value}`` (``mpc.step_time`` style) as a :class:`LipmConfig`."""
    from mjx_walk.baseline import LipmConfig, MPCConfig, TSCConfig

    kw: dict = {"mpc": {}, "qp": {}}
    for k, v in x.items():
        if "." in k:
            a, b = k.split(".")
            kw[a][b] = float(v)
        else:
            kw[k] = float(v)
    mpc, qp = kw.pop("mpc"), kw.pop("qp")
    return LipmConfig(mpc=MPCConfig(**mpc), qp=TSCConfig(**qp), **kw)


def defaults() -> dict:
    """The current ``LipmConfig`` defaults in the flat form of :data:`SPACE`."""
    from mjx_walk.baseline import LipmConfig

    c = LipmConfig()
    out = {}
    for k in SPACE:
        if "." in k:
            a, b = k.split(".")
            out[k] = float(getattr(getattr(c, a), b))
        else:
            out[k] = float(getattr(c, k))
    return out


def fitness(x: dict, runner, duration: float, stop_above: float = np.inf) -> tuple[float, list]:
    """Sum over :data:`CASES` of the per-scenario fitness (lower is better) and the per-case
    (fell, mean speed m/s, stance knee deg); stops early once the sum exceeds ``stop_above``."""
    from mjx_walk import scenario
    from mjx_walk.baseline import LipmAgent

    cfg = to_config(x)
    f, res = 0.0, []
    for v, start, slope in CASES:
        s, _, _ = runner.run(LipmAgent(runner.m, cfg), scenario.make(v, slope, None, start),
                             duration)
        fell = bool(s["fell"])
        err = abs(float(s["mean_speed"]) - v) / v
        f += 5.0 + 5.0 * (1.0 - float(s["fall_time_s"]) / duration) if fell else min(err, 1.0)
        res.append((fell, round(float(s["mean_speed"]), 3),
                    round(float(s["mean_stance_knee_deg"]), 1)))
        if f > stop_above:
            break
    return f, res


class _Parser(argparse.ArgumentParser):
    """Bad flags exit 2 with one line on stderr (argparse alone prints the usage too)."""

    def error(self, message: str):  # noqa: D102
        print(f"tune_baseline: {message}", file=sys.stderr)
        sys.exit(2)


def main(argv: list[str] | None = None) -> int:
    """Run the search; see the module docstring."""
    ap = _Parser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/lipm_tune")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--sigma", type=float, default=0.15)
    ap.add_argument("--duration", type=float, default=7.0)
    ap.add_argument("--init", help="a best.json to start from (else the LipmConfig defaults)")
    a = ap.parse_args(argv)
    if a.iters < 0 or not (0.0 < a.sigma <= 1.0) or not (2.0 <= a.duration <= 60.0):
        print("tune_baseline: --iters >= 0, 0 < --sigma <= 1, 2 <= --duration <= 60",
              file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore", module="osqp")
    from mjx_walk import cpu

    runner = cpu.Runner()
    rng = np.random.default_rng(a.seed)
    x = defaults()
    if a.init:
        x.update({k: float(v) for k, v in json.loads(Path(a.init).read_text()).items()
                  if k in SPACE})
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    log = out.with_suffix(".jsonl").open("a")
    best, res = fitness(x, runner, a.duration)
    log.write(json.dumps({"iter": 0, "f": best, "res": res, "x": x, "best": True}) + "\n")
    for it in range(1, a.iters + 1):
        y = dict(x)
        for k, (lo, hi) in SPACE.items():
            if rng.random() < 0.4:
                if k in LOG_SCALE:
                    v = np.exp(np.log(x[k]) + 2.0 * a.sigma * rng.standard_normal())
                else:
                    v = x[k] + a.sigma * (hi - lo) * rng.standard_normal()
                y[k] = float(np.clip(v, lo, hi))
        f, res = fitness(y, runner, a.duration, stop_above=best + 5.0)
        better = f < best
        log.write(json.dumps({"iter": it, "f": f, "res": res, "x": y, "best": better}) + "\n")
        log.flush()
        print(f"iter {it}: f={f:.3f} best={min(f, best):.3f} {res}", flush=True)
        if better:
            x, best = y, f
            out.with_suffix(".best.json").write_text(json.dumps(x, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["CASES", "SPACE", "defaults", "fitness", "to_config"]
