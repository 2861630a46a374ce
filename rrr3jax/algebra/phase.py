"""Algebra layer: the phase state shared by every dynamics model and integrator."""

from __future__ import annotations

from typing import NamedTuple

from jax import Array


class Phase(NamedTuple):
    """A mechanical state: generalized positions and their rates.

    A vector field returns a `Phase` too, holding `(position rate, velocity
    rate)`; for every model here the position rate equals the velocity.

    Attributes:
      position: (n,) generalized coordinates (units of the model).
      velocity: (n,) their time derivatives.
    """

    position: Array
    velocity: Array
