"""The classic fourth-order Runge-Kutta method."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.integrators.base import VectorField, chained_stages, register
from rrr3jax.phase import Phase


@register("rk4", order=4)
def rk4(
    vector_field: VectorField,
    state: Phase,
    t: ArrayLike,
    dt: ArrayLike,
    *,
    stage_loop: bool = True,
) -> Phase:
    """One classic RK4 step (four rate evaluations, `chained_stages`).

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].
      stage_loop: loop over the stages (see `chained_stages`) or inline them.

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    return chained_stages(
        vector_field, state, t, dt, (0.0, 0.5, 0.5, 1.0), (1 / 6, 1 / 3, 1 / 3, 1 / 6), stage_loop
    )
