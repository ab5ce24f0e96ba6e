"""The growable Cholesky factor: solves against numpy's, whatever the panel fill."""

from __future__ import annotations

import numpy as np
import pytest

from mf_agents.gp.cholesky import BlockCholesky, CholeskyError, jitter_sequence, safe_cholesky


def _spd(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return A @ A.T + n * np.eye(n)


def _grown(L: np.ndarray, chunks: list[int], block_size: int) -> BlockCholesky:
    f = BlockCholesky(block_size)
    at = 0
    for k in chunks:
        f.append(L[at : at + k, :at], L[at : at + k, at : at + k])
        at += k
    return f


@pytest.mark.parametrize("n", [5, 8, 13, 16])
def test_solves_match_dense(n: int) -> None:
    K = _spd(n, n)
    L = np.linalg.cholesky(K)
    f = _grown(L, [1, 3, 1] + [1] * (n - 5), block_size=4)  # panels full and partial
    np.testing.assert_allclose(f.dense(), L, atol=1e-12)
    rng = np.random.default_rng(0)
    b, B = rng.standard_normal(n), rng.standard_normal((n, 3))
    np.testing.assert_allclose(f.solve(b), np.linalg.solve(L, b), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.solve(B), np.linalg.solve(L, B), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.solve_transpose(b), np.linalg.solve(L.T, b), rtol=1e-10)
    np.testing.assert_allclose(f.solve_transpose(B), np.linalg.solve(L.T, B), rtol=1e-10)
    # a leading part of the factor (rows past m exist but must not be read)
    m = n - 3
    Lm = L[:m, :m]
    np.testing.assert_allclose(f.solve(b[:m], m), np.linalg.solve(Lm, b[:m]), rtol=1e-10)
    np.testing.assert_allclose(
        f.solve_transpose(B[:m], m), np.linalg.solve(Lm.T, B[:m]), rtol=1e-10
    )


def test_solves_after_undo_and_reset_ignore_old_rows() -> None:
    K = _spd(11, 1)
    L = np.linalg.cholesky(K)
    f = _grown(L, [6], block_size=4)
    snap = f.copy_state()
    f.append(L[6:11, :6] * 3.0, L[6:11, 6:11] * 5.0)  # rows later undone
    f.restore(snap)
    b = np.arange(6.0)
    np.testing.assert_allclose(f.solve(b), np.linalg.solve(L[:6, :6], b), rtol=1e-10)
    np.testing.assert_allclose(f.solve_transpose(b), np.linalg.solve(L[:6, :6].T, b), rtol=1e-10)
    f.reset()
    f.append(np.zeros((3, 0)), L[:3, :3])
    np.testing.assert_allclose(f.solve(b[:3]), np.linalg.solve(L[:3, :3], b[:3]), rtol=1e-10)
    np.testing.assert_allclose(
        f.solve_transpose(b[:3]), np.linalg.solve(L[:3, :3].T, b[:3]), rtol=1e-10
    )


def test_one_by_one_factor_and_its_jitter() -> None:
    jit = jitter_sequence(1e-8, 1e-2)
    L, j = safe_cholesky(np.array([[4.0]]), np.array([0.0]), jit, 1.0, "x")
    assert L.shape == (1, 1) and L[0, 0] == 2.0 and j == 0.0
    # a pivot lost to round-off is refused until a jitter makes it count
    L, j = safe_cholesky(np.array([[1e-13]]), np.array([0.0]), jit, 1.0, "x")
    assert j == 1e-8 and L[0, 0] == pytest.approx(np.sqrt(1e-8 + 1e-13))
    with pytest.raises(CholeskyError, match="sample 3"):
        safe_cholesky(np.array([[-1.0]]), np.array([0.0]), jit, 1.0, "sample 3")
    with pytest.raises(CholeskyError):
        safe_cholesky(np.array([[np.nan]]), np.array([0.0]), jit, 1.0, "x")
