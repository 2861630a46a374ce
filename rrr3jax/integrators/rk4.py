"""Integrators layer: the classic fourth-order Runge-Kutta method."""

from __future__ import annotations

from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase
from rrr3jax.integrators.base import VectorField, chained_stages, register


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

    `k1 = f(t, y)`, `k2 = f(t + dt/2, y + dt/2 k1)`, `k3 = f(t + dt/2, y + dt/2 k2)`,
    `k4 = f(t + dt, y + dt k3)`, `y_{n+1} = y + dt (k1 + 2 k2 + 2 k3 + k4) / 6`.

    Args:
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the state at `t`, leaves of any shape.
      t: () time at the start of the step [s].
      dt: () step size [s].
      stage_loop: loop over the stages (see `chained_stages`) or inline them.

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.

    Examples:
      One step of 0.1 s of the oscillator `q'' = -q` from `q = 1` at rest
      (`cos(0.1) = 0.99500417`):

      >>> import jax.numpy as jnp
      >>> import numpy as np
      >>> from rrr3jax.integrators import rk4
      >>> from rrr3jax.algebra.phase import Phase
      >>> def oscillator(t, state):
      ...     return Phase(state.velocity, -state.position)
      >>> state = rk4(oscillator, Phase(jnp.array([1.0]), jnp.array([0.0])), 0.0, 0.1)
      >>> np.asarray(state.position).round(6)
      array([0.995004])
    """
    return chained_stages(
        vector_field, state, t, dt, (0.0, 0.5, 0.5, 1.0), (1 / 6, 1 / 3, 1 / 3, 1 / 6), stage_loop
    )
