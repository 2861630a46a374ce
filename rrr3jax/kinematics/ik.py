"""Kinematics layer: inverse kinematics of the 3RRR in closed form, for all 8 working modes.

Each chain is a triangle `A_i B_i C_i` with two known sides (`l1_i`, `l2_i`) and
the third, `|C_i - A_i|`, given by the pose: the elbow angle follows from the law
of cosines, and the working mode of the chain picks the sign of the elbow.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.safe_math import safe_atan2, safe_norm, safe_sqrt
from rrr3jax.kinematics.positions import direction, platform_joints
from rrr3jax.robots.params import Geometry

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
    """Actuated angles for a platform pose, in the working modes of `geometry`.

    Args:
      geometry: the mechanism; `geometry.working_modes` (3,) picks each elbow, +1
        where `cross(C_i - A_i, B_i - A_i) > 0`.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).

    Returns:
      The `IKResult`: angles (3,) [rad], distal angles (3,) [rad], per-chain status
      and reach margins. A chain out of reach gets the angle of its nearest
      stretched or folded configuration and a nonzero status.

    Examples:
      canonical-1 at its home pose, the platform centroid at the base centroid:

      >>> import jax.numpy as jnp
      >>> import numpy as np
      >>> from rrr3jax import robots
      >>> from rrr3jax.kinematics import inverse_kinematics
      >>> geometry = robots.load("canonical-1").params.geometry
      >>> ik = inverse_kinematics(geometry, jnp.array([0.75, 0.4330127, 0.0]))
      >>> np.asarray(ik.theta).round(6)
      array([ 1.387443,  3.481838, -0.706952])
      >>> ik.status.tolist()
      [0, 0, 0]
    """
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
    """Elbow signs of an assembled configuration: `sign(cross(C_i - A_i, B_i - A_i))`.

    Args:
      geometry: the mechanism (its own `working_modes` are not read).
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3,) +1.0 or -1.0 per chain (+1 where the cross product is 0).
    """
    to_platform = platform_joints(geometry, pose) - geometry.base
    to_elbow = geometry.proximal_length[:, None] * direction(theta)
    cross = to_platform[:, 0] * to_elbow[:, 1] - to_platform[:, 1] * to_elbow[:, 0]
    return jnp.where(cross >= 0.0, 1.0, -1.0)
