"""Dynamics layer: the fast full-model formulation: the pose `X` as the only coordinates.

`M_X(X) Xddot + b_X(X, Xdot) = J^T tau` (see `reduced`), each evaluation
rebuilding the chains by inverse kinematics in the configured working modes.
Exact for regular motion; it cannot pass a type I singularity (the chain's
rates blow up and its working mode would have to change), so it reports the
distance to one and its `status` turns `TYPE_I_SINGULAR` below `type_i_threshold`
(and `NOT_ASSEMBLED` where inverse kinematics fails).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.phase import Phase
from rrr3jax.dynamics import bodies, reduced
from rrr3jax.dynamics.base import (
    NOT_ASSEMBLED,
    OK,
    TYPE_I_SINGULAR,
    Diagnostics,
    Model,
    Observation,
)
from rrr3jax.dynamics.health import configuration_diagnostics
from rrr3jax.kinematics.jacobians import platform_wrench
from rrr3jax.robots.params import RobotParams


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TaskModel(Model):
    """Full closed-chain dynamics in task-space coordinates `Phase(X, Xdot)`.

    Attributes:
      type_i_threshold: type I margin `min |sin(psi_i - theta_i)|` below which the
        state is reported `TYPE_I_SINGULAR` (static). Near a type I singularity the
        pose is a poor coordinate (the chain rates grow as 1/margin and a fixed-step
        integrator's error much faster): on canonical-1's free fall with RK4 at
        dt = 1e-4 s the energy error reaches 4e-9 J at margin 0.1, 6e-8 J at 0.05 and
        5e-4 J at 0.005, and a step of dt = 1e-3 s jumps from 0.02 past the
        singularity (`NOT_ASSEMBLED`). Hence 0.1 (an elbow 5.7 degrees from stretched
        or folded); use `ConstrainedModel` to go closer or through.
    """

    type_i_threshold: float = dataclasses.field(default=0.1, metadata=dict(static=True))

    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        """`Phase(pose (3,), twist (3,))` as given: the pose is the coordinate."""
        return Phase(jnp.asarray(pose), jnp.asarray(pose_rate))

    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        """`Phase(Xdot, Xddot)` with `Xddot = M_X^-1 (J^T tau - b_X)`, `tau` (3,) [N m]."""
        return self.controlled_rates(params, state, lambda _: tau)[0]

    def observe(self, params: RobotParams, state: Phase) -> Observation:
        """Joint angles and rates by inverse kinematics in the configured working modes."""
        a = reduced.assemble(params, state.position, state.velocity)
        return Observation(a.q[:3], a.qdot[:3], state.position, state.velocity)

    def controlled_rates(
        self, params: RobotParams, state: Phase, torque: Callable[[Observation], Array]
    ) -> tuple[Phase, Observation, Array]:
        """Rates, observation and torques under `torque` from one inverse kinematics."""
        pose, pose_rate = state
        chains = reduced.chain_pose(params.geometry, pose)
        terms = reduced.task_terms_at(params, chains.frames, pose_rate)
        theta, _ = reduced.chain_angles(params.geometry, chains)
        observation = Observation(theta, terms.chain_rates[:, 0], pose, pose_rate)
        tau = torque(observation)
        return Phase(pose_rate, reduced.pose_acceleration(terms, tau)), observation, tau

    def energy(self, params: RobotParams, state: Phase) -> Array:
        """Kinetic plus potential energy () [J] of the assembled chains and platform."""
        a = reduced.assemble(params, state.position, state.velocity)
        return bodies.kinetic_energy(params, a.q, a.qdot) + bodies.potential_energy(params, a.q)

    def status(self, params: RobotParams, state: Phase) -> Array:
        """() int32 status: `NOT_ASSEMBLED`, `TYPE_I_SINGULAR` or `OK`.

        `NOT_ASSEMBLED` where a chain cannot reach its platform joint,
        `TYPE_I_SINGULAR` where a type I margin is below `type_i_threshold`.
        """
        chains = reduced.chain_pose(params.geometry, state.position)
        margin = jnp.min(reduced.type_i_margin(chains.frames))
        status = jnp.where(margin < self.type_i_threshold, TYPE_I_SINGULAR, OK)
        return jnp.where(jnp.any(chains.ik_status != 0), NOT_ASSEMBLED, status).astype(jnp.int32)

    def diagnostics(
        self, params: RobotParams, state: Phase, status: Array | None = None
    ) -> Diagnostics:
        """`Diagnostics` of the configuration inverse kinematics assembles at the pose."""
        a = reduced.assemble(params, state.position, state.velocity)
        status = self.status(params, state) if status is None else status
        return configuration_diagnostics(params, a.q, status)

    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        """`tau_x = Jx^T Jq^-1 tau` (3,) at the observed configuration."""
        return platform_wrench(params.geometry, observation.pose, observation.theta, tau)

    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        """`tau = M_theta thetaddot + b_theta` (3,) [N m] (see `Model.inverse_dynamics`)."""
        terms = reduced.assemble(params, observation.pose, observation.pose_rate).terms
        return reduced.torque_for_joint_acceleration(terms, joint_acceleration)

    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        """`tau = J^-T (M_X Xddot + b_X)` (3,) [N m] (see `Model.inverse_dynamics_task`)."""
        terms = reduced.assemble(params, observation.pose, observation.pose_rate).terms
        return reduced.torque_for_pose_acceleration(terms, pose_acceleration)
