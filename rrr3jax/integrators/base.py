"""Integrators layer: the integrator signature, the name registry, and the shared leafwise update.

An integrator is a pure, stateless function `step(vector_field, state, t, dt)`
that advances a `Phase` by one fixed step. Each integrator module registers its
step under a config name with `register`; `get` looks a name up. Runge-Kutta
methods whose stages each use the previous stage's rate share `chained_stages`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from rrr3jax.algebra.phase import Phase


class VectorField(Protocol):
    """The right-hand side of the first-order system `d(state)/dt = f(t, state)`."""

    def __call__(self, t: ArrayLike, state: Phase) -> Phase:
        """Rates of the state.

        Args:
          t: () time [s].
          state: positions and velocities, leaves of any shape.

        Returns:
          `Phase(position rate, velocity rate)`, with the tree structure of `state`.
        """
        ...


class Integrator(Protocol):
    """A fixed-step integrator: one step of `d(state)/dt = vector_field(t, state)`."""

    def __call__(
        self,
        vector_field: VectorField,
        state: Phase,
        t: ArrayLike,
        dt: ArrayLike,
        *,
        stage_loop: bool = True,
    ) -> Phase:
        """Advance `state` from `t` to `t + dt`.

        Args:
          vector_field: `vector_field(t, state) -> Phase` of rates.
          state: the state at `t`, leaves of any shape.
          t: () time at the start of the step [s].
          dt: () step size [s].
          stage_loop: for a method of several stages, evaluate them in a loop over one
            compiled copy of `vector_field` (see `chained_stages`); else inline them.
            Static; a one-stage method has nothing to loop over.

        Returns:
          The state at `t + dt`, with the structure and leaf dtypes of `state`.
        """
        ...


_REGISTRY: dict[str, tuple[Integrator, int]] = {}


def register(name: str, order: int) -> Callable[[Integrator], Integrator]:
    """Decorator that registers an integrator under a config name.

    Args:
      name: the name `get` maps to the integrator.
      order: its theoretical global order of accuracy.

    Returns:
      A decorator returning the integrator unchanged.
    """

    def decorate(step: Integrator) -> Integrator:
        if name in _REGISTRY:
            raise ValueError(f"integrator {name!r} is already registered")
        _REGISTRY[name] = (step, order)
        return step

    return decorate


def names() -> tuple[str, ...]:
    """The registered integrator names, sorted."""
    return tuple(sorted(_REGISTRY))


def order(name: str) -> int:
    """The theoretical global order of the integrator registered as `name`."""
    return _entry(name)[1]


def get(name: str) -> Integrator:
    """The integrator registered as `name`.

    Args:
      name: a config name, one of `names()`.

    Returns:
      The integrator's step function.

    Raises:
      ValueError: if no integrator has that name; the message lists the valid ones.
    """
    return _entry(name)[0]


def _entry(name: str) -> tuple[Integrator, int]:
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):  # TypeError: an unhashable name
        raise ValueError(
            f"unknown integrator {name!r}: choose one of {', '.join(names())}"
        ) from None


def advance(tree: Any, dt: ArrayLike, rates: Sequence[Any], weights: Sequence[float]) -> Any:
    """`tree + dt * sum_i weights[i] * rates[i]`, leaf by leaf.

    Each result leaf keeps the dtype of the matching `tree` leaf (a float64 `dt`
    or rate does not promote a float32 state), so the state's type is the same
    from step to step, as `lax.scan` requires.

    Args:
      tree: a pytree of arrays, e.g. a `Phase` or its `velocity`.
      dt: () step size [s].
      rates: pytrees with the structure of `tree`.
      weights: one Python float per rate.

    Returns:
      A pytree with the structure and leaf dtypes of `tree`.
    """

    def leaf(x: ArrayLike, *leaf_rates: ArrayLike) -> jax.Array:
        increment = sum(w * r for w, r in zip(weights, leaf_rates, strict=True))
        # result_type(x, float): keeps float32/float64, gives an integer leaf a float type.
        return jnp.asarray(x + dt * increment, dtype=jnp.result_type(x, float))

    return jax.tree_util.tree_map(leaf, tree, *rates)


def chained_stages(
    vector_field: VectorField,
    state: Any,
    t: ArrayLike,
    dt: ArrayLike,
    nodes: Sequence[float],
    weights: Sequence[float],
    stage_loop: bool,
) -> Any:
    """One step of an explicit Runge-Kutta method whose stage i uses only stage i - 1.

    `k_i = f(t + c_i dt, y + c_i dt k_{i-1})`, `y_{n+1} = y + dt sum_i b_i k_i`.

    With `stage_loop` the stages are the iterations of one loop, each under
    `jax.checkpoint`: XLA compiles one copy of the rate function instead of one per
    stage, and reverse-mode differentiation stores a stage's input, not its
    intermediates, and recomputes the stage from it. Without, the stages are inlined.

    Args:
      vector_field: `vector_field(t, state) -> rates` with the structure of `state`.
      state: the state at `t`, a pytree of arrays.
      t: () time at the start of the step [s].
      dt: () step size [s].
      nodes: `c_i`, one Python float per stage, `c_0 = 0`.
      weights: `b_i`, one Python float per stage.
      stage_loop: loop over the stages (static).

    Returns:
      The state at `t + dt`, with the structure and leaf dtypes of `state`.
    """
    dtype = jnp.result_type(dt, float)
    rate_shapes = jax.eval_shape(vector_field, t, state)
    zero_rates = jax.tree_util.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), rate_shapes)

    def stage(carry, coefficients):
        previous, total = carry
        offset, weight = coefficients
        rate = vector_field(t + offset, advance(state, offset, [previous], [1.0]))
        total = jax.tree_util.tree_map(lambda s, r: s + (weight * r).astype(s.dtype), total, rate)
        return (rate, total), None

    coefficients = (jnp.asarray(nodes, dtype) * dt, jnp.asarray(weights, dtype))
    body, unroll = (jax.checkpoint(stage), 1) if stage_loop else (stage, len(nodes))
    (_, total), _ = jax.lax.scan(body, (zero_rates, zero_rates), coefficients, unroll=unroll)
    return advance(state, dt, [total], [1.0])
