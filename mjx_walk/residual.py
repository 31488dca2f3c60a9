"""The residual policy on top of the descriptive controller, written ONCE for numpy and jax.numpy.

A neural policy (controller ``descriptive+mlp``) does not replace the descriptive controller: at
every control step its action ``a`` in [-1, 1]^4 adds bounded residuals to four values of the
controller's resolved parameters (:func:`mjx_walk.params.at_command`):

====  ============  ==========================================================================
 a    parameter     meaning of the residual
====  ============  ==========================================================================
 0    ``torso``     torso pitch target, rad (+ = lean forward)
 1    ``st_knee``   stance-knee flexion target, rad
 2    ``sw_knee``   swing-knee touchdown angle, rad
 3    ``vel_bias``  stance-ankle torque added to the velocity controller's, N m (inside the
                    centre-of-pressure clip, so the foot stays flat)
====  ============  ==========================================================================

``a = 0`` leaves every value bit-for-bit unchanged, so the zero residual is the base policy.

The observation is the descriptor state of the IP projection (:func:`features`), and the MLP is
Brax's PPO policy network evaluated by :func:`mlp_forward` (same layers, activation and
observation normaliser); the MJX environment (:mod:`mjx_walk.env`) and the CPU agent
(:class:`CpuAgent`) call the same three functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjx_walk import controller, descriptors, episode
from mjx_walk import params as P
from mjx_walk.policy_io import NEURAL_PREFIX

RESIDUAL_NAMES: tuple[str, ...] = ("torso", "st_knee", "sw_knee", "vel_bias")
ACTION_SIZE = len(RESIDUAL_NAMES)
# Largest residual per action unit (rad, rad, rad, N m): a fraction of each target's range
# (torso -0.3..0.5 rad, knees 0..0.5 / 0..0.9 rad, the ankle's centre-of-pressure clip -44..12 N m).
DEFAULT_SCALE: tuple[float, ...] = (0.15, 0.15, 0.15, 15.0)
FEATURES: tuple[str, ...] = ("theta", "theta_dot", "d_energy", "d_momentum", "t_step",
                             "mid_done", "v_des", "slope")
OBS_SIZE = len(FEATURES)
ACTIVATIONS = ("swish", "relu", "tanh")
MLP_PREFIX = NEURAL_PREFIX  # policy-file keys of the neural part


def bounds() -> tuple[np.ndarray, np.ndarray]:
    """(low, high), shape (4,): the parameter bounds of :mod:`mjx_walk.params` for the four
    residual targets (table entries: one scalar bound each)."""
    lo, hi = P.bounds()
    return (np.array([float(np.min(lo[k])) for k in RESIDUAL_NAMES]),
            np.array([float(np.max(hi[k])) for k in RESIDUAL_NAMES]))


def apply(xp, p: dict, action, scale, lo, hi) -> dict:
    """The resolved parameters ``p`` with the residual of ``action`` added.

    Args:
      xp: numpy or jax.numpy.
      p: parameter values at the command (scalars for the four targets).
      action: (4,) in [-1, 1] (clipped here), order :data:`RESIDUAL_NAMES`.
      scale: (4,) largest residual per unit action (rad, rad, rad, N m).
      lo, hi: (4,) bounds of the targets; a base value outside them widens them, so
        ``action = 0`` returns the base values exactly.
    Returns:
      a new dict; only the four targets differ from ``p``.
    """
    a = xp.clip(action, -1.0, 1.0) * xp.asarray(scale)
    out = dict(p)
    for i, k in enumerate(RESIDUAL_NAMES):
        base = p[k]
        out[k] = xp.clip(base + a[i], xp.minimum(lo[i], base), xp.maximum(hi[i], base))
    return out


def features(xp, obs: descriptors.Obs, cs: controller.CtrlState, p: dict, v_des, slope,
             leg: float, mass: float):
    """The policy's observation (8,): the descriptor state of the current stance.

    ``[theta (rad), theta_dot (rad/s), E - E* (J/kg), L - L* (m^2/s), t_step (s), mid_done (0/1),
    v_des (m/s), slope (rad)]``: IP angle and rate about the stance foot, the orbital energy and
    angular momentum against the target gait's orbit (:func:`mjx_walk.controller.nominal`), the
    phase (time since touchdown, mid-stance passed), the command and the slope. ``p``: the base
    values at the command; ``leg``: the IP leg length (m) used where the measured one is degenerate
    (< 0.1 m); ``mass``: total robot mass (kg). Non-finite entries read as 0.
    """
    theta, theta_dot, l_ip = descriptors.ip_state(xp, obs, cs.foot_x, slope)
    l_ip = xp.where(l_ip > 0.1, l_ip, leg)
    _, omega_star, _ = controller.nominal(xp, p, v_des, slope, l_ip, mass)
    e, lm = descriptors.orbital(xp, theta, theta_dot, l_ip)
    e_s, l_s = descriptors.orbital(xp, 0.0 * theta, omega_star, l_ip)
    f = xp.stack([theta, theta_dot, e - e_s, lm - l_s, cs.t_step,
                  xp.asarray(cs.mid_done) * 1.0, 0.0 * theta + v_des, 0.0 * theta + slope])
    return xp.where(xp.isfinite(f), f, 0.0)


def _act(xp, name: str, x):
    if name == "swish":
        return x / (1.0 + xp.exp(-x))
    if name == "relu":
        return xp.maximum(x, 0.0)
    if name == "tanh":
        return xp.tanh(x)
    raise ValueError(f"unknown activation {name!r}; known {ACTIVATIONS}")


def mlp_forward(xp, weights: list, x, activation: str = "swish", obs_mean=None, obs_std=None):
    """Deterministic action of Brax's PPO policy network (tanh-normal head), shape (..., A).

    Args:
      weights: ``[(kernel (n_in, n_out), bias (n_out,)), ...]`` in layer order; the last layer
        has 2 A outputs (the normal's location, then its scale).
      x: (..., n_obs) raw observation; ``obs_mean``/``obs_std`` (n_obs,) the running
        normaliser (``(x - mean) / std``), or None.
      activation: of the hidden layers (Brax's default is swish).
    Returns:
      ``tanh(location)``: the mode of Brax's tanh-normal, in [-1, 1].
    """
    h = x if obs_mean is None else (x - obs_mean) / obs_std
    for i, (w, b) in enumerate(weights):
        h = h @ w + b
        if i < len(weights) - 1:
            h = _act(xp, activation, h)
    n = h.shape[-1] // 2
    return xp.tanh(h[..., :n])


# --- the neural part of a policy file ------------------------------------------------------------


def to_arrays(weights: list, activation: str, obs_mean, obs_std, scale) -> dict[str, np.ndarray]:
    """The neural part of a ``descriptive+mlp`` file as plain float64 arrays (keys ``mlp_*``):
    ``mlp_w{i}``, ``mlp_b{i}``, ``mlp_sizes`` (n_obs, hidden..., 2 A), ``mlp_activation``,
    ``mlp_obs_mean``, ``mlp_obs_std``, ``mlp_scale`` (4,), ``mlp_features``, ``mlp_targets``."""
    out: dict[str, np.ndarray] = {}
    sizes = [int(np.shape(weights[0][0])[0])]
    for i, (w, b) in enumerate(weights):
        out[f"{MLP_PREFIX}w{i}"] = np.asarray(w, np.float64)
        out[f"{MLP_PREFIX}b{i}"] = np.asarray(b, np.float64)
        sizes.append(int(np.shape(w)[1]))
    out[f"{MLP_PREFIX}sizes"] = np.asarray(sizes, np.int64)
    out[f"{MLP_PREFIX}activation"] = np.array(activation)
    out[f"{MLP_PREFIX}obs_mean"] = np.asarray(obs_mean, np.float64)
    out[f"{MLP_PREFIX}obs_std"] = np.asarray(obs_std, np.float64)
    out[f"{MLP_PREFIX}scale"] = np.asarray(scale, np.float64)
    out[f"{MLP_PREFIX}features"] = np.array(",".join(FEATURES))
    out[f"{MLP_PREFIX}targets"] = np.array(",".join(RESIDUAL_NAMES))
    return out


class MLP:
    """A validated neural part of a policy file (numpy): ``weights``, ``activation``,
    ``obs_mean``, ``obs_std`` (n_obs,), ``scale`` (4,)."""

    def __init__(self, arrays: dict[str, Any]):
        a = {k[len(MLP_PREFIX):] if k.startswith(MLP_PREFIX) else k: v for k, v in arrays.items()}
        for k in ("sizes", "activation", "obs_mean", "obs_std", "scale"):
            if k not in a:
                raise ValueError(f"neural policy lacks '{MLP_PREFIX}{k}'")
        sizes = [int(s) for s in np.asarray(a["sizes"]).ravel()]
        self.activation = str(a["activation"])
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {self.activation!r}; known {ACTIVATIONS}")
        if sizes[0] != OBS_SIZE or sizes[-1] != 2 * ACTION_SIZE:
            raise ValueError(f"MLP sizes {sizes}: expected {OBS_SIZE} inputs and "
                             f"{2 * ACTION_SIZE} outputs")
        feats = str(a.get("features", ",".join(FEATURES)))
        if feats != ",".join(FEATURES):
            raise ValueError(f"MLP features {feats!r} differ from this code's {FEATURES}")
        self.weights = []
        for i in range(len(sizes) - 1):
            w = np.asarray(a.get(f"w{i}"), np.float64)
            b = np.asarray(a.get(f"b{i}"), np.float64)
            if w.shape != (sizes[i], sizes[i + 1]) or b.shape != (sizes[i + 1],):
                raise ValueError(f"MLP layer {i}: shapes {w.shape}, {b.shape}, expected "
                                 f"{(sizes[i], sizes[i + 1])}, {(sizes[i + 1],)}")
            self.weights.append((w, b))
        self.obs_mean = np.asarray(a["obs_mean"], np.float64)
        self.obs_std = np.asarray(a["obs_std"], np.float64)
        self.scale = np.asarray(a["scale"], np.float64)
        if self.obs_mean.shape != (OBS_SIZE,) or self.obs_std.shape != (OBS_SIZE,):
            raise ValueError("MLP observation normaliser must have shape "
                             f"({OBS_SIZE},)")
        if self.scale.shape != (ACTION_SIZE,):
            raise ValueError(f"MLP residual scale must have shape ({ACTION_SIZE},)")
        flat = [self.obs_mean, self.obs_std, self.scale] + [x for wb in self.weights for x in wb]
        if not all(np.isfinite(x).all() for x in flat) or not (self.obs_std > 0).all():
            raise ValueError("MLP arrays have non-finite values or a non-positive std")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deterministic action (4,) for a raw observation (8,) (numpy)."""
        return mlp_forward(np, self.weights, x, self.activation, self.obs_mean, self.obs_std)


class CpuAgent:
    """``descriptive+mlp`` as a CPU agent (:class:`mjx_walk.cpu.Runner`), numpy only: at every
    control step the MLP reads :func:`features` and :func:`apply` adds its residual to the base
    policy's values before :func:`mjx_walk.episode.act`, exactly as :mod:`mjx_walk.env` does."""

    name = "descriptive+mlp"

    def __init__(self, params: dict, mlp: MLP):
        self.p = {k: np.asarray(v, dtype=np.float64) for k, v in params.items()}
        self.mlp = mlp
        self.lo, self.hi = bounds()

    def start(self, mc, d, scn, duration):
        self.pc = episode.policy_at(np, self.p, scn)
        cs, acc = episode.start(np, self.pc, mc, d, scn, duration)
        return cs, acc

    def act(self, mc, cs, d, scn, dt, **kw):
        """One control step (``kw``: the runner's variation arguments for
        :func:`mjx_walk.episode.act`; the MLP itself reads the true descriptor state)."""
        obs = descriptors.observe(np, mc, d)
        x = features(np, obs, cs, self.pc, scn.speed, scn.slope, mc.leg_length, mc.total_mass)
        self.last_action = a = self.mlp(x)
        p = apply(np, self.pc, a, self.mlp.scale, self.lo, self.hi)
        return episode.act(np, p, mc, cs, d, scn, dt, **kw)
