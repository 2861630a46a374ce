"""Algebra layer: elementary functions that stay differentiable at the edges of their domain.

Each returns the plain function's value and a finite gradient where the plain
one is infinite or NaN (a chain stretched straight, a zero vector), so a
gradient through a rollout that touches such a point stays finite.

Examples:
  >>> import jax
  >>> import jax.numpy as jnp
  >>> from rrr3jax.algebra.safe_math import safe_norm
  >>> jax.grad(safe_norm)(jnp.zeros(2)).tolist()
  [0.0, 0.0]
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array


@jax.custom_jvp
def quotient(a: Array, b: Array) -> Array:
    """`a / b` (elementwise), differentiated as `(da - (a / b) db) / b`: one reciprocal of `b`."""
    return a / b


@quotient.defjvp
def _quotient_jvp(primals, tangents):
    (a, b), (da, db) = primals, tangents
    q = a / b
    return q, (da - q * db) * (1.0 / b)


def safe_sqrt(x: Array, floor: float = 0.0) -> Array:
    """`sqrt(max(x, floor))` (elementwise) whose gradient is 0, not inf/NaN, where `x <= floor`."""
    positive = x > floor
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), jnp.sqrt(floor))


def safe_norm(v: Array, axis: int = -1) -> Array:
    """Euclidean norm (...) of vectors along `axis` with a zero (not NaN) gradient at 0."""
    return safe_sqrt(jnp.sum(v * v, axis=axis))


def safe_atan2(y: Array, x: Array) -> Array:
    """`atan2(y, x)` [rad] (elementwise) with a zero gradient, not NaN, at `x = y = 0`."""
    origin = (x == 0.0) & (y == 0.0)
    return jnp.where(origin, 0.0, jnp.arctan2(jnp.where(origin, 1.0, y), x))


def unwrap_near(angle: Array, reference: Array) -> Array:
    """`angle + 2 pi k` [rad] closest to `reference` [rad], elementwise, `k` an integer.

    (Angles are never wrapped elsewhere.)
    """
    return reference + jnp.remainder(angle - reference + jnp.pi, 2.0 * jnp.pi) - jnp.pi
