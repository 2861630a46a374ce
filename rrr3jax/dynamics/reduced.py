"""Task- and joint-space dynamics of the full model, reduced from `bodies`.

With the pose `X` as the independent coordinates, each chain's rates follow
from its closure constraint: `K_i (thetadot_i, psidot_i) + P_i Xdot = 0`, with
`K_i = [l1 perp(e(theta_i)), l2 perp(e(psi_i))]` singular exactly at a type I
singularity of chain i. Projecting the 9-coordinate equations onto the
constraint manifold gives

    M_X(X) Xddot + b_X(X, Xdot) = J^T tau,     J = dtheta/dX = Jq^-1 Jx,

and with `thetaddot = J Xddot + gamma_theta`, the joint-space form
`M_theta thetaddot + b_theta = tau`, `M_theta = J^-T M_X J^-1`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.dynamics import bodies
from rrr3jax.kinematics.ik import inverse_kinematics
from rrr3jax.kinematics.positions import platform_joints
from rrr3jax.linalg import solve3
from rrr3jax.params import Geometry, RobotParams
from rrr3jax.safe_math import safe_atan2


class TaskTerms(NamedTuple):
    """The task-space terms at one state.

    Attributes:
      mass: (3, 3) `M_X` [kg, kg m, kg m^2].
      bias: (3,) `b_X`: velocity, gravity and friction forces, on the left-hand side.
      jacobian: (3, 3) `J = dtheta/dX`, rows per joint.
      chain_rates: (3, 2) `(thetadot_i, psidot_i)`.
      rate_bias: (3, 2) `gamma_i`: chain accelerations at `Xddot = 0`.
      chain_determinant: (3,) `det K_i = l1 l2 sin(psi_i - theta_i)` [m^2].
    """

    mass: Array
    bias: Array
    jacobian: Array
    chain_rates: Array
    rate_bias: Array
    chain_determinant: Array


def _solve_chain(k: Array, det: Array, rhs: Array) -> Array:
    """Solves the per-chain 2x2 systems `k (3, 2, 2) x = rhs (3, 2, ...)`."""
    adj = jnp.stack(
        [jnp.stack([k[:, 1, 1], -k[:, 0, 1]], -1), jnp.stack([-k[:, 1, 0], k[:, 0, 0]], -1)], -2
    )
    return jnp.einsum("cij,cj...->ci...", adj, rhs) / det.reshape((3,) + (1,) * (rhs.ndim - 1))


def task_terms(
    params: RobotParams, theta: Array, psi: Array, pose: Array, pose_rate: Array
) -> TaskTerms:
    """Task-space terms at an assembled configuration `(theta, psi, X)` with twist `Xdot`."""
    q = jnp.concatenate([theta, psi, pose])
    jac = bodies.constraint_jacobian(params, q)
    k = jnp.stack([jac.theta, jac.psi], -1)  # (3, 2, 2): columns theta_i, psi_i
    det = k[:, 0, 0] * k[:, 1, 1] - k[:, 0, 1] * k[:, 1, 0]
    g = -_solve_chain(k, det, jac.pose)  # (3, 2, 3): d(theta_i, psi_i)/dX
    chain_rates = g @ pose_rate
    qdot = jnp.concatenate([chain_rates[:, 0], chain_rates[:, 1], pose_rate])
    gamma = -_solve_chain(k, det, bodies.constraint_bias(params, q, qdot))  # (3, 2)
    chains, platform = bodies.mass_blocks(params, q)
    free = bodies.applied_forces(params, q, qdot, jnp.zeros(3, q.dtype)) - bodies.velocity_forces(
        params, q, qdot
    )
    chain_free = jnp.stack([free[:3], free[3:6]], -1)  # (3, 2)
    chain_rhs = chain_free - jnp.einsum("cij,cj->ci", chains, gamma)
    mass = jnp.diag(platform) + jnp.einsum("cia,cij,cjb->ab", g, chains, g)
    bias = -(free[6:] + jnp.einsum("cia,ci->a", g, chain_rhs))
    return TaskTerms(mass, bias, g[:, 0, :], chain_rates, gamma, det)


def pose_acceleration(terms: TaskTerms, tau: Array) -> Array:
    """`Xddot = M_X^-1 (J^T tau - b_X)` (3,)."""
    return solve3(terms.mass, terms.jacobian.T @ tau - terms.bias)


def torque_for_pose_acceleration(terms: TaskTerms, pose_accel: Array) -> Array:
    """Inverse dynamics in task space: `tau = J^-T (M_X Xddot + b_X)` (3,) [N m]."""
    return solve3(terms.jacobian.T, terms.mass @ pose_accel + terms.bias)


def torque_for_joint_acceleration(terms: TaskTerms, joint_accel: Array) -> Array:
    """Inverse dynamics in joint space: `tau = M_theta thetaddot + b_theta` (3,) [N m]."""
    pose_accel = solve3(terms.jacobian, joint_accel - terms.rate_bias[:, 0])
    return torque_for_pose_acceleration(terms, pose_accel)


def joint_space_terms(terms: TaskTerms) -> tuple[Array, Array]:
    """`(M_theta (3, 3), b_theta (3,))` with `M_theta thetaddot + b_theta = tau`."""
    j_inv = jax.vmap(lambda e: solve3(terms.jacobian, e), out_axes=1)(
        jnp.eye(3, dtype=terms.mass.dtype)
    )
    mass = j_inv.T @ terms.mass @ j_inv
    bias = j_inv.T @ (terms.bias - terms.mass @ (j_inv @ terms.rate_bias[:, 0]))
    return mass, bias


class Assembled(NamedTuple):
    """A full configuration rebuilt from a pose by inverse kinematics.

    Attributes:
      q: (9,) `(theta, psi, X)`.
      qdot: (9,) their rates.
      terms: the `TaskTerms` there.
      ik_status: (3,) int32 per-chain IK status (0 where reached).
    """

    q: Array
    qdot: Array
    terms: TaskTerms
    ik_status: Array


def branch_shift(geometry: Geometry, pose: Array) -> Array:
    """Multiples of `2 pi` (3,) that put each chain's heading `A_i -> C_i` within `pi` of the
    heading `A_i -> ` base centroid.

    `inverse_kinematics` measures headings in `(-pi, pi]`, so its angles jump by
    `2 pi` where a platform joint crosses the ray pointing along `-x` from its base
    joint, inside the workspace for some chains (for canonical-1, the chain based at
    `(1.5, 0)` when its platform joint drops below the base line, 0.33 s into the free
    fall). Cutting instead along the ray pointing away from the
    base centroid, out of the way of ordinary motion, keeps the angles of the task
    model continuous; at poses whose headings are within `pi` of those directions
    (canonical-1's home) nothing changes.
    """
    to_platform = platform_joints(geometry, pose) - geometry.base
    to_center = jnp.mean(geometry.base, 0) - geometry.base
    heading = safe_atan2(to_platform[:, 1], to_platform[:, 0])
    center = safe_atan2(to_center[:, 1], to_center[:, 0])
    return 2.0 * jnp.pi * jax.lax.stop_gradient(jnp.round((center - heading) / (2.0 * jnp.pi)))


def assemble(params: RobotParams, pose: Array, pose_rate: Array) -> Assembled:
    """Joint angles and rates of every link for a pose (3,) and twist (3,), in the
    working modes of `params.geometry` (angles on the branch of `branch_shift`)."""
    ik = inverse_kinematics(params.geometry, pose)
    shift = branch_shift(params.geometry, pose)
    theta, psi = ik.theta + shift, ik.distal_angle + shift
    terms = task_terms(params, theta, psi, pose, pose_rate)
    q = jnp.concatenate([theta, psi, pose])
    qdot = jnp.concatenate([terms.chain_rates[:, 0], terms.chain_rates[:, 1], pose_rate])
    return Assembled(q, qdot, terms, ik.status)
