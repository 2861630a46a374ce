"""Kinematics layer: singularity measures of the 3RRR: determinants, conditioning, margins,
dexterity.

Type I (serial): `det Jq = 0`, a chain stretched or folded. Type II (parallel):
`det Jx = 0`, the distal-link wrenches meet in a point or are parallel. The
margins are dimensionless, in [0, 1], and 0 exactly at the singularity.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import det3
from rrr3jax.kinematics.jacobians import jacobian_q_diagonal, jacobian_x
from rrr3jax.robots.params import Geometry


def characteristic_length(geometry: Geometry) -> Array:
    """Platform circumradius () [m]: the length that makes the phi column of `Jx` unitless."""
    return jnp.max(jnp.sqrt(jnp.sum(geometry.platform**2, -1)))


def normalized_jacobian_x(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """`Jx` (3, 3) with its phi column divided by the characteristic length (unitless).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    jx = jacobian_x(geometry, pose, theta)
    return jx.at[:, 2].divide(characteristic_length(geometry))


def type_i_margins(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Per-chain type I margins (3,) in [0, 1]: `|Jq_ii| / l1_i = |sin(psi_i - theta_i)|`.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    return jnp.abs(jacobian_q_diagonal(geometry, pose, theta)) / geometry.proximal_length


def type_ii_margin(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Type II margin () in [0, 1]: Hadamard's ratio of the normalized `Jx`.

    `|det Jx_n| / prod_i |row_i(Jx_n)|`: 1 for orthogonal wrenches, 0 at a parallel
    singularity.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    jx = normalized_jacobian_x(geometry, pose, theta)
    return jnp.abs(det3(jx)) / jnp.prod(jnp.sqrt(jnp.sum(jx * jx, -1)))


def dexterity(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Inverse condition number () of `J = Jq^-1 Jx_n`, in [0, 1] (0 at either singularity).

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    jq = jacobian_q_diagonal(geometry, pose, theta)
    # Where some Jq_ii is exactly 0 (a stretched or folded chain, e.g. every chain IK
    # reports out of reach) J is unbounded: dexterity 0. The SVD then gets a stand-in
    # matrix, because LAPACK's SVD of inf/NaN entries prints errors and its derivative
    # was seen to hang, and the division gets a stand-in divisor, so the gradient is 0,
    # not NaN.
    nonzero = jq != 0.0
    jac = normalized_jacobian_x(geometry, pose, theta) / jnp.where(nonzero, jq, 1.0)[:, None]
    regular = jnp.all(nonzero) & jnp.all(jnp.isfinite(jac))
    s = jnp.linalg.svd(jnp.where(regular, jac, jnp.eye(3, dtype=jac.dtype)), compute_uv=False)
    return jnp.where(regular, s[-1] / s[0], 0.0)


class SingularityMeasures(NamedTuple):
    """Every singularity measure of one configuration.

    Attributes:
      det_jx: () `det Jx` [m] (planar ordering).
      det_jq: () `det Jq` [m^3].
      cond_jx: () 2-norm condition number of the normalized `Jx`.
      cond_jq: () condition number of `Jq`, `max |Jq_ii| / min |Jq_ii|`.
      type_i_margin: () smallest per-chain type I margin.
      type_ii_margin: () see `type_ii_margin`.
      dexterity: () see `dexterity`.
    """

    det_jx: Array
    det_jq: Array
    cond_jx: Array
    cond_jq: Array
    type_i_margin: Array
    type_ii_margin: Array
    dexterity: Array


def singularity_measures(geometry: Geometry, pose: Array, theta: Array) -> SingularityMeasures:
    """Every measure of `SingularityMeasures` at one configuration.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].
    """
    jq = jnp.abs(jacobian_q_diagonal(geometry, pose, theta))
    s = jnp.linalg.svd(normalized_jacobian_x(geometry, pose, theta), compute_uv=False)
    return SingularityMeasures(
        det_jx=det3(jacobian_x(geometry, pose, theta)),
        det_jq=jnp.prod(jacobian_q_diagonal(geometry, pose, theta)),
        cond_jx=s[0] / s[-1],
        cond_jq=jnp.max(jq) / jnp.min(jq),
        type_i_margin=jnp.min(type_i_margins(geometry, pose, theta)),
        type_ii_margin=type_ii_margin(geometry, pose, theta),
        dexterity=dexterity(geometry, pose, theta),
    )
