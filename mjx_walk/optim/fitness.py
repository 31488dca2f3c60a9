"""Fitness of a candidate from its per-episode metrics: named terms, weights in the config.

Every term is "higher is better" and roughly in [-1, 1] per episode; the fitness of a candidate is
the weighted sum of the terms averaged over all its episodes (cells x seeds). Pure jax.numpy/numpy.
"""

from __future__ import annotations

from typing import Any

from mjx_walk.arrays import namespace

DEFAULT_WEIGHTS = {
    "survival": 3.0,  # fraction of the episode before a fall
    "speed": 2.0,  # 1 - |mean speed - command| / command, floored at -1
    "cot": 0.3,  # minus the cost of transport (capped at 2)
    "knee": 0.5,  # minus the stance-knee flexion beyond 15 deg, per 15 deg
    "torque": 0.3,  # minus the mean squared normalised joint torque
}


def terms(summary: dict, speed_cmd: Any, duration: float) -> dict:
    """Per-episode fitness terms from a metric summary (any leading axes)."""
    xp = namespace(summary["mean_speed"])
    fell = summary["fell"]
    alive = xp.where(fell, summary["fall_time_s"], duration) / duration
    err = xp.abs(summary["mean_speed"] - speed_cmd) / xp.maximum(speed_cmd, 0.1)
    speed = xp.where(fell, -1.0, xp.maximum(1.0 - err, -1.0))
    cot = -xp.minimum(xp.where(fell, 2.0, summary["cost_of_transport"]), 2.0)
    knee = -xp.maximum(summary["mean_stance_knee_deg"] - 15.0, 0.0) / 15.0
    torque = -summary["torque_use"]
    return {"survival": alive, "speed": speed, "cot": cot, "knee": knee, "torque": torque}


def aggregate(term_values: dict, weights: dict, axis: int = -1) -> tuple[Any, dict]:
    """Weighted fitness averaged over ``axis`` (the episodes) and the per-term means."""
    xp = namespace(*term_values.values())
    means = {k: xp.mean(v, axis=axis) for k, v in term_values.items()}
    total = sum(weights.get(k, 0.0) * means[k] for k in means)
    return total, means
