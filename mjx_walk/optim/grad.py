"""Forward-mode gradients of the rollout fitness, and an optax refinement step after ES.

Reverse mode fails through MJX's constraint solver (a ``while_loop``); forward mode works and
suits the small parameter vector. ``jax.jacfwd`` pushes one tangent per parameter through the
whole rollout (vmapped), so a gradient costs about D rollouts of the batch at once. Contact and
touchdown events make the fitness piecewise smooth: gradients are exact within a piece, and
meaningless across a fall, so refinement uses a smooth subset of the terms and small steps.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_walk.optim.problem import Problem, program


def _one(key: tuple) -> Callable:
    """``f(z, data) -> fitness`` of one vector z (D,) of a one-region problem (its program)."""
    f = program(*key)
    return lambda z, data: f(z[None, None, :], data)[0][0, 0]


@functools.lru_cache(maxsize=8)
def _jvp_program(key: tuple) -> Callable:
    one = _one(key)
    return jax.jit(lambda z, v, data: jax.jvp(lambda a: one(a, data), (z,), (v,)))


@functools.lru_cache(maxsize=8)
def _value_and_jacobian(key: tuple) -> Callable:
    one = _one(key)
    # one forward-mode pass: the jacobian, with the value as the auxiliary output
    return jax.jit(lambda z, data: jax.jacfwd(lambda a: (one(a, data),) * 2, has_aux=True)(z))


def gradient(prob: Problem, z: np.ndarray) -> tuple[float, np.ndarray]:
    """(fitness, d fitness / d z) by forward mode at z."""
    g, val = _value_and_jacobian(prob._key)(jnp.asarray(z, jnp.float32), prob.data)
    return float(val), np.asarray(g)


def directional(prob: Problem, z: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """(fitness, derivative along v) with one ``jax.jvp`` (one compiled program per problem
    shape: its value at any z comes from the same program)."""
    val, dv = _jvp_program(prob._key)(jnp.asarray(z, jnp.float32),
                                      jnp.asarray(v, jnp.float32), prob.data)
    return float(val), float(dv)


def refine(prob: Problem, z0: np.ndarray, steps: int = 5, lr: float = 0.02) -> dict:
    """Gradient ascent with optax Adam from ES's best z0; keeps the best point seen.

    Returns ``{"z": best z, "history": [fitness per step], "improved": bool}``.
    """
    vj, data = _value_and_jacobian(prob._key), prob.data
    opt = optax.adam(lr)
    z = jnp.asarray(z0, jnp.float32)
    state = opt.init(z)
    hist, best_f, best_z = [], -np.inf, np.asarray(z0)
    for _ in range(steps):
        g, val = vj(z, data)
        val = float(val)
        hist.append(val)
        if val > best_f:
            best_f, best_z = val, np.asarray(z)
        g = jnp.where(jnp.isfinite(g), g, 0.0)
        upd, state = opt.update(-g, state, z)  # optax minimises
        z = optax.apply_updates(z, upd)
    return {"z": best_z, "history": hist, "improved": best_f > hist[0] + 1e-6}


