"""Array-namespace dispatch: one source of logic for numpy (CPU runner) and jax.numpy (MJX).

The controller, descriptors and IP model are written against an array namespace ``xp`` so the
same function runs inside a jitted MJX rollout and in the plain-MuJoCo CPU runner. This module
must never import JAX at import time: the CPU runner works without it.
"""

from __future__ import annotations

import functools
import math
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

    Under numpy (or :data:`fnp`) with a scalar predicate only the chosen branch runs (the CPU
    runner's hot path); under JAX both run and are selected with ``where`` (vmap turns any cond
    into a select anyway).
    """
    if (xp is np or xp is fnp) and (type(pred) in _BOOL or np.ndim(pred) == 0):
        return true_fn() if bool(pred) else false_fn()
    a, b = true_fn(), false_fn()
    if isinstance(a, tuple):
        return tuple(xp.where(pred, x, y) for x, y in zip(a, b, strict=True))
    return xp.where(pred, a, b)


def shortcut(xp: ModuleType, needed: Any, fn, same):
    """``fn()``, where ``fn()`` would return exactly ``same`` unless ``needed``: under numpy (or
    :data:`fnp`) with a scalar ``needed`` that is false, ``same`` without calling ``fn``; under
    JAX always ``fn()`` (no select to add: the two agree bit for bit). For work that a
    parameter or an event switches off, which the CPU runner then skips."""
    if (xp is np or xp is fnp) and (type(needed) in _BOOL or np.ndim(needed) == 0) \
            and not needed:
        return same
    return fn()


# ---- numpy with scalar fast paths (the CPU runner's namespace) -------------------------------
# One control step of the CPU runner evaluates the controller on scalars and arrays of 2 to 13
# elements, where numpy's cost is its per-call overhead (about 1-7 us a call against 40 ns for a
# float operation). ``fnp`` is numpy with the functions the shared code calls most replaced by
# versions that, given Python / numpy scalars, compute the same IEEE double result with
# ``math`` and plain comparisons, and otherwise call numpy. It is a namespace, not a second
# controller: the controller, descriptors and metrics source is the same one that jax.numpy and
# numpy run. Scalar results come back as Python floats (or the numpy scalar passed in);
# booleans stay ``numpy.bool_`` (``~`` on a Python bool is an integer, not a logical not).

# Scalar types, tested by ``type(x) in _SCALAR`` (a set lookup: these run ~100 times a step).
_SCALAR = frozenset({float, int, bool, np.float64, np.float32, np.int64, np.int32, np.uint32,
                     np.bool_})
_BOOL = frozenset({bool, np.bool_})
_FLOAT = frozenset({float, np.float64})
_ND = np.ndarray
_ND_ONLY = {np.ndarray}
_umath = np._core.umath if hasattr(np, "_core") else np.core.umath  # noqa: NPY201
_clip_ufunc = _umath.clip  # what np.clip calls, without its Python wrapper
_np_where, _np_maximum, _np_minimum = np.where, np.maximum, np.minimum


_TRUE, _FALSE = np.True_, np.False_  # numpy's two bool scalars (every comparison returns one)


def _fnp_where(c, a, b):
    """``np.where``; a scalar condition picks ``a`` or ``b`` as it is where both are scalars or
    arrays of one shape and dtype (nothing to broadcast or promote)."""
    if c is _TRUE or c is True:
        pick = a
    elif c is _FALSE or c is False:
        pick = b
    else:
        return _np_where(c, a, b)
    ta, tb = type(a), type(b)
    if ta in _SCALAR and tb in _SCALAR or (
            ta is _ND and tb is _ND and a.shape == b.shape and a.dtype == b.dtype):
        return pick
    return _np_where(c, a, b)


def _fnp_logical_not(x):
    """``np.logical_not`` (``~`` of a bool); of a bool scalar, the other numpy bool scalar
    (``~np.True_`` costs ~0.8 us)."""
    if x is _TRUE or x is True:
        return _FALSE
    if x is _FALSE or x is False:
        return _TRUE
    return np.logical_not(x)


def _fnp_clip(x, lo, hi):
    """``np.clip``: on scalars numpy's own rule, max(x, lo) then min(., hi), NaN in x or a
    bound propagating (``_NPY_MAX`` / ``_NPY_MIN`` of numpy's clip loop)."""
    if type(x) in _SCALAR and type(lo) in _SCALAR and type(hi) in _SCALAR:
        m = x if (x != x or x > lo) else lo
        return m if (m != m or m < hi) else hi
    return _clip_ufunc(x, lo, hi)


def _fnp_maximum(a, b):
    """``np.maximum`` (NaN in either argument propagates)."""
    if type(a) in _SCALAR and type(b) in _SCALAR:
        return a if (a >= b or a != a) else b
    return _np_maximum(a, b)


def _fnp_minimum(a, b):
    """``np.minimum`` (NaN in either argument propagates)."""
    if type(a) in _SCALAR and type(b) in _SCALAR:
        return a if (a <= b or a != a) else b
    return _np_minimum(a, b)


def _unary(math_fn, np_fn):
    def f(x):
        if type(x) in _FLOAT:
            try:
                return math_fn(x)
            except (ValueError, OverflowError):  # numpy gives nan / inf where math raises
                pass
        return np_fn(x)

    f.__name__ = np_fn.__name__
    f.__doc__ = f"``np.{np_fn.__name__}``; ``math.{math_fn.__name__}`` on a float."
    return f


def _fnp_arctan2(y, x):
    """``np.arctan2``; ``math.atan2`` on floats."""
    if type(y) in _FLOAT and type(x) in _FLOAT:
        return math.atan2(y, x)
    return np.arctan2(y, x)


def _fnp_abs(x):
    """``np.abs``; the built-in ``abs`` on a scalar."""
    return abs(x) if type(x) in _SCALAR else np.abs(x)


def _fnp_stack(arrays, axis: int = 0):
    """``np.stack``; along axis 0 of scalars or of arrays of one shape, one ``np.array`` call
    (the same values and dtype)."""
    if axis == 0:
        types = set(map(type, arrays))
        if types <= _SCALAR:
            return np.array(arrays)
        if types == _ND_ONLY and len({a.shape for a in arrays}) == 1:
            return np.array(arrays)
    return np.stack(arrays, axis=axis)


def _fnp_asarray(x, dtype=None):
    """``np.asarray``; an array or a float as it is (no 0-d array), a bool or int as the numpy
    scalar (so ``~``, ``.dtype`` and ``.astype`` keep numpy's meaning)."""
    if dtype is None:
        t = type(x)
        if t is _ND or t is float or isinstance(x, np.generic):
            return x
        if t is bool:
            return np.bool_(x)
        if t is int:
            return np.int64(x)
    return np.asarray(x, dtype=dtype)


_ROT1, _ROT2 = np.array([1, 2, 0]), np.array([2, 0, 1])


def _fnp_cross(a, b):
    """``np.cross`` of (..., 3) float arrays: numpy's own products and differences
    (a1 b2 - a2 b1, a2 b0 - a0 b2, a0 b1 - a1 b0) from four ``take``s, not its ~20 calls."""
    if type(a) is _ND and type(b) is _ND and a.shape[-1] == 3 and b.shape[-1] == 3:
        return (a.take(_ROT1, axis=-1) * b.take(_ROT2, axis=-1)
                - a.take(_ROT2, axis=-1) * b.take(_ROT1, axis=-1))
    return np.cross(a, b)


# numpy's add.reduce of up to 7 contiguous float64 values adds them left to right (its pairwise
# summation starts at 8); a loop over the Python floats gives the same sum without a reduce call
# (~2 us each). _sums_left_to_right checks that on this numpy once, else numpy sums.
_SEQ_MAX = 7


def _seq_sum(vals: list) -> float:
    s = vals[0]
    for y in vals[1:]:
        s += y
    return s


@functools.cache
def _sums_left_to_right() -> bool:
    """True if this numpy's 1-D float64 sums of 1 to ``_SEQ_MAX`` values are left to right
    (checked once on random data spanning 6 decades)."""
    rng = np.random.default_rng(0)
    for n in range(1, _SEQ_MAX + 1):
        for _ in range(64):
            x = rng.standard_normal(n) * 10.0 ** rng.uniform(-3.0, 3.0, n)
            if _seq_sum(x.tolist()) != _umath.add.reduce(x):
                return False
    return True


def _fnp_sum(x, axis=None):
    """``np.sum``; of a small 1-D float array, numpy's left-to-right sum in Python floats."""
    if type(x) is _ND:
        if (axis is None and x.ndim == 1 and 0 < x.size <= _SEQ_MAX and x.dtype == np.float64
                and _sums_left_to_right()):
            return _seq_sum(x.tolist())
        return _umath.add.reduce(x, axis=axis)
    return np.sum(x, axis=axis)


def _fnp_mean(x, axis=None):
    """``np.mean``: for a float array its sum divided by the count, as numpy's ``_mean``."""
    if axis is None and type(x) is _ND and x.ndim == 1 and x.dtype == np.float64:
        return _fnp_sum(x) / x.size
    return np.mean(x, axis=axis)


def _fnp_min(x, axis=None):
    """``np.min``; of a small 1-D float array, a loop over its values (NaN propagates)."""
    if axis is None and type(x) is _ND and x.ndim == 1 and x.dtype == np.float64 \
            and 0 < x.size <= 16:
        vals = x.tolist()
        m = vals[0]
        for y in vals[1:]:
            if not (m <= y or m != m):
                m = y
        return m
    return _umath.minimum.reduce(x, axis=axis) if type(x) is _ND else np.min(x, axis=axis)


def _fnp_all(x):
    """``np.all``; of a small bool array, Python's ``all`` over its values."""
    if type(x) is _ND and x.dtype == np.bool_ and x.size <= 16:
        return np.True_ if all(x.ravel().tolist()) else np.False_
    return np.all(x)


def _make_fnp() -> ModuleType:
    mod = ModuleType("mjx_walk.arrays.fnp", "numpy with scalar fast paths (see arrays.py)")
    mod.__getattr__ = lambda name: getattr(np, name)  # everything else: numpy itself
    for name in ("pi", "float32", "float64", "int32", "int64", "uint32", "bool_", "ndarray",
                 "zeros", "zeros_like", "ones", "arange", "linspace", "concatenate",
                 "reshape", "isfinite", "argmin", "argmax", "take_along_axis", "round",
                 "floor", "any", "deg2rad", "rad2deg", "broadcast_to",
                 "broadcast_arrays", "full_like", "ndim"):
        setattr(mod, name, getattr(np, name))
    mod.where, mod.clip = _fnp_where, _fnp_clip
    mod.maximum, mod.minimum = _fnp_maximum, _fnp_minimum
    mod.abs = mod.absolute = _fnp_abs
    mod.arctan2, mod.stack, mod.asarray = _fnp_arctan2, _fnp_stack, _fnp_asarray
    mod.cross, mod.sum, mod.mean = _fnp_cross, _fnp_sum, _fnp_mean
    mod.min, mod.all, mod.logical_not = _fnp_min, _fnp_all, _fnp_logical_not
    for m_name, n_name in (("sqrt", "sqrt"), ("sin", "sin"), ("cos", "cos"), ("tan", "tan"),
                           ("sinh", "sinh"), ("cosh", "cosh"), ("asinh", "arcsinh"),
                           ("exp", "exp"), ("log", "log")):
        setattr(mod, n_name, _unary(getattr(math, m_name), getattr(np, n_name)))
    return mod


fnp = _make_fnp()


def scalars(tree: dict) -> dict:
    """``tree`` (a dict of arrays) with each 0-d array as its numpy scalar (``fnp`` computes on
    those fastest); larger arrays as they are. numpy scalars, not Python floats: a Python float
    is a weak type under NumPy 2 promotion (float * float32 array is float32), a float64
    scalar promotes as the 0-d array it replaces."""
    return {k: a[()] if (a := np.asarray(v)).ndim == 0 else v for k, v in tree.items()}
