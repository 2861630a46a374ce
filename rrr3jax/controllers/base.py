"""Controllers layer: the controller signature and the gains.

A controller is a frozen dataclass (a pytree: structure static, arrays leaves)
with `torque(gains, params, observation, reference, t) -> tau (3,)` [N m].
Controllers that need the plant's dynamics (gravity compensation, computed
torque) hold a model and call only its `inverse_dynamics*` methods, so they
work with every formulation.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from jax import Array

from rrr3jax.controllers.references import Reference
from rrr3jax.dynamics.base import Observation
from rrr3jax.robots.params import RobotParams


class Gains(NamedTuple):
    """Feedback gains, one per joint (or per pose coordinate in task space).

    Attributes:
      kp: (3,) proportional gains: [N m / rad] for PD; [1/s^2] for computed torque.
      kd: (3,) derivative gains: [N m s / rad] for PD; [1/s] for computed torque.
    """

    kp: Array
    kd: Array


class Controller(Protocol):
    """What every controller is: `torque(gains, params, observation, reference, t) -> tau (3,)`."""

    def torque(
        self,
        gains: Gains,
        params: RobotParams,
        observation: Observation,
        reference: Reference,
        t: Array,
    ) -> Array:
        """Actuator torques at time `t`.

        Args:
          gains: the feedback gains (leaves, so they can be tuned).
          params: the robot the controller believes in.
          observation: the measured state (absolute angles and pose, for every model).
          reference: what to track.
          t: () time [s].

        Returns:
          (3,) torques at the actuated joints [N m].
        """
