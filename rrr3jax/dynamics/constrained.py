"""The robust full-model formulation: redundant coordinates and Lagrange multipliers.

State `Phase(q, qdot)` with `q = (theta (3), psi (3), X (3))`. At each instant

    [ M    Phi_q^T ] [ qddot   ]   [ Q - h                         ]
    [ Phi_q   0    ] [ -lambda ] = [ -(dPhi_q/dt) qdot - baumgarte ]

solved through the 6x6 Schur complement `Phi_q M^-1 Phi_q^T` (block-diagonal
`M^-1` in closed form, an unrolled Cholesky). `Phi_q` keeps full rank through
type I singularities of a chain and through type II singularities of the
platform, so the mechanism moves through both as the physical one does, the
working modes and assembly mode changing on the way. Drift is removed after
every step by projecting positions onto `Phi = 0` (Gauss-Newton) and rates
onto `Phi_q qdot = 0` in the metric of `M` (kinetic energy is changed least).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.dynamics import bodies, reduced
from rrr3jax.dynamics.base import CONSTRAINT_SINGULAR, OK, Diagnostics, Observation
from rrr3jax.dynamics.health import configuration_diagnostics
from rrr3jax.kinematics.positions import distal_angles
from rrr3jax.linalg import cholesky_min_pivot, cholesky_solve
from rrr3jax.kinematics.jacobians import platform_wrench
from rrr3jax.params import RobotParams
from rrr3jax.phase import Phase


def _inverse_mass(params: RobotParams, q: Array) -> Array:
    """`M^-1` (9, 9) from the 2x2 chain blocks and the platform diagonal."""
    chains, platform = bodies.mass_blocks(params, q)
    det = chains[:, 0, 0] * chains[:, 1, 1] - chains[:, 0, 1] * chains[:, 1, 0]
    idx = jnp.arange(3)
    inv = jnp.zeros((9, 9), q.dtype)
    inv = inv.at[idx, idx].set(chains[:, 1, 1] / det)
    inv = inv.at[idx + 3, idx + 3].set(chains[:, 0, 0] / det)
    inv = inv.at[idx, idx + 3].set(-chains[:, 0, 1] / det)
    inv = inv.at[idx + 3, idx].set(-chains[:, 1, 0] / det)
    return inv.at[6 + idx, 6 + idx].set(1.0 / platform)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ConstrainedModel:
    """Full closed-chain dynamics in redundant coordinates with loop-closure constraints.

    Attributes:
      baumgarte: `(alpha, beta)` stabilization gains [1/s] (static); 0 leaves drift to
        the projection after each step.
      projection_iterations: Gauss-Newton iterations of the position projection (static).
      pivot_threshold: smallest Cholesky pivot of `Phi_q M^-1 Phi_q^T` below which the
        state is reported `CONSTRAINT_SINGULAR` (static).
    """

    baumgarte: tuple[float, float] = dataclasses.field(
        default=(0.0, 0.0), metadata=dict(static=True)
    )
    projection_iterations: int = dataclasses.field(default=2, metadata=dict(static=True))
    pivot_threshold: float = dataclasses.field(default=1e-9, metadata=dict(static=True))

    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        a = reduced.assemble(params, jnp.asarray(pose), jnp.asarray(pose_rate))
        return Phase(a.q, a.qdot)

    def _accelerations(self, params, q, qdot, tau):
        phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
        m_inv = _inverse_mass(params, q)
        free = m_inv @ (
            bodies.applied_forces(params, q, qdot, tau) - bodies.velocity_forces(params, q, qdot)
        )
        alpha, beta = self.baumgarte
        rhs = -bodies.constraint_bias(params, q, qdot).reshape(6) - phi_q @ free
        if alpha or beta:
            rhs = (
                rhs
                - 2.0 * alpha * (phi_q @ qdot)
                - beta**2 * bodies.constraints(params, q).reshape(6)
            )
        weighted = m_inv @ phi_q.T  # (9, 6)
        multipliers = cholesky_solve(phi_q @ weighted, rhs)
        return free + weighted @ multipliers

    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        return Phase(
            state.velocity, self._accelerations(params, state.position, state.velocity, tau)
        )

    def observe(self, params: RobotParams, state: Phase) -> Observation:
        q, qdot = state
        return Observation(q[:3], qdot[:3], q[6:], qdot[6:])

    def energy(self, params: RobotParams, state: Phase) -> Array:
        q, qdot = state
        return bodies.kinetic_energy(params, q, qdot) + bodies.potential_energy(params, q)

    def project(self, params: RobotParams, state: Phase) -> Phase:
        q, qdot = state

        def newton(_, q):
            phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
            step = cholesky_solve(phi_q @ phi_q.T, bodies.constraints(params, q).reshape(6))
            return q - phi_q.T @ step

        q = jax.lax.fori_loop(0, self.projection_iterations, newton, q)
        phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
        weighted = _inverse_mass(params, q) @ phi_q.T
        qdot = qdot - weighted @ cholesky_solve(phi_q @ weighted, phi_q @ qdot)
        return Phase(q, qdot)

    def status(self, params: RobotParams, state: Phase) -> Array:
        q = state.position
        phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
        pivot = cholesky_min_pivot(phi_q @ _inverse_mass(params, q) @ phi_q.T)
        return jnp.where(pivot > self.pivot_threshold, OK, CONSTRAINT_SINGULAR).astype(jnp.int32)

    def diagnostics(self, params: RobotParams, state: Phase) -> Diagnostics:
        return configuration_diagnostics(params, state.position, self.status(params, state))

    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        return platform_wrench(params.geometry, observation.pose, observation.theta, tau)

    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        return reduced.torque_for_joint_acceleration(
            self._terms(params, observation), joint_acceleration
        )

    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        return reduced.torque_for_pose_acceleration(
            self._terms(params, observation), pose_acceleration
        )

    def _terms(self, params: RobotParams, observation: Observation) -> reduced.TaskTerms:
        psi = distal_angles(params.geometry, observation.pose, observation.theta)
        return reduced.task_terms(
            params, observation.theta, psi, observation.pose, observation.pose_rate
        )
