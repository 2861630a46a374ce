"""Closed-form small linear algebra (`rrr3jax.algebra.linalg`) against `numpy.linalg`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rrr3jax.algebra import linalg

BATCH = 64
TOL = 1e-12  # relative to the size of the exact answer


def well_conditioned(rng: np.random.Generator, n: int, batch: int = BATCH) -> np.ndarray:
    """Random (batch, n, n) matrices `Q1 diag(s) Q2` with singular values in [0.5, 2]."""
    q1, _ = np.linalg.qr(rng.normal(size=(batch, n, n)))
    q2, _ = np.linalg.qr(rng.normal(size=(batch, n, n)))
    s = rng.uniform(0.5, 2.0, size=(batch, n))
    return q1 @ (s[..., None] * q2)


def spd(rng: np.random.Generator, n: int, batch: int = BATCH) -> np.ndarray:
    """Random symmetric positive definite (batch, n, n), eigenvalues in [0.5, 2]."""
    q, _ = np.linalg.qr(rng.normal(size=(batch, n, n)))
    s = rng.uniform(0.5, 2.0, size=(batch, n))
    return q @ (s[..., None] * np.swapaxes(q, -1, -2))


def assert_close(actual, expected, tol=TOL):
    actual, expected = np.asarray(actual), np.asarray(expected)
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=0.0, atol=tol * scale)


det2 = jax.jit(jax.vmap(linalg.det2))
det3 = jax.jit(jax.vmap(linalg.det3))
inv3 = jax.jit(jax.vmap(linalg.inv3))
solve2 = jax.jit(jax.vmap(linalg.solve2))
solve3 = jax.jit(jax.vmap(linalg.solve3))


def test_det2_and_solve2_match_numpy():
    rng = np.random.default_rng(0)
    m = well_conditioned(rng, 2)
    b = rng.normal(size=(BATCH, 2))
    b_many = rng.normal(size=(BATCH, 2, 4))
    assert_close(det2(m), np.linalg.det(m))
    assert_close(solve2(m, b), np.linalg.solve(m, b[..., None])[..., 0])
    assert_close(solve2(m, b_many), np.linalg.solve(m, b_many))


def test_det3_inv3_solve3_match_numpy():
    rng = np.random.default_rng(1)
    m = well_conditioned(rng, 3)
    b = rng.normal(size=(BATCH, 3))
    b_many = rng.normal(size=(BATCH, 3, 5))
    assert_close(det3(m), np.linalg.det(m))
    assert_close(inv3(m), np.linalg.inv(m))
    assert_close(solve3(m, b), np.linalg.solve(m, b[..., None])[..., 0])
    assert_close(solve3(m, b_many), np.linalg.solve(m, b_many))


def test_cofactor3_is_transposed_adjugate():
    rng = np.random.default_rng(2)
    m = well_conditioned(rng, 3)
    cof = jax.vmap(linalg.cofactor3)(m)
    adjugate = np.linalg.det(m)[:, None, None] * np.linalg.inv(m)
    assert_close(np.swapaxes(cof, -1, -2), adjugate)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_cholesky_solve_and_min_pivot_match_numpy(n):
    rng = np.random.default_rng(10 + n)
    m = spd(rng, n)
    b = rng.normal(size=(BATCH, n))
    x = jax.jit(jax.vmap(linalg.cholesky_solve))(m, b)
    assert_close(x, np.linalg.solve(m, b[..., None])[..., 0])
    pivot = jax.jit(jax.vmap(linalg.cholesky_min_pivot))(m)
    lower = np.linalg.cholesky(m)
    assert_close(pivot, np.min(np.diagonal(lower, axis1=-2, axis2=-1), -1))


def test_cholesky_min_pivot_is_nan_where_not_positive_definite():
    indefinite = jnp.diag(jnp.array([1.0, -1.0, 2.0]))
    assert np.isnan(float(linalg.cholesky_min_pivot(indefinite)))
