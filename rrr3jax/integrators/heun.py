"""Heun's method (explicit trapezoid, RK2): second order."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.integrators.base import VectorField, advance, register
from rrr3jax.phase import Phase


@register("heun", order=2)
def heun(vector_field: VectorField, state: Phase, t: ArrayLike, dt: ArrayLike) -> Phase:
    """One Heun step: an Euler predictor, then the trapezoid rule.

    `k1 = f(t, y)`, `k2 = f(t + dt, y + dt k1)`, `y_{n+1} = y + dt (k1 + k2) / 2`.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    k1 = vector_field(t, state)
    k2 = vector_field(t + dt, advance(state, dt, [k1], [1.0]))
    return advance(state, dt, [k1, k2], [0.5, 0.5])
