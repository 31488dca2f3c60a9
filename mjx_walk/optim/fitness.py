"""Fitness of a candidate from its per-episode metrics: named terms, weights in the config.

Every term is "higher is better" and roughly in [-1, 1] per episode; the fitness of a candidate is
the weighted sum of the terms averaged over all its episodes (cells x seeds). Each term asks for
one bound of the grid's acceptance test (issue 10): no fall, speed within 10 % of the command
over the last 5 s (after the start transient), stance knee <= 10 deg, cadence <= 2.5 steps/s,
plus effort. Pure jax.numpy/numpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjx_walk.arrays import namespace
from mjx_walk.metrics import accepted, speed_error

KNEE_OK_DEG = 8.0  # stance-knee flexion free of cost (the acceptance bound is 10 deg)
CADENCE_OK = 2.3  # steps/s free of cost (the acceptance bound is 2.5)
# Human walking cadence rises slower than speed, so step length rises with speed: about
# 1.0 + 0.65 v steps/s (1.3 at 0.5 m/s, 1.8 at 1.25, 2.3 at 2; preferred-speed data, e.g.
# Grieve & Gear 1966, Dean 1965). Regions are tuned apart, so this prior is what keeps the step
# length rising from one speed to the next.
HUMAN_CADENCE = (1.0, 0.65)  # steps/s = a + b v
# Torque chatter (metrics ``torque_chatter``: RMS change of the torque per 4 ms control period, /
# limit) free of cost. Gains at the edge of the sampled loop's stability make the torques jump
# every period (the shipped policy: about 0.1-0.15 at the hips and knees), and such a loop breaks
# under any actuation delay (issue 13).
CHATTER_OK = 0.03

DEFAULT_WEIGHTS = {
    "survival": 3.0,  # fraction of the episode before a fall
    "speed": 2.0,  # 1 - |mean speed - command| / command over the last 5 s, floored at -1
    "speed_ok": 1.0,  # 1 where the mean speed is within 10 % of the command (and no fall)
    "accepted": 2.0,  # 1 where the run meets every acceptance bound (metrics.accepted)
    "cot": 0.3,  # minus the cost of transport (capped at 2)
    "knee": 1.5,  # minus the mean stance-knee flexion beyond KNEE_OK_DEG, per 10 deg
    "cadence": 1.0,  # minus the cadence beyond CADENCE_OK, per step/s
    "torque": 0.3,  # minus the mean squared normalised joint torque
    "human_cadence": 0.7,  # minus |cadence - HUMAN_CADENCE(v)|, per step/s
    "smooth": 0.0,  # minus the torque chatter beyond CHATTER_OK, per 0.1 (robust_regions: 1.0)
}


def _survival(s, cmd, duration, xp):
    return xp.where(s["fell"], s["fall_time_s"], duration) / duration


def _speed_err(s, cmd, xp):
    return speed_error(xp, s["mean_speed"], cmd)


def _speed(s, cmd, duration, xp):
    return xp.where(s["fell"], -1.0, xp.maximum(1.0 - _speed_err(s, cmd, xp), -1.0))


def _speed_ok(s, cmd, duration, xp):
    return xp.where(s["fell"] | (_speed_err(s, cmd, xp) > 0.1), 0.0, 1.0)


def _accepted(s, cmd, duration, xp):
    ok = accepted(xp, s["fell"], s["mean_speed"], cmd, s["mean_stance_knee_deg"],
                  s["cadence_steps_per_s"])
    return xp.where(ok, 1.0, 0.0)


def _cot(s, cmd, duration, xp):
    return -xp.minimum(xp.where(s["fell"], 2.0, s["cost_of_transport"]), 2.0)


def _knee(s, cmd, duration, xp):
    return -xp.maximum(s["mean_stance_knee_deg"] - KNEE_OK_DEG, 0.0) / 10.0


def _cadence(s, cmd, duration, xp):
    c = xp.where(s["fell"], CADENCE_OK + 1.0, s["cadence_steps_per_s"])
    return -xp.maximum(c - CADENCE_OK, 0.0)


def _human_cadence(s, cmd, duration, xp):
    c = xp.where(s["fell"], 0.0, s["cadence_steps_per_s"])
    return -xp.abs(c - (HUMAN_CADENCE[0] + HUMAN_CADENCE[1] * cmd))


def _torque(s, cmd, duration, xp):
    return -s["torque_use"]


def _smooth(s, cmd, duration, xp):
    c = xp.where(s["fell"], CHATTER_OK + 0.2, s["torque_chatter"])
    return -xp.maximum(c - CHATTER_OK, 0.0) / 0.1


TERMS = {"survival": _survival, "speed": _speed, "speed_ok": _speed_ok, "accepted": _accepted,
         "cot": _cot,
         "knee": _knee, "cadence": _cadence, "torque": _torque, "human_cadence": _human_cadence,
         "smooth": _smooth}


def terms(summary: dict, speed_cmd: Any, duration: float) -> dict:
    """Per-episode fitness terms from a metric summary (any leading axes)."""
    xp = namespace(summary["mean_speed"])
    return {k: f(summary, speed_cmd, duration, xp) for k, f in TERMS.items()}


def aggregate(term_values: dict, weights: dict, axis: int = -1) -> tuple[Any, dict]:
    """Weighted fitness averaged over ``axis`` (the episodes) and the per-term means."""
    xp = namespace(*term_values.values())
    means = {k: xp.mean(v, axis=axis) for k, v in term_values.items()}
    total = sum(weights.get(k, 0.0) * means[k] for k in means)
    return total, means


RUN_KEYS = ("fall_time_s", "mean_speed", "cost_of_transport", "mean_stance_knee_deg",
            "cadence_steps_per_s", "torque_use", "torque_chatter")


def of_runs(runs: list[dict], duration: float, weights: dict | None = None) -> float:
    """The fitness of a set of ``replay`` JSON runs (the plain-MuJoCo sweeps' score): the same
    terms and weights as the ES, averaged over the runs."""
    s = {k: np.array([r[k] if r[k] is not None else -1.0 for r in runs], dtype=float)
         for k in RUN_KEYS}
    s["fell"] = np.array([r["fell"] for r in runs])
    t = terms(s, np.array([r["speed_cmd"] for r in runs]), duration)
    total, _ = aggregate(t, DEFAULT_WEIGHTS if weights is None else weights)
    return float(total)
