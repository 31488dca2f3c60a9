"""Forward-mode gradients of the rollout fitness, and an optax refinement step after ES.

Reverse mode fails through MJX's constraint solver (a ``while_loop``); forward mode works and
suits the small parameter vector. ``jax.jacfwd`` pushes one tangent per parameter through the
whole rollout (vmapped), so a gradient costs about D rollouts of the batch at once. Contact and
touchdown events make the fitness piecewise smooth: gradients are exact within a piece, and
meaningless across a fall, so refinement uses a smooth subset of the terms and small steps.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_walk.optim.problem import Problem


def objective(prob: Problem) -> Callable:
    """``f(z) -> fitness`` (scalar) for one normalised vector z (D,) of a one-region problem,
    jittable."""

    def f(z):
        fit, _ = prob.evaluate(z[None, None, :])
        return fit[0, 0]

    return f


def gradient(prob: Problem, z: np.ndarray) -> tuple[float, np.ndarray]:
    """(fitness, d fitness / d z) by forward mode at z."""
    f = objective(prob)
    val = jax.jit(f)(jnp.asarray(z, jnp.float32))
    g = jax.jit(jax.jacfwd(f))(jnp.asarray(z, jnp.float32))
    return float(val), np.asarray(g)


def directional(prob: Problem, z: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(fitness, derivative along v) with one ``jax.jvp``."""
    f = objective(prob)
    val, dv = jax.jit(lambda a, b: jax.jvp(f, (a,), (b,)))(
        jnp.asarray(z, jnp.float32), jnp.asarray(v, jnp.float32))
    return float(val), float(dv)


def refine(prob: Problem, z0: np.ndarray, steps: int = 5, lr: float = 0.02) -> dict:
    """Gradient ascent with optax Adam from ES's best z0; keeps the best point seen.

    Returns ``{"z": best z, "history": [fitness per step], "improved": bool}``.
    """
    f = objective(prob)
    vg = jax.jit(lambda z: (f(z), jax.jacfwd(f)(z)))
    opt = optax.adam(lr)
    z = jnp.asarray(z0, jnp.float32)
    state = opt.init(z)
    hist, best_f, best_z = [], -np.inf, np.asarray(z0)
    for _ in range(steps):
        val, g = vg(z)
        val = float(val)
        hist.append(val)
        if val > best_f:
            best_f, best_z = val, np.asarray(z)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = opt.update(-g, state, z)  # optax minimises
        z = optax.apply_updates(z, upd)
    return {"z": best_z, "history": hist, "improved": best_f > hist[0] + 1e-6}


