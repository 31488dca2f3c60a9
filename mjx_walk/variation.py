"""Model and sensing variations carried per environment: mass scale, friction, actuation delay,
observation noise. Written once against an array namespace ``xp`` so that the MJX rollout and the
plain-MuJoCo CPU runner apply exactly the same variation.

The values live in the :class:`mjx_walk.scenario.Scenario` fields ``mass_scale``, ``friction``,
``delay_steps`` and ``obs_noise`` (one value per environment of a batch, so one compiled rollout
serves every combination):

* ``mass_scale`` F: every body's mass and rotational inertia times F (the model's derived
  ``body_subtreemass`` times F, the inverse weights ``body_invweight0`` / ``dof_invweight0`` that
  scale the contact softness divided by F; joint armature is a motor property and is kept).
  The controller is NOT told: it keeps the nominal 30 kg in its IP and ankle-torque laws.
* ``friction`` mu: the sliding friction of every geom (MuJoCo takes the larger of the two geoms
  of a contact, so this is the foot-floor friction).
* ``delay_steps`` k: the torque applied in control period i is the one commanded in period i - k
  (zero torque before the first command); one control period is 4 ms, so ``--delay-ms`` is
  rounded to the nearest multiple of it (:func:`delay_steps`).
* ``obs_noise`` s: Gaussian noise of standard deviation s (rad) on the six joint angles and 10 s
  (rad/s) on the six joint rates that the controller sees (the metrics and the fall check see the
  true state). The noise is a counter-based hash of (seed, control step), so both backends draw
  the same numbers without carrying a random state.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjx_walk.model import RobotSpec

CTRL_DT = RobotSpec().control_dt  # s, one control period (4 ms)
MASS_SCALE_RANGE = (0.5, 2.0)
FRICTION_RANGE = (0.1, 2.0)
DELAY_MS_RANGE = (0.0, 50.0)
OBS_NOISE_RANGE = (0.0, 0.1)
RATE_NOISE_FACTOR = 10.0  # rad/s of rate noise per rad of angle noise
NU = 6  # actuators


def delay_steps(delay_ms: float) -> int:
    """Actuation delay in whole control periods for a delay in ms (round half up)."""
    return int(np.floor(float(delay_ms) / 1000.0 / CTRL_DT + 0.5 + 1e-9))


# The history must hold the largest delay accepted: 50 ms -> 13 periods. (Python's round(12.5)
# is 12, which left a 50 ms delay with no history row: zero torque for the whole run.)
MAX_DELAY_STEPS = delay_steps(DELAY_MS_RANGE[1])


def is_nominal(scn) -> bool:
    """True if a scenario's variation fields change nothing (the MJX rollout then compiles
    without the variation machinery)."""
    return (float(scn.mass_scale) == 1.0 and float(scn.friction) == RobotSpec().friction
            and int(scn.delay_steps) == 0 and float(scn.obs_noise) == 0.0)


# ---- model -----------------------------------------------------------------------------------
def scaled_model_fields(xp, fields: dict[str, Any], mass_scale, friction) -> dict[str, Any]:
    """The varied model fields from the nominal ones (``body_mass`` (nbody,), ``body_inertia``
    (nbody, 3), ``body_subtreemass``, ``body_invweight0`` (nbody, 2), ``dof_invweight0`` (nv,),
    ``geom_friction`` (ngeom, 3)); ``mass_scale`` dimensionless, ``friction`` the sliding
    coefficient. Same function for ``mx.replace`` and for writing into an ``MjModel``."""
    f = mass_scale
    out = {
        "body_mass": fields["body_mass"] * f,
        "body_inertia": fields["body_inertia"] * f,
        "body_subtreemass": fields["body_subtreemass"] * f,
        "body_invweight0": fields["body_invweight0"] / f,
        "dof_invweight0": fields["dof_invweight0"] / f,
    }
    gf = fields["geom_friction"]
    col = xp.arange(gf.shape[-1]) == 0
    out["geom_friction"] = xp.where(col[None, :], friction, gf)
    return out


MODEL_FIELDS = ("body_mass", "body_inertia", "body_subtreemass", "body_invweight0",
                "dof_invweight0", "geom_friction")


def vary_mjx(mx, mass_scale, friction):
    """An ``mjx.Model`` with the scenario's mass scale and friction (traceable: call it inside
    the vmapped episode, each environment gets its own model fields, nothing recompiles)."""
    import jax.numpy as jnp

    nominal = {k: getattr(mx, k) for k in MODEL_FIELDS}
    return mx.replace(**scaled_model_fields(jnp, nominal, mass_scale, friction))


class CpuModelVariation:
    """Applies and undoes the variation on one ``mujoco.MjModel`` (the CPU runner reuses it)."""

    def __init__(self, m):
        self.m = m
        self.nominal = {k: np.array(getattr(m, k), copy=True) for k in MODEL_FIELDS}

    def apply(self, mass_scale: float, friction: float) -> None:
        """Write the varied fields into the model (the nominal copy is kept)."""
        new = scaled_model_fields(np, self.nominal, float(mass_scale), float(friction))
        for k, v in new.items():
            getattr(self.m, k)[...] = v


# ---- actuation delay -------------------------------------------------------------------------
def init_history(xp, like=None):
    """Zero torque history (MAX_DELAY_STEPS + 1, 6): row j is the command of j periods ago."""
    z = xp.zeros((MAX_DELAY_STEPS + 1, NU))
    return z if like is None else z + 0.0 * like[None, :]


def delay(xp, hist, ctrl, k):
    """Push the new command ``ctrl`` (6,) into the history and return ``(hist_next, applied)``,
    ``applied`` = the command of ``k`` control periods ago (``k`` = 0: ``ctrl`` itself)."""
    hist = xp.concatenate([ctrl[None, :], hist[:-1]], axis=0)
    sel = (xp.arange(MAX_DELAY_STEPS + 1) == k)[:, None]
    return hist, xp.where(sel, hist, 0.0).sum(axis=0)


# ---- observation noise -----------------------------------------------------------------------
def _mix(xp, h):
    """32-bit integer finaliser (murmur3 fmix32) on uint32 arrays, identical in numpy and jax."""
    u = xp.uint32
    h = h ^ (h >> u(16))
    h = h * u(0x85EBCA6B)
    h = h ^ (h >> u(13))
    h = h * u(0xC2B2AE35)
    return h ^ (h >> u(16))


def hash_normal(xp, seed, step, n: int):
    """``n`` standard normal numbers that depend only on (seed, step): Box-Muller on two hashed
    uniforms per number. Stateless, so both runners draw the same sequence."""
    u = xp.uint32
    idx = xp.arange(2 * n, dtype=xp.uint32)
    # (1,) arrays, not scalars: numpy wraps uint32 array arithmetic silently (scalars warn).
    s = xp.reshape(xp.asarray(seed).astype(xp.uint32), (1,))
    k = xp.reshape(xp.asarray(step).astype(xp.uint32), (1,))
    base = s * u(0x9E3779B1) + k * u(0x7FEB352D) + u(0x2545F491)
    h = _mix(xp, _mix(xp, base + idx * u(0x68E31DA4)) ^ u(0x1B873593))
    x = (h >> u(8)).astype(xp.float32) * (1.0 / 16777216.0)  # [0, 1) in 2^-24 steps
    u1 = 1.0 - x[:n]  # (0, 1]
    u2 = x[n:]
    return xp.sqrt(-2.0 * xp.log(u1)) * xp.cos(2.0 * np.pi * u2)


def noisy(xp, obs, std, seed, step):
    """The controller's view: ``obs`` with noise on joint angles (std rad) and joint rates
    (``RATE_NOISE_FACTOR`` std rad/s) at control step ``step``."""
    z = hash_normal(xp, seed, step, 12)
    nq = std * z[:6].reshape(2, 3)
    nqd = RATE_NOISE_FACTOR * std * z[6:].reshape(2, 3)
    return obs._replace(q=obs.q + nq, qd=obs.qd + nqd)


SAMPLE_KEYS = ("mass_scale", "friction", "delay_ms", "obs_noise")


def validate_sample_spec(spec: dict, n_seeds: int) -> dict:
    """Check an ES ``variation`` config: each of :data:`SAMPLE_KEYS` an optional ``[low, high]``
    inside the accepted range, ``seeds`` an optional list of seed indices (< ``n_seeds``) that
    are varied (default: every seed). Returns the spec with defaults filled in."""
    unknown = set(spec) - set(SAMPLE_KEYS) - {"seeds"}
    if unknown:
        raise ValueError(f"variation: unknown keys {sorted(unknown)}; known: "
                         f"{list(SAMPLE_KEYS) + ['seeds']}")
    limits = dict(zip(SAMPLE_KEYS, (MASS_SCALE_RANGE, FRICTION_RANGE, DELAY_MS_RANGE,
                                    OBS_NOISE_RANGE), strict=True))
    out = {"seeds": [int(k) for k in spec.get("seeds", range(n_seeds))]}
    if any(not 0 <= k < n_seeds for k in out["seeds"]):
        raise ValueError(f"variation: seeds must lie in [0, {n_seeds})")
    for k in SAMPLE_KEYS:
        if k not in spec:
            continue
        lo, hi = (float(x) for x in spec[k])
        a, b = limits[k]
        if not (np.isfinite(lo) and np.isfinite(hi) and a <= lo <= hi <= b):
            raise ValueError(f"variation: {k} must be [low, high] within [{a}, {b}]")
        out[k] = [lo, hi]
    return out


def sample(scn, spec: dict, rng_seed: int = 0):
    """The scenario batch ``scn`` (numpy) with variations drawn uniformly from ``spec``
    (:func:`validate_sample_spec`) for the environments whose seed index (``scn.seed``) is in
    ``spec["seeds"]``; the others stay nominal. Deterministic in ``rng_seed``, so an ES fitness
    sees the same varied models every generation (and after ``--resume``)."""
    rng = np.random.default_rng(rng_seed)
    n = np.asarray(scn.speed).shape[0]
    on = np.isin(np.asarray(scn.seed), spec["seeds"])
    fields = {}
    for k in SAMPLE_KEYS:
        u = rng.uniform(*(spec.get(k) or (0.0, 0.0)), size=n)  # drawn always: stable streams
        if k not in spec:
            continue
        if k == "delay_ms":
            steps = np.array([delay_steps(x) for x in u], dtype=np.int64)
            fields["delay_steps"] = np.where(on, steps, np.asarray(scn.delay_steps))
        else:
            fields[k] = np.where(on, u, np.asarray(getattr(scn, k)))
    return scn._replace(**fields)


def record(scn) -> dict:
    """JSON fields describing the variation of one scenario (SI units; delay in ms as applied)."""
    return {
        "mass_scale": float(np.asarray(scn.mass_scale)),
        "friction": float(np.asarray(scn.friction)),
        "delay_ms": float(np.asarray(scn.delay_steps)) * CTRL_DT * 1000.0,
        "obs_noise": float(np.asarray(scn.obs_noise)),
    }
