"""Controllers layer: feedback controllers: the paper's PD, PD with gravity compensation,
computed torque.

The PD is the paper's (Fig. 3); computed torque (inverse dynamics) works in joint
or task space.

Each is a frozen dataclass registered as a pytree, with the `Controller`
signature of `rrr3jax.controllers.base`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.controllers.base import Gains
from rrr3jax.controllers.references import Reference
from rrr3jax.dynamics.base import Model, Observation
from rrr3jax.robots.params import RobotParams


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class NoTorque:
    """Zero torque: the robot moves under gravity alone."""

    def torque(self, gains, params, observation, reference, t) -> Array:
        """Zeros (3,) [N m], whatever the arguments."""
        return jnp.zeros_like(observation.theta)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PD:
    """The paper's PD on the actuated joints (Fig. 3).

    `tau = Kp (theta_d - theta) + Kd (thetadot_d - thetadot)`, with `Kp` [N m / rad]
    and `Kd` [N m s / rad] from `Gains`.
    """

    def torque(
        self, gains: Gains, params: RobotParams, observation: Observation, reference: Reference, t
    ) -> Array:
        """PD torques on the joint error to `reference.joints(params, t)`.

        Args:
          gains: (3,) `kp`, `kd` each.
          params: the robot.
          observation: the measured state.
          reference: the target motion.
          t: () time [s].

        Returns:
          (3,) torques [N m].
        """
        desired = reference.joints(params, t)
        return gains.kp * (desired.value - observation.theta) + gains.kd * (
            desired.rate - observation.theta_rate
        )


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PDGravity:
    """PD plus the model's static gravity torque at the current configuration.

    `tau = PD + ID(theta, 0, 0)`: the inverse dynamics at zero rates and accelerations.

    Attributes:
      model: the dynamics whose `inverse_dynamics` gives the gravity torque.
    """

    model: Model

    def torque(
        self, gains: Gains, params: RobotParams, observation: Observation, reference: Reference, t
    ) -> Array:
        """PD torques plus the gravity torque of `model` at the observed configuration.

        Args:
          gains: (3,) `kp`, `kd` each.
          params: the robot.
          observation: the measured state.
          reference: the target motion.
          t: () time [s].

        Returns:
          (3,) torques [N m].
        """
        still = observation._replace(
            theta_rate=jnp.zeros_like(observation.theta_rate),
            pose_rate=jnp.zeros_like(observation.pose_rate),
        )
        gravity = self.model.inverse_dynamics(params, still, jnp.zeros_like(observation.theta))
        return PD().torque(gains, params, observation, reference, t) + gravity


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ComputedTorque:
    """Inverse-dynamics control: the error obeys `e'' + Kd e' + Kp e = 0`.

    Attributes:
      model: the dynamics whose `inverse_dynamics` (joint) or
        `inverse_dynamics_task` (task) is used.
      space: `"joint"` (errors in theta) or `"task"` (errors in X) (static).
    """

    model: Model
    space: str = dataclasses.field(default="joint", metadata=dict(static=True))

    def __post_init__(self):
        if self.space not in ("joint", "task"):
            raise ValueError(f"computed torque space must be 'joint' or 'task', got {self.space!r}")

    def torque(
        self, gains: Gains, params: RobotParams, observation: Observation, reference: Reference, t
    ) -> Array:
        """Inverse-dynamics torques for the commanded acceleration `a_d + Kd e' + Kp e`.

        Args:
          gains: (3,) `kp` [1/s^2], `kd` [1/s] each.
          params: the robot the model is evaluated for.
          observation: the measured state.
          reference: the target motion: `joints` for space "joint", `pose` for "task".
          t: () time [s].

        Returns:
          (3,) torques [N m].
        """
        if self.space == "joint":
            desired = reference.joints(params, t)
            value, rate = observation.theta, observation.theta_rate
            inverse = self.model.inverse_dynamics
        else:
            desired = reference.pose(params, t)
            value, rate = observation.pose, observation.pose_rate
            inverse = self.model.inverse_dynamics_task
        command = (
            desired.acceleration
            + gains.kd * (desired.rate - rate)
            + gains.kp * (desired.value - value)
        )
        return inverse(params, observation, command)
