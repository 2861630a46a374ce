"""References a controller tracks: set points and task-space trajectories.

Each reference gives the desired joint motion `(theta, thetadot, thetaddot)`
and pose motion `(X, Xdot, Xddot)` at time t. Rates of trajectories come from
automatic differentiation in t, through inverse kinematics for the joints.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.kinematics.ik import inverse_kinematics
from rrr3jax.params import RobotParams
from rrr3jax.safe_math import unwrap_near


class Motion(NamedTuple):
    """Desired value, rate and acceleration, (3,) each."""

    value: Array
    rate: Array
    acceleration: Array


def _differentiate(path, t: Array) -> Motion:
    """Value, first and second derivative of `path(t) -> (3,)` at `t`."""
    rate_of = lambda s: jax.jvp(path, (s,), (jnp.ones_like(s),))  # noqa: E731
    (value, rate), (_, acceleration) = jax.jvp(rate_of, (t,), (jnp.ones_like(t),))
    return Motion(value, rate, acceleration)


class JointSetpoint(NamedTuple):
    """A constant joint-angle target (3,) [rad] (deviations for the paper model)."""

    theta: Array

    def joints(self, params: RobotParams, t: Array) -> Motion:
        zero = jnp.zeros_like(self.theta)
        return Motion(self.theta, zero, zero)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        raise ValueError(
            "a joint set point has no pose reference: give target_pose or a trajectory "
            "for task-space control"
        )


class PoseSetpoint(NamedTuple):
    """A constant pose target (3,) and the matching joint angles (3,) (for joint control)."""

    pose_target: Array
    theta: Array

    def joints(self, params: RobotParams, t: Array) -> Motion:
        zero = jnp.zeros_like(self.theta)
        return Motion(self.theta, zero, zero)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        zero = jnp.zeros_like(self.pose_target)
        return Motion(self.pose_target, zero, zero)


class CircleTrajectory(NamedTuple):
    """The platform centre on a circle at constant orientation.

    `X(t) = (cx + r cos(2 pi t / T), cy + r sin(2 pi t / T), phi)`.

    Attributes:
      center: (2,) [m]. radius: () [m]. period: () [s]. orientation: () phi [rad].
      theta_start: (3,) joint angles at t = 0, to unwrap inverse kinematics near them.
    """

    center: Array
    radius: Array
    period: Array
    orientation: Array
    theta_start: Array

    def _pose_at(self, t: Array) -> Array:
        angle = 2.0 * jnp.pi * t / self.period
        return jnp.stack(
            [
                self.center[0] + self.radius * jnp.cos(angle),
                self.center[1] + self.radius * jnp.sin(angle),
                self.orientation + 0.0 * t,
            ]
        )

    def pose(self, params: RobotParams, t: Array) -> Motion:
        return _differentiate(self._pose_at, jnp.asarray(t, self.center.dtype))

    def joints(self, params: RobotParams, t: Array) -> Motion:
        def theta_at(s):
            theta = inverse_kinematics(params.geometry, self._pose_at(s)).theta
            return unwrap_near(theta, self.theta_start)

        return _differentiate(theta_at, jnp.asarray(t, self.center.dtype))


Reference = JointSetpoint | PoseSetpoint | CircleTrajectory
