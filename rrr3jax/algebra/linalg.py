"""Algebra layer: closed-form small linear algebra for the hot loop.

Batched `jnp.linalg` on 2x2/3x3 matrices is slow on CPU (JAX issue #11321), and
its batched factorizations were seen to deadlock XLA's CPU thread pool at large
batch, so these are written out by hand. Every function is for one matrix;
`jax.vmap` them over a batch.

Examples:
  >>> import jax.numpy as jnp
  >>> from rrr3jax.algebra.linalg import solve3
  >>> m = jnp.array([[2.0, 0.0, 0.0], [0.0, 4.0, 0.0], [1.0, 0.0, 1.0]])
  >>> solve3(m, jnp.array([2.0, 4.0, 3.0])).tolist()
  [1.0, 1.0, 2.0]
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def det2(m: Array) -> Array:
    """Determinant of a (2, 2) matrix."""
    return m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]


def solve2(m: Array, b: Array) -> Array:
    """Solves the (2, 2) system `m x = b` by Cramer's rule; `b` and `x` are (2,) or (2, k)."""
    adj = jnp.array([[m[1, 1], -m[0, 1]], [-m[1, 0], m[0, 0]]])
    return (adj @ b) / det2(m)


def cofactor3(m: Array) -> Array:
    """Cofactor matrix of a (3, 3) matrix (the adjugate is its transpose)."""
    c0 = jnp.cross(m[1], m[2])
    c1 = jnp.cross(m[2], m[0])
    c2 = jnp.cross(m[0], m[1])
    return jnp.stack([c0, c1, c2])


def det3(m: Array) -> Array:
    """Determinant of a (3, 3) matrix."""
    return jnp.dot(m[0], jnp.cross(m[1], m[2]))


def inv3(m: Array) -> Array:
    """Inverse of a (3, 3) matrix through its adjugate."""
    cof = cofactor3(m)
    return cof.T / jnp.dot(m[0], cof[0])


def solve3(m: Array, b: Array) -> Array:
    """Solves the (3, 3) system `m x = b` through the adjugate; `b`, `x` are (3,) or (3, k)."""
    cof = cofactor3(m)
    return (cof.T @ b) / jnp.dot(m[0], cof[0])


def _cholesky(m: Array) -> list[list[Array]]:
    """Unrolled Cholesky factor of a small SPD matrix (n, n), n static, as nested lists."""
    n = m.shape[0]
    lower = [[None] * n for _ in range(n)]
    for j in range(n):
        diag = m[j, j] - sum(lower[j][k] ** 2 for k in range(j))
        lower[j][j] = jnp.sqrt(diag)
        for i in range(j + 1, n):
            off = m[i, j] - sum(lower[i][k] * lower[j][k] for k in range(j))
            lower[i][j] = off / lower[j][j]
    return lower


def cholesky_min_pivot(m: Array) -> Array:
    """Smallest diagonal entry () of the Cholesky factor of SPD `m` (n, n) (NaN where not SPD)."""
    lower = _cholesky(m)
    return jnp.min(jnp.stack([lower[i][i] for i in range(m.shape[0])]))


def cholesky_solve(m: Array, b: Array) -> Array:
    """Solves `m x = b` for a small symmetric positive definite `m` (n, n), n static.

    An unrolled Cholesky factorization and two triangular sweeps; `b` and `x` are (n,).
    """
    n = m.shape[0]
    lower = _cholesky(m)
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(lower[i][k] * y[k] for k in range(i))) / lower[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(lower[k][i] * x[k] for k in range(i + 1, n))) / lower[i][i]
    return jnp.stack(x)
