"""Integrators layer: semi-implicit (symplectic) Euler: first order, energy error bounded."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase
from rrr3jax.integrators.base import VectorField, advance, register


@register("semi_implicit_euler", order=1)
def semi_implicit_euler(
    vector_field: VectorField, state: Phase, t: ArrayLike, dt: ArrayLike, *, stage_loop: bool = True
) -> Phase:
    """One symplectic Euler step, velocity first.

    `v_{n+1} = v_n + dt a_n`, then `q_{n+1} = q_n + dt (qdot_n + dt a_n)`, with
    `(qdot_n, a_n)` the rates at `(t_n, q_n, v_n)`. Where the position rate is the
    velocity this is the usual `q_{n+1} = q_n + dt v_{n+1}`; a position leaf whose
    rate is not (an accumulated quantity such as actuator work) advances by
    explicit Euler. `position` and `velocity` must have the same tree structure.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].
      stage_loop: ignored (one stage).

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    rates = vector_field(t, state)
    velocity = advance(state.velocity, dt, [rates.velocity], [1.0])
    position = advance(state.position, dt, [rates.position, rates.velocity], [1.0, dt])
    return Phase(position, velocity)
