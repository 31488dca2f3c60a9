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
