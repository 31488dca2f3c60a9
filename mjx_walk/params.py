"""The controller's parameter pytree: names, shapes, defaults and bounds in ONE place.

A parameter set is a plain ``dict[str, np.ndarray]`` (a pytree for JAX, plain data for numpy).

Local control over the command (policy format 2): every function of the command is a table over
knots, interpolated piecewise-linearly, so each region of the speed x slope grid has parameters of
its own and tuning one speed cannot spoil another.

* ``table`` entries (the posture and nominal-gait policies of the paper, functions of
  ``(v_des, sigma)``): shape ``(NV, NS)`` over :data:`SPEED_KNOTS` x :data:`SLOPE_KNOTS_DEG`,
  bilinear in between, held constant beyond the outermost knots.
* ``sched`` entries (balance and joint-level gains): shape ``(NV,) + shape``, scheduled over
  :data:`SPEED_KNOTS`, piecewise-linear in speed.
* ``slope_sched`` entries (the push-off gain and phase ``po_gain``, ``po_phase``,
  controller_version 5; the speed trim ``speed_trim``, controller_version 7): a ``sched``
  entry with a slope axis, shape ``(NV, NS) + shape`` over speed x slope knots, bilinear like a
  ``table`` but written as the level-ground column plus slope-weighted differences to it
  (:func:`slope_sched_value`), so that a value constant over slopes (a file older than the axis,
  :func:`conform`) gives the old scheduled value bit for bit on any slope.
* ``ip_table`` entries (the learned IP foot-placement tables ``ip_theta_table``,
  ``ip_push_table``): shape :data:`IP_TABLE_SHAPE` = (v_des grid, slope knots, omega grid);
  :func:`at_command` blends the slope axis with the same tent weights in slope as the ``table``
  entries, so the controller reads a (v_des, omega) table of :mod:`mjx_walk.ip_policy`. Not
  searched by ES. Files without the slope axis load with the table on every slope knot
  (:func:`conform`).
* ``fixed`` entries (mode switches) travel with the policy but are not searched.

The speed knots are the paper's grid speeds, so on a grid speed only that knot's parameters act:
the regional ES of :mod:`mjx_walk.optim.es` tunes each speed row independently and the pieces
combine exactly. What a policy file means is the schema of each parameter (:class:`Entry`:
its shape, and ``absent``, what a file without it means), applied by :func:`conform`; there are
no per-version converters.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import numpy as np

SPEED_KNOTS: tuple[float, ...] = tuple(round(0.2 * i, 6) for i in range(1, 11))  # m/s
SLOPE_KNOTS_DEG: tuple[float, ...] = (-10.0, 0.0, 10.0)
NV, NS = len(SPEED_KNOTS), len(SLOPE_KNOTS_DEG)
_SLOPE_KNOTS_RAD = tuple(float(x) for x in np.deg2rad(SLOPE_KNOTS_DEG))
# (v_des grid, slope knots, omega grid): mjx_walk.ip_policy's (v_des, omega) table per slope knot
IP_TABLE_SHAPE = (10, NS, 32)
IP_TABLE_SHAPE_V2 = (10, 32)  # controller_version <= 2: one (v_des, omega) table for every slope
_FLAT = SLOPE_KNOTS_DEG.index(0.0)  # the slope knot that ip_table_value reproduces exactly


def speed_index(speed: float) -> int:
    """Index of the speed knot ``speed`` (m/s; rounded to 1e-6). Raises ValueError off the knots."""
    return SPEED_KNOTS.index(round(float(speed), 6))


def slope_index(slope_deg: float) -> int:
    """Index of the slope knot ``slope_deg`` (deg; rounded to 1e-6). Raises ValueError off them."""
    return SLOPE_KNOTS_DEG.index(round(float(slope_deg), 6))


def _tent(xp, x, knots):
    """Piecewise-linear interpolation weights of ``x`` over sorted ``knots`` (new last axis),
    held constant outside; the weights sum to 1 and are one-hot at a knot."""
    k, below, above = _knot_gaps(tuple(knots))
    x = xp.clip(x, k[0], k[-1])[..., None]
    w = xp.where(x <= k, 1.0 - (k - x) / below, 1.0 - (x - k) / above)
    return xp.clip(w, 0.0, 1.0)


@functools.cache
def _knot_gaps(knots: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = np.asarray(knots, dtype=np.float64)
    d = np.diff(k)
    return k, np.concatenate([d[:1], d]), np.concatenate([d, d[-1:]])  # gaps below / above


def speed_weights(xp, v):
    """(..., NV) interpolation weights of the commanded speed ``v`` (m/s) over the speed knots."""
    return _tent(xp, v, SPEED_KNOTS)


def slope_weights(xp, sigma):
    """(..., NS) interpolation weights of the slope ``sigma`` (rad) over the slope knots."""
    return _tent(xp, sigma, _SLOPE_KNOTS_RAD)


def features(xp, v, sigma):
    """(..., NV, NS) bilinear weights of the command ``(v m/s, sigma rad)`` over the knots; a
    ``table`` policy's value is ``(features * table).sum((-2, -1))``."""
    return speed_weights(xp, v)[..., :, None] * slope_weights(xp, sigma)[..., None, :]


def table_value(xp, phi, table):
    """Value of a ``table`` entry (NV, NS) at the command whose :func:`features` are ``phi``."""
    return (phi * table).sum((-2, -1))


def ip_table_value(xp, ws, table):
    """An ``ip_table`` entry (nv, NS, nw) at slope weights ``ws`` (..., NS) (:func:`slope_weights`):
    the (..., nv, nw) table of :mod:`mjx_walk.ip_policy` at that slope, piecewise-linear in slope
    between the knots. Written as the flat slice plus the weighted differences to it, so that a
    table constant over slopes (a converted version-2 file) and flat ground give that slice
    bit-exactly."""
    flat = table[:, _FLAT, :]
    return flat + (ws[..., None, :, None] * (table - flat[:, None, :])).sum(-2)


def ip_tables_by_slope(slices) -> np.ndarray:
    """One ``ip_table`` entry (nv, NS, nw) from NS (v_des, omega) tables, one per slope knot in
    :data:`SLOPE_KNOTS_DEG` order (pass ``[t] * NS`` for one table on every slope)."""
    a = np.stack([np.asarray(t, dtype=np.float64) for t in slices], axis=1)
    if a.shape != IP_TABLE_SHAPE:
        raise ValueError(f"IP tables: {len(slices)} slices of shape "
                         f"{np.shape(slices[0]) if len(slices) else None}, expected {NS} of "
                         f"shape {IP_TABLE_SHAPE_V2}")
    return a


def sched_value(xp, wv, gain):
    """Value of a ``sched`` entry ``(NV,) + shape`` at speed weights ``wv`` (NV,)."""
    return (wv.reshape((-1,) + (1,) * (gain.ndim - 1)) * gain).sum(0)


def slope_sched_value(xp, wv, ws, gain):
    """Value of a ``slope_sched`` entry ``(NV, NS) + shape`` at speed weights ``wv`` (NV,) and
    slope weights ``ws`` (NS,): the level-ground column's scheduled value plus the slope-weighted
    differences of the other columns to it (bilinear; exact for a slope-constant entry)."""
    flat = gain[:, _FLAT]
    ws_b = ws.reshape((1, -1) + (1,) * (gain.ndim - 2))
    return sched_value(xp, wv, flat) + sched_value(xp, wv, (ws_b * (gain - flat[:, None])).sum(1))


def legacy_features(xp, v, sigma):
    """Format-1 policy features ``[1, v, sigma, v^2, v sigma]`` (v in m/s, sigma in rad)."""
    one = xp.ones_like(v)
    return xp.stack([one, v, sigma, v * v, v * sigma], axis=-1)


def _knot_grid():
    v, s = np.meshgrid(np.asarray(SPEED_KNOTS), np.deg2rad(SLOPE_KNOTS_DEG), indexing="ij")
    return v, s


@dataclasses.dataclass(frozen=True)
class Entry:
    """One named parameter: default value, elementwise bounds, kind, documentation.

    ``kind``: ``table`` (NV, NS) over speed x slope knots, ``sched`` (NV,) + shape over speed
    knots, ``slope_sched`` (NV, NS) + shape over speed x slope knots, ``ip_table``
    (:data:`IP_TABLE_SHAPE`, slope-blended, not searched), ``fixed`` (not searched by ES).
    ``legacy``: the polynomial coefficients (tables), the scalar (sched entries) or the one
    (v_des, omega) table (ip tables) the default is built from. ``absent``: the value a policy
    file without this parameter means (a file older than it; broadcast over the knots like
    ``low``), None if every file must hold it (:func:`conform`).
    """

    legacy: tuple | float
    low: tuple | float
    high: tuple | float
    kind: str = "sched"
    doc: str = ""
    absent: tuple | float | None = None  # what a file without it means (None: required)

    @property
    def tunable(self) -> bool:
        return self.kind not in ("fixed", "ip_table")

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = from_legacy_value(self, np.asarray(self.legacy, dtype=np.float64))
        lo = np.broadcast_to(_knotwise(self, self.low), d.shape).copy()
        hi = np.broadcast_to(_knotwise(self, self.high), d.shape).copy()
        return d, lo, hi


def _knotwise(e: Entry, b) -> np.ndarray:
    b = np.asarray(b, dtype=np.float64)
    lead = {"sched": (NV,), "slope_sched": (NV, NS)}.get(e.kind, ())
    return np.broadcast_to(b, lead + b.shape)


def from_legacy_value(e: Entry, old: np.ndarray) -> np.ndarray:
    """A format-2 value from a format-1 value of the same entry (sampled at the knots)."""
    old = np.asarray(old, dtype=np.float64)
    if e.kind == "table":
        v, s = _knot_grid()
        return (legacy_features(np, v, s) * old).sum(-1)
    if e.kind in ("sched", "slope_sched"):
        return _knotwise(e, old).copy()
    if e.kind == "ip_table":
        return ip_tables_by_slope([old] * NS)
    return old


def _table(legacy, lo, hi, doc):
    c = tuple(legacy) + (0.0,) * (5 - len(legacy))
    return Entry(c, lo, hi, "table", doc)


SPEC: dict[str, Entry] = {
    # --- posture policies, functions of (v_des, slope) --------------------------------------
    "torso": _table((0.04, 0.03, -0.3), -0.3, 0.5,
                    "torso pitch from true vertical, rad (+ = lean forward)"),
    "st_knee": _table((0.06,), 0.0, 0.5, "stance knee flexion target, rad"),
    "sw_knee": _table((0.08,), 0.0, 0.9, "swing knee flexion at touchdown, rad"),
    "sw_flex": _table((0.9,), 0.3, 1.6, "swing knee flexion in early swing, rad"),
    "flex_time": _table((0.22, -0.04), 0.08, 0.45, "duration of the early-swing knee flexion, s"),
    "step_angle": _table((0.18, 0.06), 0.08, 0.5, "nominal IP step angle theta* of the gait, rad"),
    "vel_bias": _table((0.0,), -30.0, 30.0, "stance ankle bias torque, N m"),
    # --- balance: foot placement -------------------------------------------------------------
    "fp_gain": Entry(0.5, 0.0, 2.0, doc="blend of the IP policy's correction to theta*"),
    "fp_kv": Entry(0.12, -0.2, 0.6, doc="continuous swing-target feedback on CoM speed, rad/(m/s)"),
    "back_step": Entry(1.0, 0.0, 1.0, "fixed",
                       doc="1: step back behind the capture point when the IP falls back "
                           "(controller_version 4); 0: no back step (older files)",
                       absent=0.0),
    "ip_mode": Entry(0.0, 0.0, 1.0, "fixed", doc="0 analytic IP policy, 1 learned table"),
    "ip_theta_table": Entry(np.full(IP_TABLE_SHAPE_V2, 0.25).tolist(), 0.0, 0.8, "ip_table",
                            doc="learned IP policy theta_sw(v_des, slope, omega), rad"),
    "ip_push_table": Entry(np.zeros(IP_TABLE_SHAPE_V2).tolist(), 0.0, 60.0, "ip_table",
                           doc="learned IP policy push-off p(v_des, slope, omega), N s"),
    # --- balance: velocity control (linear policy on the orbital-state error) -----------------
    "vel_gain": Entry((60.0, 20.0), (0.0, 0.0), (600.0, 300.0),
                      doc="ankle torque per orbital error [dE (J/kg), dL (m^2/s)], N m"),
    "po_gain": Entry(4.0, 0.0, 20.0, "slope_sched",
                     doc="push-off ankle torque per unit impulse, N m/(N s), over speed x slope "
                         "(controller_version 5; a per-speed schedule before)"),
    "po_phase": Entry(0.75, 0.3, 1.2, "slope_sched",
                      doc="push-off starts at this fraction of theta_sw, over speed x slope "
                          "(controller_version 5; a per-speed schedule before)"),
    # --- joint PD gains ---------------------------------------------------------------------
    "torso_pd": Entry((900.0, 90.0), (100.0, 10.0), (3000.0, 400.0), doc="N m/rad, N m s/rad"),
    "swing_hip_pd": Entry((800.0, 60.0), (50.0, 2.0), (2000.0, 200.0), doc="N m/rad, N m s/rad"),
    "knee_pd": Entry((600.0, 20.0), (50.0, 1.0), (2000.0, 150.0), doc="stance knee"),
    "swing_knee_pd": Entry((200.0, 10.0), (20.0, 1.0), (1000.0, 80.0), doc="swing knee"),
    "ankle_pd": Entry((60.0, 3.0), (5.0, 0.2), (300.0, 30.0), doc="swing ankle"),
    "foot_flat_kp": Entry(0.0, 0.0, 1000.0, doc="stance foot rolled onto its heel: N m/rad"),
    "st_ankle_damp": Entry(5.0, 0.0, 60.0, doc="stance ankle damping, N m s/rad"),
    "min_swing": Entry(0.15, 0.05, 0.4, doc="earliest touchdown after the last one, s"),
    # --- actuation-latency predictor (controller_version 6) ----------------------------------
    "pred_lead": Entry(0.0, 0.0, 0.012,
                       doc="the joint loops see the joint angles, rates and torso pitch predicted "
                           "this far ahead (s), from their rates and last-period accelerations; "
                           "0 = as measured (files before version 6)",
                       absent=0.0),
    "pred_smith": Entry(0.0, 0.0, 1.5,
                        doc="the latency predictor also counts the torques commanded and not yet "
                            "acting, times this (a Smith predictor over round(pred_lead / 4 ms) "
                            "periods; controller_version 8); 0 = off (files before version 8)",
                        absent=0.0),
    # --- speed trim (controller_version 7) ----------------------------------------------------
    "speed_trim": Entry((0.0, 0.4, 0.1), (0.0, 0.0, 0.02), (0.6, 0.6, 0.5), "slope_sched",
                        doc="[gain, max, err_max] over speed x slope: at each touchdown past the "
                            "start the command the IP layer aims at moves by gain x (command - "
                            "step speed, clipped to +-err_max m/s), m/s per m/s, held within "
                            "+-max (m/s); gain 0 = off (files before version 7)",
                        absent=(0.0, 0.4, 0.1)),
}

NAMES: tuple[str, ...] = tuple(SPEC)
TUNABLE: tuple[str, ...] = tuple(k for k, e in SPEC.items() if e.tunable)


def conform(data: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """A policy file's parameters in this code's shapes, by the schema (:class:`Entry`), not by
    file version: a parameter the file lacks takes its ``absent`` value (what a file older than
    it means: the feature off, its behaviour unchanged), and an entry with a slope axis
    (``ip_table``, ``slope_sched``) stored without it (a file older than the axis) holds that
    value on every slope knot (the same behaviour, bit for bit: the slope blend of a
    slope-constant entry is that entry). Returns ``(params, names filled or broadcast)``;
    anything else wrong is left to :func:`check`."""
    sh = shapes()
    out = dict(data)
    changed = []
    for k, e in SPEC.items():
        if k not in out:
            if e.absent is not None:
                out[k] = np.broadcast_to(_knotwise(e, e.absent), sh[k]).astype(np.float64)
                changed.append(k)
            continue
        try:
            a = np.asarray(out[k], dtype=np.float64)
        except (TypeError, ValueError):
            continue  # not numbers: check() says so
        if (e.kind in ("ip_table", "slope_sched") and a.shape != sh[k]
                and a.shape == sh[k][:1] + sh[k][2:]):
            out[k] = np.repeat(a[:, None], NS, axis=1)
            changed.append(k)
    return out, changed


def region_mask(name: str, knot: int) -> np.ndarray:
    """Boolean mask of the elements of entry ``name`` that act at speed knot ``knot``."""
    m = np.zeros(shapes()[name], dtype=bool)
    if SPEC[name].tunable:
        m[knot] = True
    return m


def region_indices(knot: int, names: tuple[str, ...] = TUNABLE) -> np.ndarray:
    """Indices into :func:`flatten`'s vector of the parameters that act at speed knot ``knot``
    (same length for every knot)."""
    return np.flatnonzero(np.concatenate([region_mask(k, knot).ravel() for k in names]))


def knot_mask(name: str, i: int, j: int) -> np.ndarray:
    """Boolean mask of the elements of entry ``name`` at speed knot ``i`` x slope knot ``j``: a
    tunable ``table`` or ``slope_sched`` entry's ``[i, j, ...]`` (nothing of other kinds). On
    a grid speed these act only on the cells between slope knot ``j`` and its neighbours."""
    m = np.zeros(shapes()[name], dtype=bool)
    if SPEC[name].tunable and SPEC[name].kind in ("table", "slope_sched"):
        m[i, j] = True
    return m


def knot_indices(i: int, j: int, names: tuple[str, ...] = TUNABLE) -> np.ndarray:
    """Indices into :func:`flatten`'s vector of the parameters at speed x slope knot (i, j)
    (:func:`knot_mask`; the same length for every knot)."""
    return np.flatnonzero(np.concatenate([knot_mask(k, i, j).ravel() for k in names]))


def knot_cells_deg(j: int) -> list[float]:
    """The grid slopes (deg) that slope knot ``j`` moves: its own (full weight) and the
    midpoints to its neighbouring knots (half weight)."""
    s = SLOPE_KNOTS_DEG
    return [s[j], *(0.5 * (s[j] + s[n]) for n in (j - 1, j + 1) if 0 <= n < len(s))]


def default_params() -> dict[str, np.ndarray]:
    """The hand-set default parameter set (float64 numpy arrays)."""
    return {k: e.arrays()[0] for k, e in SPEC.items()}


def bounds() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Elementwise (low, high) dicts for every entry."""
    lo = {k: e.arrays()[1] for k, e in SPEC.items()}
    hi = {k: e.arrays()[2] for k, e in SPEC.items()}
    return lo, hi


@functools.cache
def _shapes() -> tuple[tuple[str, tuple[int, ...]], ...]:
    return tuple((k, e.arrays()[0].shape) for k, e in SPEC.items())


def shapes() -> dict[str, tuple[int, ...]]:
    """Shape of every entry (format 2)."""
    return dict(_shapes())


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


def at_command(xp, params: dict[str, Any], v, sigma) -> dict[str, Any]:
    """The parameter values in force at the command ``(v m/s, sigma rad)``: ``table`` entries
    become scalars, ``sched`` and ``slope_sched`` entries their per-knot shape, ``ip_table``
    entries the (10, 32) (v_des, omega) tables of :mod:`mjx_walk.ip_policy` at slope ``sigma``
    (the same tent weights in slope as the ``table`` entries), ``fixed`` entries pass
    through."""
    phi = features(xp, v, sigma)
    wv = speed_weights(xp, v)
    ws = slope_weights(xp, sigma)
    out = {}
    for k, a in params.items():
        kind = SPEC[k].kind
        out[k] = (table_value(xp, phi, a) if kind == "table"
                  else sched_value(xp, wv, a) if kind == "sched"
                  else slope_sched_value(xp, wv, ws, a) if kind == "slope_sched"
                  else ip_table_value(xp, ws, a) if kind == "ip_table" else a)
    return out
