"""Integrators layer: fixed-step rollouts: `lax.scan` over an integrator, saving every few steps."""

from __future__ import annotations

import operator
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import lax
from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase
from rrr3jax.integrators.base import Integrator, VectorField


def integrate(
    step: Integrator,
    vector_field: VectorField,
    state: Phase,
    t0: ArrayLike,
    dt: ArrayLike,
    num_steps: int,
    save_every: int = 1,
    post_step: Callable[[Phase], Phase] | None = None,
) -> tuple[Phase, Phase, jax.Array]:
    """Take `num_steps` fixed steps of `step` from `state` at `t0`.

    Step `k` (from 0) starts at `t0 + k * dt`, computed from the integer step
    count rather than accumulated, so times do not drift over long rollouts.
    The initial state is not saved; prepend it if you want it. Not jitted
    itself: jit the caller, with `step`, `vector_field` and `post_step` closed
    over or static, and `num_steps`, `save_every` static.

    Args:
      step: an integrator, e.g. `rrr3jax.integrators.get("rk4")`.
      vector_field: `vector_field(t, state) -> Phase` of rates.
      state: the initial state at `t0`, leaves of any shape.
      t0: () initial time [s].
      dt: () step size [s].
      num_steps: total number of steps, a static int >= 1.
      save_every: save the state after every `save_every` steps, a static int
        >= 1 dividing `num_steps`.
      post_step: optional `post_step(state) -> state` applied after every step,
        e.g. a projection back onto the closure constraints.

    Returns:
      `(final_state, saved_states, saved_times)`: the state after `num_steps`
      steps; the states after steps `save_every, 2 save_every, ..., num_steps`,
      each leaf with a leading axis of length `num_steps // save_every`; and
      their times `(num_steps // save_every,)` [s].

    Raises:
      ValueError: if `num_steps` or `save_every` is not a static int >= 1, or
        `save_every` does not divide `num_steps`.

    Examples:
      The oscillator `q'' = -q` over 1 s in 10 RK4 steps, saved every 5
      (`cos(1) = 0.5403023`):

      >>> import jax.numpy as jnp
      >>> import numpy as np
      >>> from rrr3jax.integrators import integrate, rk4
      >>> from rrr3jax.algebra.phase import Phase
      >>> def oscillator(t, state):
      ...     return Phase(state.velocity, -state.position)
      >>> start = Phase(jnp.array([1.0]), jnp.array([0.0]))
      >>> final, saved, times = integrate(rk4, oscillator, start, 0.0, 0.1, 10, save_every=5)
      >>> np.asarray(final.position).round(6), saved.position.shape, times.tolist()
      (array([0.540303]), (2, 1), [0.5, 1.0])
    """
    num_steps = _static_count("num_steps", num_steps)
    save_every = _static_count("save_every", save_every)
    if num_steps % save_every != 0:
        raise ValueError(
            f"save_every={save_every} must divide num_steps={num_steps}: "
            "saved states are evenly spaced and the last one is the final state"
        )
    num_saves = num_steps // save_every

    def one_step(current: Phase, index: jax.Array) -> tuple[Phase, None]:
        new = step(vector_field, current, t0 + index * dt, dt)
        if post_step is not None:
            new = post_step(new)
        return new, None

    def one_save(current: Phase, first_index: jax.Array) -> tuple[Phase, Phase]:
        current, _ = lax.scan(one_step, current, first_index + jnp.arange(save_every))
        return current, current

    save_indices = jnp.arange(1, num_saves + 1) * save_every
    final_state, saved_states = lax.scan(one_save, state, save_indices - save_every)
    saved_times = t0 + save_indices * dt
    return final_state, saved_states, saved_times


def _static_count(name: str, value: int) -> int:
    try:
        count = operator.index(value)
    except TypeError:
        raise ValueError(
            f"{name} must be a static Python int, got {value!r}; mark it static under jit"
        ) from None
    if count < 1:
        raise ValueError(f"{name} must be >= 1, got {count}")
    return count
