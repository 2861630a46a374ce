"""Kinematics layer: positions of every joint of the 3RRR and the passive joint angles (Appendix
A, B)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.safe_math import safe_atan2
from rrr3jax.robots.params import Geometry


class JointPositions(NamedTuple):
    """World positions of the joints of the three chains [m].

    Attributes:
      base: (3, 2) actuated joints `A_i`.
      elbow: (3, 2) passive joints `B_i` between proximal and distal links.
      platform: (3, 2) passive joints `C_i` on the platform.
    """

    base: Array
    elbow: Array
    platform: Array


def rotation(angle: Array) -> Array:
    """Planar rotation matrix (2, 2) of `angle` [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.array([[c, -s], [s, c]])


def direction(angle: Array) -> Array:
    """Unit vectors `(cos a, sin a)` (..., 2) of angles `a` (...) [rad]."""
    return jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)


def platform_joints(geometry: Geometry, pose: Array) -> Array:
    """Platform joints `C_i = p + R(phi) c_i` in the world frame.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).

    Returns:
      (3, 2) positions of `C_1..3` [m].
    """
    return pose[:2] + geometry.platform @ rotation(pose[2]).T


def elbows(geometry: Geometry, theta: Array) -> Array:
    """Elbows `B_i = A_i + l1_i (cos theta_i, sin theta_i)` in the world frame.

    Args:
      geometry: the mechanism.
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3, 2) positions of `B_1..3` [m].
    """
    return geometry.base + geometry.proximal_length[:, None] * direction(theta)


def joint_positions(geometry: Geometry, pose: Array, theta: Array) -> JointPositions:
    """All joint positions of an assembled configuration.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      The `JointPositions` `A_i`, `B_i`, `C_i`, (3, 2) each [m].
    """
    return JointPositions(geometry.base, elbows(geometry, theta), platform_joints(geometry, pose))


def distal_angles(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Absolute angles of the distal links `B_i -> C_i` from the x axis (eq. B.1).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3,) the paper's `psi_i` [rad], in `(-pi, pi]`.
    """
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    return safe_atan2(d[:, 1], d[:, 0])


class PassiveAngles(NamedTuple):
    """Relative angles of the passive joints [rad].

    Attributes:
      elbow: (3,) angle at `B_i` from the proximal to the distal link, `psi_i - theta_i`.
      platform: (3,) angle at `C_i` from the distal link to the platform, `phi - psi_i`.
    """

    elbow: Array
    platform: Array


def passive_angles(geometry: Geometry, pose: Array, theta: Array) -> PassiveAngles:
    """Relative angles of the passive joints (Appendix B).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      The `PassiveAngles` at `B_i` and `C_i`, (3,) each [rad].
    """
    psi = distal_angles(geometry, pose, theta)
    return PassiveAngles(elbow=psi - theta, platform=pose[2] - psi)


def closure_error(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Loop-closure error of each chain, `|C_i - B_i| - l2_i` (3,) [m], 0 where it closes.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    return jnp.sqrt(jnp.sum(d * d, axis=-1)) - geometry.distal_length
