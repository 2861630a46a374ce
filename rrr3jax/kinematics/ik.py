"""Inverse kinematics of the 3RRR in closed form, for all 8 working modes."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.kinematics.positions import direction, platform_joints
from rrr3jax.params import Geometry
from rrr3jax.safe_math import safe_atan2, safe_norm, safe_sqrt

REACHED = 0
TOO_FAR = 1  # |C_i - A_i| > l1_i + l2_i
TOO_CLOSE = 2  # |C_i - A_i| < |l1_i - l2_i|


class IKResult(NamedTuple):
    """Inverse kinematics of one pose.

    Attributes:
      theta: (3,) actuated angles [rad], in (-2 pi, 2 pi); where a chain is out of
        reach, the angle of the nearest stretched or folded configuration.
      distal_angle: (3,) absolute angles of the distal links [rad].
      status: (3,) int32 per chain: `REACHED` (0), `TOO_FAR` (1), `TOO_CLOSE` (2).
      reach_margin: (3,) `1 - |cos gamma_i|` >= 0 where reached, the distance of the
        elbow angle to the stretched/folded configuration (0 at a type I singularity).
    """

    theta: Array
    distal_angle: Array
    status: Array
    reach_margin: Array


def inverse_kinematics(geometry: Geometry, pose: Array) -> IKResult:
    """Actuated angles for a platform pose (3,) `(x, y, phi)` in the working modes of
    `geometry.working_modes` (+1 where `cross(C_i - A_i, B_i - A_i) > 0`)."""
    to_platform = platform_joints(geometry, pose) - geometry.base
    reach = safe_norm(to_platform)
    l1, l2 = geometry.proximal_length, geometry.distal_length
    heading = safe_atan2(to_platform[:, 1], to_platform[:, 0])
    cos_gamma = (l1**2 + reach**2 - l2**2) / (2.0 * l1 * jnp.maximum(reach, 1e-300))
    cos_clipped = jnp.clip(cos_gamma, -1.0, 1.0)
    sin_gamma = safe_sqrt(1.0 - cos_gamma**2)
    gamma = jnp.arctan2(sin_gamma, cos_clipped)
    theta = heading + geometry.working_modes * gamma
    elbow = geometry.base + l1[:, None] * direction(theta)
    to_distal = platform_joints(geometry, pose) - elbow
    distal_angle = safe_atan2(to_distal[:, 1], to_distal[:, 0])
    status = jnp.where(
        reach > l1 + l2, TOO_FAR, jnp.where(reach < jnp.abs(l1 - l2), TOO_CLOSE, REACHED)
    ).astype(jnp.int32)
    return IKResult(theta, distal_angle, status, 1.0 - jnp.abs(cos_gamma))


def working_modes_of(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Elbow signs (3,) of an assembled configuration: `sign(cross(C_i - A_i, B_i - A_i))`."""
    to_platform = platform_joints(geometry, pose) - geometry.base
    to_elbow = geometry.proximal_length[:, None] * direction(theta)
    cross = to_platform[:, 0] * to_elbow[:, 1] - to_platform[:, 1] * to_elbow[:, 0]
    return jnp.where(cross >= 0.0, 1.0, -1.0)
