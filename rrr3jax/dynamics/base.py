"""Dynamics layer: `Model`, the base class every dynamics model derives from.

A model is a frozen dataclass registered as a pytree that subclasses `Model`: its
structure (reading, formulation, thresholds) is static, any array it holds is a leaf.
Each method takes the robot's `RobotParams` and one robot's state; batch with
`jax.vmap`. A new model implements the abstract methods; `Model`'s defaults give
`controlled_rates`, `project` and `settle` for a model in minimal coordinates whose
observation shares nothing with its rates.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import NamedTuple

from jax import Array

from rrr3jax.algebra.phase import Phase
from rrr3jax.robots.params import RobotParams

OK = 0
TYPE_I_SINGULAR = 1  # a chain reached a stretched/folded configuration
TYPE_II_SINGULAR = 2  # the platform reached a parallel singularity
NOT_ASSEMBLED = 3  # no configuration closes the chains (IK failed)
NON_FINITE = 4  # the state became NaN or infinite
CONSTRAINT_SINGULAR = 5  # the loop-closure constraints lost rank

STATUS_NAMES = {
    OK: "ok",
    TYPE_I_SINGULAR: "type I singularity",
    TYPE_II_SINGULAR: "type II singularity",
    NOT_ASSEMBLED: "not assembled",
    NON_FINITE: "non-finite state",
    CONSTRAINT_SINGULAR: "constraint singular",
}


class Observation(NamedTuple):
    """What sensors and controllers see of one robot.

    Attributes:
      theta: (3,) actuated angles [rad] (absolute, for every model).
      theta_rate: (3,) actuated joint rates [rad/s].
      pose: (3,) platform pose (x [m], y [m], phi [rad]) (absolute, for every model).
      pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.
    """

    theta: Array
    theta_rate: Array
    pose: Array
    pose_rate: Array


class Diagnostics(NamedTuple):
    """Per-step health of a state.

    Attributes:
      type_i_margin: () smallest per-chain type I margin in [0, 1] (0 at a type I
        singularity; see `rrr3jax.kinematics.type_i_margins`).
      type_ii_margin: () type II margin in [0, 1] (0 at a type II singularity).
      working_modes: (3,) elbow signs (+1 or -1) of the current configuration.
      assembly_sign: () `sign(det Jx)`, which flips when the platform changes
        assembly mode through a type II singularity.
      closure: () largest loop-closure error [m].
      status: () int32 code (`OK`, `TYPE_I_SINGULAR`, ...).
    """

    type_i_margin: Array
    type_ii_margin: Array
    working_modes: Array
    assembly_sign: Array
    closure: Array
    status: Array


class Model(abc.ABC):
    """A dynamics model of the 3RRR: what a rollout, a controller and an estimator call.

    The state is a `Phase` in the model's own coordinates (the pose for
    `TaskModel`, `(theta, psi, X)` for `ConstrainedModel`, joint deviations for
    `PaperModel`); `observe` turns it into absolute joint and platform coordinates, the
    same quantities for every model.
    """

    def for_params(self, params: RobotParams) -> Model:
        """This model specialized to one robot, `params`: what depends on the robot alone
        is computed here, once, and not again at every step. A rollout calls it before
        its loop and then passes the same `params`. The default is the model itself.
        """
        return self

    @abc.abstractmethod
    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        """The model's state at a platform pose moving at a twist.

        Args:
          params: the robot.
          pose: (3,) platform pose (x [m], y [m], phi [rad]).
          pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.

        Returns:
          A `Phase` in the model's coordinates.
        """

    @abc.abstractmethod
    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        """Rates of the state under actuator torques.

        Args:
          params: the robot.
          state: a `Phase` in the model's coordinates.
          tau: (3,) actuator torques [N m].

        Returns:
          `Phase(position rate, velocity rate)`, with the structure of `state`.
        """

    @abc.abstractmethod
    def observe(self, params: RobotParams, state: Phase) -> Observation:
        """The `Observation` (joint and platform coordinates) of a state."""

    def controlled_rates(
        self, params: RobotParams, state: Phase, torque: Callable[[Observation], Array]
    ) -> tuple[Phase, Observation, Array]:
        """Rates, observation and torques of a state under a controller, in one evaluation.

        `(vector_field(tau), observe(state), tau)` with `tau = torque(observe(state))`,
        computing once what the observation and the rates share: XLA does not merge
        two evaluations once its loop passes have run.

        Args:
          params: the robot.
          state: a `Phase` in the model's coordinates.
          torque: `torque(observation) -> (3,)` actuator torques [N m].

        The default evaluates `observe`, then `vector_field`, for a model whose
        observation shares nothing with its rates.
        """
        observation = self.observe(params, state)
        tau = torque(observation)
        return self.vector_field(params, state, tau), observation, tau

    @abc.abstractmethod
    def energy(self, params: RobotParams, state: Phase) -> Array:
        """Kinetic plus potential energy () [J] of a state (zero potential at y = 0)."""

    def project(self, params: RobotParams, state: Phase) -> Phase:
        """The state with its constraint drift removed (the default, for minimal
        coordinates: the state itself)."""
        return state

    @abc.abstractmethod
    def status(self, params: RobotParams, state: Phase) -> Array:
        """() int32 status code of a state (`OK`, `TYPE_I_SINGULAR`, ...)."""

    def settle(self, params: RobotParams, state: Phase) -> tuple[Phase, Array]:
        """`(project(state), status of it)` after a step, in one evaluation.

        Computed together where they share work: XLA does not merge them once its
        loop passes have run. The default calls the two.
        """
        state = self.project(params, state)
        return state, self.status(params, state)

    @abc.abstractmethod
    def diagnostics(
        self, params: RobotParams, state: Phase, status: Array | None = None
    ) -> Diagnostics:
        """Singularity margins, modes, closure and status of a state, as `Diagnostics`.

        Args:
          params: the robot.
          state: a `Phase` in the model's coordinates.
          status: () int32, the state's `status` where the caller has it (a rollout
            carries it); None computes it.
        """

    @abc.abstractmethod
    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        """The paper's `tau_x`: the platform wrench of joint torques.

        Args:
          params: the robot.
          observation: the state, as `observe` gives it.
          tau: (3,) actuator torques [N m].

        Returns:
          (3,) `(fx [N], fy [N], mz [N m])`.
        """

    @abc.abstractmethod
    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        """Joint-space inverse dynamics: the torques that produce a joint acceleration.

        Args:
          params: the robot.
          observation: the state, as `observe` gives it.
          joint_acceleration: (3,) `thetaddot` [rad/s^2].

        Returns:
          (3,) actuator torques [N m].
        """

    @abc.abstractmethod
    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        """Task-space inverse dynamics: the torques that produce a platform acceleration.

        Args:
          params: the robot.
          observation: the state, as `observe` gives it.
          pose_acceleration: (3,) `Xddot` `(xddot [m/s^2], yddot [m/s^2], phiddot [rad/s^2])`.

        Returns:
          (3,) actuator torques [N m].
        """
