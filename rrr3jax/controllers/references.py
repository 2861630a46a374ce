"""Controllers layer: references a controller tracks: set points and task-space trajectories.

Each reference gives the desired joint motion `(theta, thetadot, thetaddot)`
and pose motion `(X, Xdot, Xddot)` at time t. Rates of trajectories come from
automatic differentiation in t, through inverse kinematics for the joints.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.safe_math import unwrap_near
from rrr3jax.kinematics.ik import inverse_kinematics
from rrr3jax.robots.params import RobotParams


class Motion(NamedTuple):
    """Desired value, rate and acceleration, (3,) each.

    Attributes:
      value: (3,) joint angles [rad] or pose (x [m], y [m], phi [rad]).
      rate: (3,) its time derivative [rad/s] or [m/s, m/s, rad/s].
      acceleration: (3,) its second derivative [rad/s^2] or [m/s^2, m/s^2, rad/s^2].
    """

    value: Array
    rate: Array
    acceleration: Array


def path_motion(path, t: Array) -> Motion:
    """Value, first and second derivative of `path(t) -> (3,)` at time `t` () [s]."""
    rate_of = lambda s: jax.jvp(path, (s,), (jnp.ones_like(s),))  # noqa: E731
    (value, rate), (_, acceleration) = jax.jvp(rate_of, (t,), (jnp.ones_like(t),))
    return Motion(value, rate, acceleration)


def joint_motion(params: RobotParams, pose_at, theta_start: Array, t: Array) -> Motion:
    """Joint motion at time `t` () [s] along the pose path `pose_at(t) -> (3,)`, by
    inverse kinematics for `params`, the angles unwrapped near `theta_start` (3,) [rad]."""

    def theta_at(s):
        return unwrap_near(inverse_kinematics(params.geometry, pose_at(s)).theta, theta_start)

    return path_motion(theta_at, t)


def _at_rest(value: Array) -> Motion:
    zero = jnp.zeros_like(value)
    return Motion(value, zero, zero)


def _no_pose() -> Motion:
    raise ValueError(
        "a joint set point has no pose reference: give target_pose or a trajectory "
        "for task-space control"
    )


class JointSetpoint(NamedTuple):
    """A constant joint-angle target.

    Attributes:
      theta: (3,) target joint angles [rad] (absolute, for every model).
    """

    theta: Array

    def joints(self, params: RobotParams, t: Array) -> Motion:
        """The target at rest: `Motion(theta, 0, 0)` (`params` and `t` unused)."""
        return _at_rest(self.theta)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        """Raises `ValueError`: a joint set point has no pose (task-space control needs one)."""
        return _no_pose()


class JointStep(NamedTuple):
    """A step of the joint angles from where the robot starts (the paper's experiment).

    Attributes:
      step: (3,) the step [rad].
      theta: (3,) the target, the initial joint angles plus `step` [rad] (see
        `Simulation.from_config`; `refresh_reference` recomputes it when the initial
        pose or the geometry changes).
    """

    step: Array
    theta: Array

    def joints(self, params: RobotParams, t: Array) -> Motion:
        """The target at rest: `Motion(theta, 0, 0)` (`params` and `t` unused)."""
        return _at_rest(self.theta)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        """Raises `ValueError`: a joint step has no pose (task-space control needs one)."""
        return _no_pose()


class PoseSetpoint(NamedTuple):
    """A constant pose target and the matching joint angles (for joint-space control).

    Attributes:
      pose_target: (3,) target pose (x [m], y [m], phi [rad]).
      theta: (3,) the model's joint angles at that pose [rad] (see
        `Simulation.from_config`).
    """

    pose_target: Array
    theta: Array

    def joints(self, params: RobotParams, t: Array) -> Motion:
        """The joint angles at rest: `Motion(theta, 0, 0)` (`params` and `t` unused)."""
        return _at_rest(self.theta)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        """The pose at rest: `Motion(pose_target, 0, 0)` (`params` and `t` unused)."""
        return _at_rest(self.pose_target)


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
        """Pose, twist and acceleration on the circle at time `t` () [s] (`params` unused)."""
        return path_motion(self._pose_at, jnp.asarray(t, self.center.dtype))

    def joints(self, params: RobotParams, t: Array) -> Motion:
        """Joint motion at time `t` () [s], by inverse kinematics of the circle for `params`
        (`joint_motion`)."""
        return joint_motion(
            params, self._pose_at, self.theta_start, jnp.asarray(t, self.center.dtype)
        )


Reference = JointSetpoint | JointStep | PoseSetpoint | CircleTrajectory
