"""The classic fourth-order Runge-Kutta method."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.integrators.base import VectorField, advance, register
from rrr3jax.phase import Phase


@register("rk4", order=4)
def rk4(vector_field: VectorField, state: Phase, t: ArrayLike, dt: ArrayLike) -> Phase:
    """One classic RK4 step (four rate evaluations).

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    half = 0.5 * dt
    k1 = vector_field(t, state)
    k2 = vector_field(t + half, advance(state, half, [k1], [1.0]))
    k3 = vector_field(t + half, advance(state, half, [k2], [1.0]))
    k4 = vector_field(t + dt, advance(state, dt, [k3], [1.0]))
    return advance(state, dt, [k1, k2, k3, k4], [1 / 6, 1 / 3, 1 / 3, 1 / 6])
