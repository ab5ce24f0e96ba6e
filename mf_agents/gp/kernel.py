"""Squared-exponential ARD kernel with its observation noise."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass
class SEKernel:
    """Squared-exponential ARD kernel plus Gaussian observation noise.

    ``k(x, x') = outputscale * exp(-0.5 * sum_d ((x_d - x'_d) / l_d) ** 2)``; observations are
    ``y = f(x) + eps`` with ``eps ~ N(0, noise)``.

    Args:
        lengthscale: ``l`` (paper: per-dimension length scales), a float (shared by all
            dimensions) or an array of shape ``(d,)``.
        outputscale: signal variance ``σ²``.
        noise: noise variance ``ω²``.

    Example:
        >>> k = SEKernel(lengthscale=[1.0, 2.0], outputscale=1.0, noise=1e-2)
        >>> k(np.zeros((1, 2)), np.zeros((3, 2))).shape
        (1, 3)
    """

    lengthscale: ArrayLike = 1.0
    outputscale: float = 1.0
    noise: float = 1e-2
    _ls: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ls = np.atleast_1d(np.asarray(self.lengthscale, dtype=np.float64)).copy()
        if ls.ndim != 1 or not np.all(np.isfinite(ls)) or np.any(ls <= 0):
            raise ValueError(f"lengthscale must be positive and finite, got {self.lengthscale!r}")
        if not (np.isfinite(self.outputscale) and self.outputscale > 0):
            raise ValueError(f"outputscale must be positive, got {self.outputscale!r}")
        if not (np.isfinite(self.noise) and self.noise >= 0):
            raise ValueError(f"noise must be >= 0, got {self.noise!r}")
        self.outputscale = float(self.outputscale)
        self.noise = float(self.noise)
        self._ls = ls
        self.lengthscale = ls if ls.size > 1 else float(ls[0])

    def copy(self, **changes: float) -> SEKernel:
        """A new kernel with the same length scales, output scale and noise, or with the given
        ``outputscale`` / ``noise`` in their place.

        Example:
            >>> SEKernel([1.0, 2.0], 4.0, 0.1).copy(outputscale=0.4).outputscale
            0.4
        """
        unknown = set(changes) - {"outputscale", "noise"}
        if unknown:
            raise TypeError(f"SEKernel.copy takes outputscale and noise, got {sorted(unknown)}")
        return SEKernel(
            self._ls.copy(),
            changes.get("outputscale", self.outputscale),
            changes.get("noise", self.noise),
        )

    def lengthscales(self, input_dim: int) -> FloatArray:
        """Length scales broadcast to shape ``(input_dim,)``."""
        if self._ls.size == 1:
            return np.full(input_dim, self._ls[0])
        if self._ls.size != input_dim:
            raise ValueError(f"kernel has {self._ls.size} length scales, inputs have {input_dim}")
        return self._ls

    def __call__(self, X1: FloatArray, X2: FloatArray) -> FloatArray:
        """Cross-covariance ``K(X1, X2)`` of the latent function, shape ``(n1, n2)``."""
        ls = self.lengthscales(X1.shape[1])
        if X1.shape[0] == 1 or X2.shape[0] == 1:  # one point against many: differences
            diff = (X2 - X1) / ls
            one = np.exp(-0.5 * np.einsum("ij,ij->i", diff, diff)) * self.outputscale
            return one[None, :] if X1.shape[0] == 1 else one[:, None]
        A = X1 / ls
        B = X2 / ls
        sq = (
            np.einsum("ij,ij->i", A, A)[:, None]
            + np.einsum("ij,ij->i", B, B)[None, :]
            - 2.0 * (A @ B.T)
        )
        np.maximum(sq, 0.0, out=sq)
        sq *= -0.5
        np.exp(sq, out=sq)
        sq *= self.outputscale
        return sq

    def diag(self, X: FloatArray) -> FloatArray:
        """Prior variance ``k(x, x)`` at each row of ``X``, shape ``(n,)``."""
        return np.full(X.shape[0], self.outputscale)

    def to_dict(self) -> dict[str, object]:
        """Plain-value representation (for ``state_dict``)."""
        return {
            "lengthscale": np.array(self._ls),
            "outputscale": self.outputscale,
            "noise": self.noise,
        }

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> SEKernel:
        """Inverse of `to_dict`."""
        return cls(
            lengthscale=np.asarray(d["lengthscale"], dtype=np.float64),
            outputscale=float(d["outputscale"]),  # type: ignore[arg-type]
            noise=float(d["noise"]),  # type: ignore[arg-type]
        )
