"""Array-namespace dispatch: one source of logic for numpy (CPU runner) and jax.numpy (MJX).

The controller, descriptors and IP model are written against an array namespace ``xp`` so the
same function runs inside a jitted MJX rollout and in the plain-MuJoCo CPU runner. This module
must never import JAX at import time: the CPU runner works without it.
"""

from __future__ import annotations

import sys
from types import ModuleType
from typing import Any

import numpy as np


def is_jax(x: Any) -> bool:
    """True if ``x`` is a JAX array or tracer (checked without importing JAX)."""
    mod = type(x).__module__
    return mod.startswith("jax") or mod.startswith("jaxlib")


def namespace(*arrays: Any) -> ModuleType:
    """Return ``jax.numpy`` if any argument is a JAX array/tracer, else ``numpy``."""
    if any(is_jax(a) for a in arrays) and "jax" in sys.modules:
        import jax.numpy as jnp

        return jnp
    return np


def cond(xp: ModuleType, pred: Any, true_fn, false_fn):
    """``true_fn()`` where ``pred`` else ``false_fn()``, elementwise over the returned pytrees.

    Under numpy with a scalar predicate only the chosen branch runs (the CPU runner's hot path);
    under JAX both run and are selected with ``where`` (vmap turns any cond into a select anyway).
    """
    if xp is np and np.ndim(pred) == 0:
        return true_fn() if bool(pred) else false_fn()
    a, b = true_fn(), false_fn()
    if isinstance(a, tuple):
        return tuple(xp.where(pred, x, y) for x, y in zip(a, b, strict=True))
    return xp.where(pred, a, b)
