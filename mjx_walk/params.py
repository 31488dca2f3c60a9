"""The controller's parameter pytree: names, shapes, defaults and bounds in ONE place.

A parameter set is a plain ``dict[str, np.ndarray]`` (a pytree for JAX, plain data for numpy).
Posture policies and other functions of the command are linear in the features
``phi(v, sigma) = [1, v, sigma, v^2, v sigma]`` (:func:`features`), so one parameter set covers the
whole speed x slope grid. ``tunable`` entries form the flat vector the optimisers search;
the others (IP tables, mode switches) travel with the policy but are not searched by ES.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

N_FEAT = 5
IP_TABLE_SHAPE = (10, 32)  # (v_des grid, omega grid) of mjx_walk.ip_policy


def features(xp, v, sigma):
    """Policy features ``[1, v, sigma, v^2, v sigma]`` (v in m/s, sigma in rad); last axis 5."""
    one = xp.ones_like(v)
    return xp.stack([one, v, sigma, v * v, v * sigma], axis=-1)


@dataclasses.dataclass(frozen=True)
class Entry:
    """One named parameter: default value, elementwise bounds, whether ES searches it."""

    default: tuple | float
    low: tuple | float
    high: tuple | float
    tunable: bool = True
    doc: str = ""

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = np.asarray(self.default, dtype=np.float64)
        lo = np.broadcast_to(np.asarray(self.low, dtype=np.float64), d.shape).copy()
        hi = np.broadcast_to(np.asarray(self.high, dtype=np.float64), d.shape).copy()
        return d, lo, hi


def _poly(c0, lo0, hi0, c=(0.0, 0.0, 0.0, 0.0), span=(1.0, 1.0, 1.0, 1.0), doc=""):
    lo = (lo0,) + tuple(-s for s in span)
    hi = (hi0,) + tuple(span)
    return Entry((c0,) + tuple(c), lo, hi, True, doc)


SPEC: dict[str, Entry] = {
    # --- posture policies, functions of (v_des, slope) --------------------------------------
    "torso": _poly(0.04, -0.3, 0.5, (0.03, -0.3, 0.0, 0.0), (0.3, 1.5, 0.2, 1.0),
                   doc="torso pitch from true vertical, rad (+ = lean forward)"),
    "st_knee": _poly(0.06, 0.0, 0.5, doc="stance knee flexion target, rad"),
    "sw_knee": _poly(0.08, 0.0, 0.6, doc="swing knee flexion at touchdown, rad"),
    "sw_flex": _poly(0.9, 0.3, 1.6, doc="swing knee flexion in early swing, rad"),
    "flex_time": _poly(0.22, 0.08, 0.45, (-0.04, 0.0, 0.0, 0.0), (0.2, 0.5, 0.1, 0.5),
                       doc="duration of the early-swing knee flexion, s"),
    "step_angle": _poly(0.18, 0.08, 0.5, (0.06, 0.0, 0.0, 0.0), (0.2, 1.0, 0.1, 0.5),
                        doc="nominal IP step angle theta* of the target gait, rad"),
    # --- balance: foot placement -------------------------------------------------------------
    "fp_gain": Entry(0.5, 0.0, 2.0, doc="blend of the IP policy's correction to theta*"),
    "fp_kv": Entry(0.12, -0.2, 0.6, doc="continuous swing-target feedback on CoM speed, rad/(m/s)"),
    "ip_mode": Entry(0.0, 0.0, 1.0, tunable=False, doc="0 analytic IP policy, 1 learned table"),
    "ip_theta_table": Entry(np.full(IP_TABLE_SHAPE, 0.25).tolist(), 0.0, 0.8, tunable=False,
                            doc="learned IP policy theta_sw(v_des, omega), rad"),
    "ip_push_table": Entry(np.zeros(IP_TABLE_SHAPE).tolist(), 0.0, 60.0, tunable=False,
                           doc="learned IP policy push-off p(v_des, omega), N s"),
    # --- balance: velocity control (linear policy on the orbital-state error) -----------------
    "vel_gain": Entry((60.0, 20.0), (0.0, 0.0), (600.0, 300.0),
                      doc="ankle torque per orbital error [dE (J/kg), dL (m^2/s)], N m"),
    "vel_bias": _poly(0.0, -30.0, 30.0, span=(20.0, 100.0, 10.0, 50.0),
                      doc="stance ankle bias torque, N m"),
    "po_gain": Entry(4.0, 0.0, 20.0, doc="push-off ankle torque per unit impulse, N m/(N s)"),
    "po_phase": Entry(0.75, 0.3, 1.2, doc="push-off starts at this fraction of theta_sw"),
    # --- joint PD gains ---------------------------------------------------------------------
    "torso_pd": Entry((900.0, 90.0), (100.0, 10.0), (3000.0, 400.0), doc="N m/rad, N m s/rad"),
    "swing_hip_pd": Entry((800.0, 60.0), (50.0, 2.0), (2000.0, 200.0), doc="N m/rad, N m s/rad"),
    "knee_pd": Entry((600.0, 20.0), (50.0, 1.0), (2000.0, 150.0), doc="stance knee"),
    "swing_knee_pd": Entry((200.0, 10.0), (20.0, 1.0), (1000.0, 80.0), doc="swing knee"),
    "ankle_pd": Entry((60.0, 3.0), (5.0, 0.2), (300.0, 30.0), doc="swing ankle"),
    "foot_flat_kp": Entry(0.0, 0.0, 1000.0, doc="stance foot rolled onto its heel: N m/rad"),
    "st_ankle_damp": Entry(5.0, 0.0, 60.0, doc="stance ankle damping, N m s/rad"),
    "min_swing": Entry(0.15, 0.05, 0.4, doc="earliest touchdown after the last one, s"),
}

NAMES: tuple[str, ...] = tuple(SPEC)
TUNABLE: tuple[str, ...] = tuple(k for k, e in SPEC.items() if e.tunable)


def default_params() -> dict[str, np.ndarray]:
    """The hand-set default parameter set (float64 numpy arrays)."""
    return {k: e.arrays()[0] for k, e in SPEC.items()}


def bounds() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Elementwise (low, high) dicts for every entry."""
    lo = {k: e.arrays()[1] for k, e in SPEC.items()}
    hi = {k: e.arrays()[2] for k, e in SPEC.items()}
    return lo, hi


def shapes() -> dict[str, tuple[int, ...]]:
    return {k: e.arrays()[0].shape for k, e in SPEC.items()}


def flatten(params: dict[str, Any], names: tuple[str, ...] = TUNABLE) -> np.ndarray:
    """Concatenate the named entries into one flat float vector (optimiser view)."""
    return np.concatenate([np.ravel(np.asarray(params[k], dtype=np.float64)) for k in names])


def unflatten(xp, flat, base: dict[str, Any], names: tuple[str, ...] = TUNABLE) -> dict[str, Any]:
    """Inverse of :func:`flatten`: replace the named entries of ``base`` from ``flat`` (last axis).

    Works on numpy or jax arrays; ``flat`` may carry leading batch axes.
    """
    out = dict(base)
    i = 0
    sh = shapes()
    for k in names:
        n = int(np.prod(sh[k]))
        out[k] = xp.reshape(flat[..., i : i + n], flat.shape[:-1] + sh[k])
        i += n
    return out


def flat_bounds(names: tuple[str, ...] = TUNABLE) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = bounds()
    return flatten(lo, names), flatten(hi, names)


def flat_scale(names: tuple[str, ...] = TUNABLE) -> np.ndarray:
    """A per-coordinate search scale for ES (a tenth of the bound width)."""
    lo, hi = flat_bounds(names)
    return 0.1 * (hi - lo)


def check(params: dict[str, Any]) -> list[str]:
    """Validation errors of a parameter dict (missing/unknown names, shapes, non-finite)."""
    errs = []
    sh = shapes()
    for k in NAMES:
        if k not in params:
            errs.append(f"missing parameter '{k}'")
            continue
        a = np.asarray(params[k])
        if a.shape != sh[k]:
            errs.append(f"parameter '{k}' has shape {a.shape}, expected {sh[k]}")
        elif not np.issubdtype(a.dtype, np.number):
            errs.append(f"parameter '{k}' is not numeric")
        elif not np.all(np.isfinite(a)):
            errs.append(f"parameter '{k}' has non-finite values")
    for k in params:
        if k not in SPEC:
            errs.append(f"unknown parameter '{k}'")
    return errs
