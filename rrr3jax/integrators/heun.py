"""Integrators layer: Heun's method (explicit trapezoid, RK2): second order."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase
from rrr3jax.integrators.base import VectorField, chained_stages, register


@register("heun", order=2)
def heun(
    vector_field: VectorField,
    state: Phase,
    t: ArrayLike,
    dt: ArrayLike,
    *,
    stage_loop: bool = True,
) -> Phase:
    """One Heun step: an Euler predictor, then the trapezoid rule (`chained_stages`).

    `k1 = f(t, y)`, `k2 = f(t + dt, y + dt k1)`, `y_{n+1} = y + dt (k1 + k2) / 2`.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].
      stage_loop: loop over the stages (see `chained_stages`) or inline them.

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    return chained_stages(vector_field, state, t, dt, (0.0, 1.0), (0.5, 0.5), stage_loop)
