"""One dense QP through OSQP, called directly (the baseline solves two per control step).

    min 1/2 x^T P x + q^T x   s.t.  G x <= h,  A x = b

The same problem :func:`qpsolvers.solve_qp` hands to OSQP, without its per-call sparse-matrix
bookkeeping, which cost about four times the solve itself at this size (a 9-DoF robot: ~25
variables, ~60 constraints, 250 Hz).
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse


def solve(p: np.ndarray, q: np.ndarray, g: np.ndarray | None = None, h: np.ndarray | None = None,
          a: np.ndarray | None = None, b: np.ndarray | None = None, *, eps_abs: float = 1e-6,
          eps_rel: float = 1e-6, max_iter: int = 4000, polish: bool = False) -> np.ndarray | None:
    """Solve the QP with OSQP; the minimiser (n,), or None if OSQP does not report it solved.

    ``p`` (n, n) symmetric positive semidefinite, ``q`` (n,), ``g`` (m, n) / ``h`` (m,)
    inequalities, ``a`` (k, n) / ``b`` (k,) equalities (dense arrays; either pair may be None).
    """
    n = q.shape[0]
    rows, lo, up = [], [], []
    if g is not None:
        rows.append(g)
        lo.append(np.full(g.shape[0], -np.inf))
        up.append(h)
    if a is not None:
        rows.append(a)
        lo.append(b)
        up.append(b)
    cons = np.vstack(rows) if rows else np.zeros((0, n))
    prob = osqp.OSQP()
    prob.setup(scipy.sparse.csc_matrix(np.triu(p)), q, scipy.sparse.csc_matrix(cons),
               np.concatenate(lo) if lo else np.zeros(0), np.concatenate(up) if up else
               np.zeros(0), eps_abs=eps_abs, eps_rel=eps_rel, max_iter=max_iter,
               polishing=polish, verbose=False)
    res = prob.solve(raise_error=False)
    if res.info.status not in ("solved", "solved inaccurate") or res.x is None:
        return None
    x = np.asarray(res.x, dtype=np.float64)
    return x if np.all(np.isfinite(x)) else None
