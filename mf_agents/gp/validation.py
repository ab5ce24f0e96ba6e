"""Argument checking shared by the GP classes."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def as_inputs(x: ArrayLike, input_dim: int, name: str = "x") -> FloatArray:
    """Inputs as a finite float64 array of shape ``(k, input_dim)``.

    Accepts ``(input_dim,)`` for a single point.

    Raises:
        ValueError: on a wrong shape or a non-finite value (the message names ``name``).
    """
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1 and (arr.shape[0] == input_dim or (input_dim == 1 and arr.shape[0] != 0)):
        arr = arr.reshape(1, input_dim) if arr.shape[0] == input_dim else arr.reshape(-1, 1)
    elif arr.ndim == 0 and input_dim == 1:
        arr = arr.reshape(1, 1)
    if arr.ndim != 2 or arr.shape[1] != input_dim:
        raise ValueError(
            f"{name} must have shape (k, {input_dim}) or ({input_dim},), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def as_targets(y: ArrayLike, k: int, output_dim: int, name: str = "y") -> FloatArray:
    """Targets as a finite float64 array of shape ``(k, output_dim)``.

    Accepts a scalar (``k == output_dim == 1``), ``(output_dim,)`` when ``k == 1``, or ``(k,)``
    when ``output_dim == 1``.

    Raises:
        ValueError: on a wrong shape or a non-finite value (the message names ``name``).
    """
    arr = np.asarray(y, dtype=np.float64)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        if output_dim == 1 and arr.shape[0] == k:
            arr = arr.reshape(k, 1)
        elif k == 1 and arr.shape[0] == output_dim:
            arr = arr.reshape(1, output_dim)
    if arr.shape != (k, output_dim):
        raise ValueError(f"{name} must have shape ({k}, {output_dim}), got {np.shape(y)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr
