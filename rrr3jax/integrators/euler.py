"""Integrators layer: explicit (forward) Euler: first order, not symplectic."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase
from rrr3jax.integrators.base import VectorField, advance, register


@register("euler", order=1)
def euler(
    vector_field: VectorField, state: Phase, t: ArrayLike, dt: ArrayLike, *, stage_loop: bool = True
) -> Phase:
    """One explicit Euler step, `y_{n+1} = y_n + dt f(t_n, y_n)`.

    Energy of an undamped oscillator grows by a factor `1 + (w dt)^2` a step;
    prefer `semi_implicit_euler` at the same cost.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].
      stage_loop: ignored (one stage).

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    return advance(state, dt, [vector_field(t, state)], [1.0])
