"""Inducing-point selection by greedy pivoted Cholesky."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from mf_agents.gp.kernel import SEKernel

FloatArray = NDArray[np.float64]


def select_inducing(
    X: FloatArray, m: int, kernel: SEKernel, tol: float = 1e-10
) -> NDArray[np.intp]:
    """Indices of ``m`` rows of ``X`` chosen by greedy pivoted Cholesky of ``K(X, X)``.

    Each step picks the point with the largest prior variance left unexplained by the points
    already chosen (the pivot of a partial Cholesky factorisation), so points spread out like
    farthest-point sampling in the kernel's metric and near-duplicates are never both chosen.
    Cost O(n·m²). Stops early when every residual variance is below ``tol·outputscale``.

    Args:
        X: candidate points, shape ``(n, d)``.
        m: number of points wanted (at most ``n``).
        kernel: the kernel defining the metric.
        tol: relative residual-variance threshold for stopping early.

    Returns:
        Indices, shape ``(k,)`` with ``k <= m``, in selection order.
    """
    n = X.shape[0]
    m = min(m, n)
    res = kernel.diag(X).astype(np.float64, copy=True)
    Lsel = np.zeros((n, m))
    chosen: list[int] = []
    for j in range(m):
        i = int(np.argmax(res))
        if res[i] <= tol * kernel.outputscale:
            break
        col = kernel(X, X[i : i + 1])[:, 0] - Lsel[:, :j] @ Lsel[i, :j]
        col /= np.sqrt(res[i])
        Lsel[:, j] = col
        res -= col**2
        res[i] = -np.inf
        chosen.append(i)
    return np.asarray(chosen, dtype=np.intp)
