"""A growable lower Cholesky factor, extended block by block, with jitter escalation.

The factor ``L`` (``L Lᵀ = K + diag(noise + jitter)``) is stored as row panels: panel ``b``
holds rows ``[b·B, (b+1)·B)`` and columns ``[0, (b+1)·B)`` (``B`` = ``block_size``). Panels are
allocated once and never copied, so the factor grows with no O(n²) copying and uses about
``n²/2`` floats (10 000 samples: 0.4 GB). Forward substitution ``L⁻¹ b`` runs panel by panel: a
matrix-vector product on a strided view (no copy) and a small triangular solve on the diagonal
block, so one added sample costs O(n²) with BLAS speed.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.linalg.blas import dtrsm, dtrsv

FloatArray = NDArray[np.float64]


class CholeskyError(RuntimeError):
    """A Cholesky factorisation failed even after jitter escalation.

    The model that raised it is left as it was before the failing call.
    """


def jitter_sequence(jitter: float, max_jitter: float) -> list[float]:
    """Extra jitters tried in turn: ``0, jitter, 10·jitter, …`` while ``≤ max_jitter``.

    ``jitter <= 0`` disables escalation (only ``0`` is tried).
    """
    seq = [0.0]
    j = float(jitter)
    while j > 0 and j <= max_jitter * (1 + 1e-12):
        seq.append(j)
        j *= 10
    return seq


def safe_cholesky(
    S: FloatArray,
    diag_add: FloatArray,
    jitters: list[float],
    scale: float,
    what: str,
) -> tuple[FloatArray, float]:
    """Cholesky factor of ``S + diag(diag_add) + j·I``, trying each ``j`` in ``jitters``.

    A factor is accepted only if every pivot² is at least half the diagonal that was added
    (``diag_add + j``; in exact arithmetic it is at least all of it) and above
    ``1e-10·scale``. This rejects factors that "succeed" on round-off alone, e.g. for
    duplicate inputs without noise.

    Args:
        S: symmetric matrix, shape ``(k, k)`` (not modified).
        diag_add: per-row noise (plus earlier jitter) added to the diagonal, shape ``(k,)``.
        jitters: extra jitters to try, in order (see `jitter_sequence`).
        scale: typical prior variance, for the absolute pivot floor.
        what: description of the samples, for the error message.

    Returns:
        ``(L, j)``: lower factor, shape ``(k, k)``, and the jitter used.

    Raises:
        CholeskyError: if no jitter gives an acceptable factor.
    """
    base = np.diag(S) + diag_add
    tried = 0.0
    if S.shape == (1, 1):  # one sample: the factor is a square root (LAPACK costs ~100 µs)
        for j in jitters:
            tried = j
            value = float(base[0]) + j
            if not np.isfinite(value):
                break
            if value > 0.0 and value >= max(0.5 * (float(diag_add[0]) + j), 1e-10 * scale):
                return np.array([[np.sqrt(value)]]), j
        jitters = []
    for j in jitters:
        tried = j
        M = S.copy()
        M[np.diag_indices_from(M)] = base + j
        if not np.all(np.isfinite(M)):
            break
        try:
            L = scipy.linalg.cholesky(M, lower=True, overwrite_a=True, check_finite=False)
        except np.linalg.LinAlgError:
            continue
        piv = np.diag(L) ** 2
        floor = np.maximum(0.5 * (diag_add + j), 1e-10 * scale)
        if np.all(np.isfinite(L)) and np.all(piv >= floor):
            return L, j
    raise CholeskyError(
        f"Cholesky factorisation failed for {what}: last jitter tried {tried:g} "
        f"(jitters tried: {', '.join(f'{j:g}' for j in jitters)})"
    )


class BlockCholesky:
    """Lower-triangular factor grown by appending rows, stored in row panels.

    Args:
        block_size: rows per panel.
    """

    def __init__(self, block_size: int = 256) -> None:
        self.block_size = int(block_size)
        self._panels: list[FloatArray] = []
        # each panel's diagonal block again, Fortran-ordered for BLAS (a strided view of a
        # panel is copied by every LAPACK call), with ones on the diagonal past the last row
        self._diag: list[FloatArray] = []
        self.n = 0

    def reset(self) -> None:
        """Forget all rows (panels are kept for reuse)."""
        self.n = 0
        for D in self._diag:
            D[:] = np.eye(D.shape[0])

    def _ensure(self, n_total: int) -> None:
        bs = self.block_size
        while len(self._panels) * bs < n_total:
            b = len(self._panels)
            self._panels.append(np.zeros((bs, (b + 1) * bs)))
            self._diag.append(np.asfortranarray(np.eye(bs)))

    @property
    def nbytes(self) -> int:
        """Bytes held by the panels."""
        return sum(p.nbytes for p in self._panels)

    def solve(self, B: FloatArray, n: int | None = None) -> FloatArray:
        """Forward substitution ``L[:n, :n]⁻¹ B``.

        Args:
            B: right-hand side, shape ``(n,)`` or ``(n, k)``.
            n: number of leading rows to use (default: all).

        Returns:
            Solution with the shape of ``B`` (a new array).
        """
        n = self.n if n is None else n
        X = np.array(B, dtype=np.float64, copy=True)
        bs = self.block_size
        for b in range((n + bs - 1) // bs):
            s, e = b * bs, min((b + 1) * bs, n)
            P = self._panels[b]
            r = X[s:e]
            if s > 0:
                r -= P[: e - s, :s] @ X[:s]
            X[s:e] = self._diag_solve(b, r, e - s, trans=False)
        return X

    def _diag_solve(self, b: int, r: FloatArray, rows: int, trans: bool) -> FloatArray:
        """``D⁻¹ r`` (or ``D⁻ᵀ r``) for panel ``b``'s diagonal block ``D`` cut to ``rows``, by
        BLAS on its Fortran copy. Forward substitution never reads the rows past ``rows``, so
        there the right-hand side is padded with zeros to the full block (no copy of ``D``);
        a backward one would read them, so it solves on a copy of the cut block."""
        bs = self.block_size
        D = self._diag[b]
        lower_t = 1 if trans else 0
        if rows < bs and trans:
            out: FloatArray = scipy.linalg.solve_triangular(
                D[:rows, :rows], r, lower=True, trans="T", check_finite=False
            )
            return out
        if rows < bs:
            pad = np.zeros((bs, *r.shape[1:]))
            pad[:rows] = r
            r = pad
        if r.ndim == 1:
            x = dtrsv(D, r, lower=1, trans=lower_t)
        else:
            x = dtrsm(1.0, D, r, lower=1, trans_a=lower_t)
        return np.asarray(x[:rows])

    def solve_transpose(self, B: FloatArray, n: int | None = None) -> FloatArray:
        """Back substitution ``L[:n, :n]⁻ᵀ B``.

        Args:
            B: right-hand side, shape ``(n,)`` or ``(n, k)``.
            n: number of leading rows to use (default: all).

        Returns:
            Solution with the shape of ``B`` (a new array).
        """
        n = self.n if n is None else n
        X = np.array(B, dtype=np.float64, copy=True)
        bs = self.block_size
        n_blocks = (n + bs - 1) // bs
        for b in range(n_blocks - 1, -1, -1):
            s, e = b * bs, min((b + 1) * bs, n)
            r = X[s:e]
            for b2 in range(b + 1, n_blocks):
                s2, e2 = b2 * bs, min((b2 + 1) * bs, n)
                r -= self._panels[b2][: e2 - s2, s:e].T @ X[s2:e2]
            X[s:e] = self._diag_solve(b, r, e - s, trans=True)
        return X

    def rows(self, start: int, stop: int) -> FloatArray:
        """Dense copy of rows ``[start, stop)``, columns ``[0, stop)``."""
        out = np.zeros((stop - start, stop))
        bs = self.block_size
        for i in range(start, stop):
            b, o = divmod(i, bs)
            out[i - start, : i + 1] = self._panels[b][o, : i + 1]
        return out

    def diag(self) -> FloatArray:
        """Diagonal of the factor, shape ``(n,)``."""
        bs = self.block_size
        return np.array([self._panels[i // bs][i % bs, i] for i in range(self.n)])

    def dense(self) -> FloatArray:
        """Dense ``(n, n)`` copy of the factor (for tests and debugging)."""
        return self.rows(0, self.n)

    def append(self, L21: FloatArray, L22: FloatArray) -> None:
        """Append ``k`` rows ``[L21, L22]`` (shapes ``(k, n)`` and ``(k, k)``, ``L22`` lower)."""
        k = L22.shape[0]
        n = self.n
        self._ensure(n + k)
        bs = self.block_size
        i = 0
        while i < k:
            row = n + i
            b, o = divmod(row, bs)
            cnt = min(k - i, bs - o)
            P = self._panels[b]
            P[o : o + cnt, :n] = L21[i : i + cnt]
            width = min(n + k, P.shape[1])
            P[o : o + cnt, n:width] = L22[i : i + cnt, : width - n]
            self._diag[b][o : o + cnt, :] = P[o : o + cnt, b * bs : (b + 1) * bs]
            i += cnt
        self.n = n + k

    def copy_state(self) -> tuple[int]:
        """Snapshot needed to undo `append` (rows past ``n`` are ignored)."""
        return (self.n,)

    def restore(self, snap: tuple[int]) -> None:
        """Undo to a snapshot from `copy_state`."""
        self.n = snap[0]
