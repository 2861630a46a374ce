"""The signature shared by every dynamics model.

A model is a frozen dataclass registered as a pytree: its structure (reading,
formulation, thresholds) is static, any array it holds is a leaf. Each method
takes the robot's `RobotParams` and one robot's state; batch with `jax.vmap`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple, Protocol

from jax import Array

from rrr3jax.params import RobotParams
from rrr3jax.phase import Phase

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
      theta: (3,) actuated angles [rad] (absolute; deviations for the paper model).
      theta_rate: (3,) [rad/s].
      pose: (3,) `(x, y, phi)` [m, m, rad] (deviations for the paper model).
      pose_rate: (3,) `(xdot, ydot, phidot)`.
    """

    theta: Array
    theta_rate: Array
    pose: Array
    pose_rate: Array


class Diagnostics(NamedTuple):
    """Per-step health of a state.

    Attributes:
      type_i_margin: () smallest per-chain type I margin (0 at a type I singularity).
      type_ii_margin: () type II margin (0 at a type II singularity).
      working_modes: (3,) elbow signs of the current configuration.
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


class Model(Protocol):
    """A dynamics model of the 3RRR.

    Attributes:
      stage_loop: whether a multi-stage integrator evaluates the rate in a loop over its
        stages (static; see `rrr3jax.integrators.chained_stages`).
    """

    stage_loop: bool

    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        """The model's state for a platform pose (3,) and twist (3,)."""

    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        """`(position rate, velocity rate)` under actuator torques `tau` (3,) [N m]."""

    def observe(self, params: RobotParams, state: Phase) -> Observation:
        """Joint and platform coordinates of a state."""

    def controlled_rates(
        self, params: RobotParams, state: Phase, torque: Callable[[Observation], Array]
    ) -> tuple[Phase, Observation, Array]:
        """`(vector_field(tau), observation, tau)` with `tau = torque(observe(state))`, the
        observation and the rates from one evaluation of what they share (XLA does not
        merge two once its loop passes have run)."""

    def energy(self, params: RobotParams, state: Phase) -> Array:
        """Kinetic plus potential energy () [J] (zero potential at y = 0)."""

    def project(self, params: RobotParams, state: Phase) -> Phase:
        """Drift control after a step (identity where the coordinates are minimal)."""

    def status(self, params: RobotParams, state: Phase) -> Array:
        """() int32 status code of a state (`OK`, `TYPE_I_SINGULAR`, ...)."""

    def settle(self, params: RobotParams, state: Phase) -> tuple[Phase, Array]:
        """`(project(state), status of it)` after a step, computed together where they
        share work (XLA does not merge them once its loop passes have run)."""

    def diagnostics(
        self, params: RobotParams, state: Phase, status: Array | None = None
    ) -> Diagnostics:
        """Singularity margins, modes, closure and status of a state; `status` () int32 is
        the state's `status` where the caller has it (a rollout carries it), else computed."""

    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        """The paper's `tau_x` (3,): the platform wrench `(fx, fy, mz)` of torques `tau`."""

    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        """Torques (3,) producing `thetaddot` (3,) from an observed state."""

    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        """Torques (3,) producing `Xddot` (3,) from an observed state."""


def controlled_rates_apart(
    model: Model, params: RobotParams, state: Phase, torque: Callable[[Observation], Array]
) -> tuple[Phase, Observation, Array]:
    """`Model.controlled_rates` of a model whose observation shares nothing with its rates."""
    observation = model.observe(params, state)
    tau = torque(observation)
    return model.vector_field(params, state, tau), observation, tau
