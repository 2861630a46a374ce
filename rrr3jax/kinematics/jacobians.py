"""Screw-theory Jacobians of the 3RRR (eqs. 14-17): `Jx Xdot = Jq thetadot`.

Row i of `Jx` is the reciprocal screw of chain i, the unit wrench along its
distal link, a force that does no work on the twists of the passive joints of
its chain (eq. 8). Its reciprocal product with the platform twist gives
`Jx Xdot`; with the unit twist of the actuated joint, `Jq` (eq. 15-16).

Two column orderings, both named:
- planar `(x, y, phi)` -> `jacobian_x` (3, 3), the project's ordering;
- the paper's angular-first `(theta_x, theta_y, theta_z, x, y, z)` ->
  `jacobian_x_paper` (3, 6). Its columns theta_x, theta_y and z are zero for the
  planar robot, so its pseudo-inverse equals the planar inverse padded with
  zero rows: the reading of `Jx^-1` in eqs. (19)-(34) used by `rrr3jax.dynamics.paper`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax import screws
from rrr3jax.kinematics.positions import elbows, platform_joints
from rrr3jax.linalg import solve3
from rrr3jax.params import Geometry


def distal_directions(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Unit vectors `n_i = (C_i - B_i) / l2_i` (3, 2) along the distal links."""
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    return d / geometry.distal_length[:, None]


def reciprocal_wrenches(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Planar unit wrenches `(fx, fy, mz)` (3, 3) along the distal links, moments
    about the world origin (eq. 14)."""
    n = distal_directions(geometry, pose, theta)
    c = platform_joints(geometry, pose)
    return jax.vmap(screws.planar_unit_wrench)(n, c)


def jacobian_x(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Planar `Jx` (3, 3), columns `(x, y, phi)`: row i = `[n_i, ((C_i - p) x n_i)_z]` (eq. 17).

    The reciprocal wrenches with their moments carried from the origin to the
    platform reference point `p`, so that `Jx Xdot` is their power on the platform.
    """
    n = distal_directions(geometry, pose, theta)
    arm = platform_joints(geometry, pose) - pose[:2]
    return jax.vmap(screws.planar_unit_wrench)(n, arm)


def jacobian_x_paper(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """The paper's `Jx` (3, 6), rows `[(a_i x s_ri)^T, s_ri^T]`, columns angular first
    `(theta_x, theta_y, theta_z, x, y, z)` (eq. 17); `a_i = C_i - p`."""
    planar = jacobian_x(geometry, pose, theta)
    return screws.swap_halves(screws.planar_wrench_to_spatial(planar))


def jacobian_q_diagonal(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Diagonal (3,) of `Jq`: reciprocal product of wrench i with the unit twist of
    actuated joint i, `((B_i - A_i) x n_i)_z` [m] (eq. 17)."""
    wrench = reciprocal_wrenches(geometry, pose, theta)
    joint_twist = jax.vmap(screws.planar_unit_twist)(geometry.base)
    return jax.vmap(screws.planar_reciprocal_product)(wrench, joint_twist)


def jacobian_q(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """`Jq` (3, 3) diagonal matrix (eq. 17)."""
    return jnp.diag(jacobian_q_diagonal(geometry, pose, theta))


def pose_rate(geometry: Geometry, pose: Array, theta: Array, theta_rate: Array) -> Array:
    """`Xdot = Jx^-1 Jq thetadot` (3,) (eq. 20); undefined at a type II singularity."""
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return solve3(jacobian_x(geometry, pose, theta), jq * theta_rate)


def joint_rate(geometry: Geometry, pose: Array, theta: Array, pose_velocity: Array) -> Array:
    """`thetadot = Jq^-1 Jx Xdot` (3,) (eq. 20); undefined at a type I singularity."""
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return (jacobian_x(geometry, pose, theta) @ pose_velocity) / jq


def distal_rate(geometry: Geometry, pose: Array, theta: Array, pose_velocity: Array) -> Array:
    """Angular rates (3,) of the distal links [rad/s] for a platform twist `Xdot` (3,).

    From `Cdot_i - Bdot_i = psidot_i l2_i perp(n_i)`, with `thetadot` from `joint_rate`.
    """
    n = distal_directions(geometry, pose, theta)
    theta_rate = joint_rate(geometry, pose, theta, pose_velocity)
    arm = platform_joints(geometry, pose) - pose[:2]
    c_rate = pose_velocity[:2] + pose_velocity[2] * jnp.stack([-arm[:, 1], arm[:, 0]], -1)
    b_arm = elbows(geometry, theta) - geometry.base
    b_rate = theta_rate[:, None] * jnp.stack([-b_arm[:, 1], b_arm[:, 0]], -1)
    perp_n = jnp.stack([-n[:, 1], n[:, 0]], -1)
    return jnp.sum((c_rate - b_rate) * perp_n, -1) / geometry.distal_length


def platform_wrench(geometry: Geometry, pose: Array, theta: Array, tau: Array) -> Array:
    """Platform wrench `(fx, fy, mz)` (3,) statically equivalent to joint torques `tau` (3,):
    `tau_x = Jx^T Jq^-1 tau` (equal power, `tau_x . Xdot = tau . thetadot`)."""
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return jacobian_x(geometry, pose, theta).T @ (tau / jq)
