"""Semi-implicit (symplectic) Euler: first order, energy error bounded."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.integrators.base import VectorField, advance, register
from rrr3jax.phase import Phase


@register("semi_implicit_euler", order=1)
def semi_implicit_euler(
    vector_field: VectorField, state: Phase, t: ArrayLike, dt: ArrayLike
) -> Phase:
    """One symplectic Euler step, velocity first.

    `v_{n+1} = v_n + dt a(t_n, q_n, v_n)`, then `q_{n+1} = q_n + dt v_{n+1}`.
    The position rate returned by `vector_field` is ignored: this assumes it
    equals the velocity (true for every model here), and needs `position` and
    `velocity` to have the same tree structure.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates; only the velocity
        rate (acceleration) is used.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    acceleration = vector_field(t, state).velocity
    velocity = advance(state.velocity, dt, [acceleration], [1.0])
    position = advance(state.position, dt, [velocity], [1.0])
    return Phase(position, velocity)
