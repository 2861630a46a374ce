"""Kinematics layer: screw-theory Jacobians of the 3RRR (eqs. 14-17): `Jx Xdot = Jq thetadot`.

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

from rrr3jax.algebra import screws
from rrr3jax.algebra.linalg import solve3
from rrr3jax.kinematics.positions import elbows, platform_joints
from rrr3jax.robots.params import Geometry


def distal_directions(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Unit vectors `n_i = (C_i - B_i) / l2_i` (3, 2) along the distal links.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    return d / geometry.distal_length[:, None]


def reciprocal_wrenches(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Planar unit wrenches `(fx, fy, mz)` along the distal links (eq. 14).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3, 3) one wrench a row: force `n_i` [-], moment about the world origin [m].
    """
    n = distal_directions(geometry, pose, theta)
    c = platform_joints(geometry, pose)
    return jax.vmap(screws.planar_unit_wrench)(n, c)


def jacobian_x(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Planar `Jx` (3, 3), columns `(x, y, phi)`: row i = `[n_i, ((C_i - p) x n_i)_z]` (eq. 17).

    The reciprocal wrenches with their moments carried from the origin to the
    platform reference point `p`, so that `Jx Xdot` is their power on the platform.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3, 3) `Jx`: columns x and y unitless, column phi [m].

    Examples:
      At canonical-1's home pose, `Jx Xdot = Jq thetadot` (eq. 17):

      >>> import jax.numpy as jnp
      >>> import numpy as np
      >>> from rrr3jax import robots
      >>> from rrr3jax.kinematics import inverse_kinematics, jacobian_q, jacobian_x
      >>> geometry = robots.load("canonical-1").params.geometry
      >>> home = jnp.array([0.75, 0.4330127, 0.0])
      >>> theta = inverse_kinematics(geometry, home).theta
      >>> np.asarray(jacobian_x(geometry, home, theta)).round(4)
      array([[ 0.9427, -0.3337,  0.2634],
             [-0.1823,  0.9832,  0.2634],
             [-0.7603, -0.6495,  0.2634]])
      >>> np.asarray(jacobian_q(geometry, home, theta)).diagonal().round(4)
      array([-0.3951, -0.3951, -0.3951])
    """
    n = distal_directions(geometry, pose, theta)
    arm = platform_joints(geometry, pose) - pose[:2]
    return jax.vmap(screws.planar_unit_wrench)(n, arm)


def jacobian_x_paper(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """The paper's `Jx` (3, 6) (eq. 17), rows `[(a_i x s_ri)^T, s_ri^T]`, `a_i = C_i - p`.

    Columns angular first, `(theta_x, theta_y, theta_z, x, y, z)`; columns
    theta_x, theta_y and z are zero for the planar robot.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    planar = jacobian_x(geometry, pose, theta)
    return screws.swap_halves(screws.planar_wrench_to_spatial(planar))


def jacobian_q_diagonal(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Diagonal (3,) [m] of `Jq` (eq. 17): `((B_i - A_i) x n_i)_z`.

    Entry i is the reciprocal product of the wrench of chain i with the unit
    twist of its actuated joint; 0 at a type I singularity of chain i.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    wrench = reciprocal_wrenches(geometry, pose, theta)
    joint_twist = jax.vmap(screws.planar_unit_twist)(geometry.base)
    return jax.vmap(screws.planar_reciprocal_product)(wrench, joint_twist)


def jacobian_q(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """`Jq` (3, 3) [m], the diagonal matrix of `jacobian_q_diagonal` (eq. 17).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    return jnp.diag(jacobian_q_diagonal(geometry, pose, theta))


def pose_rate(geometry: Geometry, pose: Array, theta: Array, theta_rate: Array) -> Array:
    """Platform twist `Xdot = Jx^-1 Jq thetadot` (eq. 20); undefined at a type II singularity.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
      theta_rate: (3,) actuated joint rates [rad/s].

    Returns:
      (3,) `(xdot [m/s], ydot [m/s], phidot [rad/s])`.
    """
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return solve3(jacobian_x(geometry, pose, theta), jq * theta_rate)


def joint_rate(geometry: Geometry, pose: Array, theta: Array, pose_velocity: Array) -> Array:
    """Actuated joint rates `thetadot = Jq^-1 Jx Xdot` (eq. 20); undefined at a type I singularity.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
      pose_velocity: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.

    Returns:
      (3,) joint rates [rad/s].

    Examples:
      `joint_rate` inverts `pose_rate` away from singularities:

      >>> import jax.numpy as jnp
      >>> from rrr3jax import robots
      >>> from rrr3jax.kinematics import inverse_kinematics, joint_rate, pose_rate
      >>> geometry = robots.load("canonical-1").params.geometry
      >>> home = jnp.array([0.75, 0.4330127, 0.0])
      >>> theta = inverse_kinematics(geometry, home).theta
      >>> thetadot = jnp.array([0.1, -0.2, 0.3])
      >>> twist = pose_rate(geometry, home, theta, thetadot)
      >>> bool(jnp.allclose(joint_rate(geometry, home, theta, twist), thetadot))
      True
    """
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return (jacobian_x(geometry, pose, theta) @ pose_velocity) / jq


def distal_rate(geometry: Geometry, pose: Array, theta: Array, pose_velocity: Array) -> Array:
    """Angular rates of the distal links for a platform twist.

    From `Cdot_i - Bdot_i = psidot_i l2_i perp(n_i)`, with `thetadot` from `joint_rate`.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
      pose_velocity: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.

    Returns:
      (3,) `psidot_i` [rad/s].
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
    """The paper's `tau_x`: the platform wrench statically equivalent to joint torques.

    `tau_x = Jx^T Jq^-1 tau`, of equal power: `tau_x . Xdot = tau . thetadot`.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
      tau: (3,) actuated joint torques [N m].

    Returns:
      (3,) `(fx [N], fy [N], mz [N m])`, the moment about the platform reference point.
    """
    jq = jacobian_q_diagonal(geometry, pose, theta)
    return jacobian_x(geometry, pose, theta).T @ (tau / jq)
