"""Algebra layer: screw algebra of the paper, eqs. (1)-(9), as pure JAX functions.

Spatial screws are 6-vectors in the paper's ordering, **angular part first**:
a twist is `(w, v)` = `(wx, wy, wz, vx, vy, vz)` and a wrench is `(f, tau)`
= `(fx, fy, fz, mx, my, mz)`, the primary (real) part first and the dual
part second, `S = s + eps s0` (eq. 1). Planar screws are 3-vectors in the
project's ordering: a planar twist `(vx, vy, wz)` and a planar wrench
`(fx, fy, mz)`, linear part first, as in `Jx Xdot` with `X = (x, y, phi)`.
The converters below keep both orderings explicit.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

Z_AXIS = (0.0, 0.0, 1.0)


def unit_screw(axis: Array, point: Array) -> Array:
    """Unit screw of a line through `point` along `axis` (eq. 3).

    Args:
      axis: (3,) unit direction `s` of the screw axis.
      point: (3,) any point `s0` on the axis [m].

    Returns:
      (6,) `(s, s0 x s)`: angular-first for a revolute joint's twist, force-
      first for a pure force's wrench.
    """
    axis = jnp.asarray(axis)
    return jnp.concatenate([axis, jnp.cross(point, axis)])


def twist(rate: Array, axis: Array, point: Array) -> Array:
    """Twist `qdot * S_hat` of a revolute joint.

    Args:
      rate: () joint rate `qdot` [rad/s].
      axis: (3,) unit direction of the joint axis.
      point: (3,) any point on the axis [m].

    Returns:
      (6,) angular-first twist `(w [rad/s], v [m/s])`, `v` the velocity of the
      body point at the world origin.
    """
    return rate * unit_screw(axis, point)


def wrench(intensity: Array, axis: Array, point: Array) -> Array:
    """Wrench `rho * S_hat` of a pure force along a line (eq. 5).

    Args:
      intensity: () force magnitude `rho` [N].
      axis: (3,) unit direction of the line of action.
      point: (3,) any point on the line [m].

    Returns:
      (6,) force-first wrench `(f [N], tau [N m])`, the moment about the world origin.
    """
    return intensity * unit_screw(axis, point)


def swap_halves(screw: Array) -> Array:
    """The paper's screw "transpose" (eq. 9): `(S4, S5, S6, S1, S2, S3)`.

    Args:
      screw: (..., 6) screws.

    Returns:
      (..., 6) the same screws with their halves exchanged.
    """
    return jnp.concatenate([screw[..., 3:], screw[..., :3]], axis=-1)


def inner_product(screw_a: Array, screw_b: Array) -> Array:
    """Dual inner product `s1 . s2 + eps (s1 . s02 + s01 . s2)` (eq. 6).

    Args:
      screw_a, screw_b: (6,) screws `s1 + eps s01` and `s2 + eps s02`.

    Returns:
      (2,) the real part and the dual part.
    """
    real = jnp.dot(screw_a[:3], screw_b[:3])
    dual = jnp.dot(screw_a[:3], screw_b[3:]) + jnp.dot(screw_a[3:], screw_b[:3])
    return jnp.stack([real, dual])


def reciprocal_product(wrench_screw: Array, twist_screw: Array) -> Array:
    """Reciprocal product `f . v + tau . w` (eq. 7): the power of a wrench on a twist.

    Equals `swap_halves(wrench) . twist`, the `S_r^T S` of eqs. (15)-(17).

    Args:
      wrench_screw: (6,) force-first wrench `(f [N], tau [N m])`.
      twist_screw: (6,) angular-first twist `(w [rad/s], v [m/s])`.

    Returns:
      () the power [W].

    Examples:
      A 2 N force along x through (0, 1, 0) on a body turning at 3 rad/s about the z
      axis through the origin (the body point there moves at 3 m/s along -x):

      >>> import jax.numpy as jnp
      >>> from rrr3jax.algebra import screws
      >>> force = screws.wrench(2.0, jnp.array([1.0, 0.0, 0.0]), jnp.array([0.0, 1.0, 0.0]))
      >>> spin = screws.twist(3.0, jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3))
      >>> float(screws.reciprocal_product(force, spin))
      -6.0
    """
    return jnp.dot(swap_halves(wrench_screw), twist_screw)


def is_reciprocal(wrench_screw: Array, twist_screw: Array, atol: float = 1e-12) -> Array:
    """True where the reciprocal product vanishes (eq. 8): the wrench does no work.

    Args:
      wrench_screw: (6,) force-first wrench.
      twist_screw: (6,) angular-first twist.
      atol: absolute tolerance on the power [W].

    Returns:
      () bool.

    Examples:
      A force whose line meets a revolute joint's axis does no work on its twist:

      >>> import jax.numpy as jnp
      >>> from rrr3jax.algebra import screws
      >>> z = jnp.array([0.0, 0.0, 1.0])
      >>> force = screws.wrench(1.0, jnp.array([1.0, 0.0, 0.0]), jnp.zeros(3))
      >>> bool(screws.is_reciprocal(force, screws.unit_screw(z, jnp.zeros(3))))
      True
    """
    return jnp.abs(reciprocal_product(wrench_screw, twist_screw)) <= atol


def planar_unit_twist(point: Array) -> Array:
    """Planar unit twist `(vx, vy, wz)` of a revolute joint about z.

    The velocity part is that of the world origin, `-(k x point) = (py, -px)`.

    Args:
      point: (2,) position of the joint [m].

    Returns:
      (3,) the twist per unit joint rate: `(vx, vy)` [m/rad], `wz` = 1.
    """
    return jnp.stack([point[1], -point[0], jnp.ones_like(point[0])])


def planar_unit_wrench(direction: Array, point: Array) -> Array:
    """Planar unit wrench `(fx, fy, mz)` of a unit force along a line.

    The moment is taken about the world origin: `mz = (point x direction)_z`.

    Args:
      direction: (2,) unit direction of the force.
      point: (2,) any point on its line [m].

    Returns:
      (3,) the wrench per unit force: `(fx, fy)` [-], `mz` [m].
    """
    moment = point[0] * direction[1] - point[1] * direction[0]
    return jnp.stack([direction[0], direction[1], moment])


def planar_reciprocal_product(planar_wrench: Array, planar_twist: Array) -> Array:
    """Power `fx vx + fy vy + mz wz` of a planar wrench on a planar twist.

    Args:
      planar_wrench: (3,) `(fx [N], fy [N], mz [N m])`.
      planar_twist: (3,) `(vx [m/s], vy [m/s], wz [rad/s])`, at the same reference point.

    Returns:
      () the power [W].
    """
    return jnp.dot(planar_wrench, planar_twist)


def planar_twist_to_spatial(planar_twist: Array) -> Array:
    """`(vx, vy, wz)` (..., 3) -> the paper's angular-first `(0, 0, wz, vx, vy, 0)` (..., 6)."""
    zero = jnp.zeros_like(planar_twist[..., 0])
    return jnp.stack(
        [zero, zero, planar_twist[..., 2], planar_twist[..., 0], planar_twist[..., 1], zero], -1
    )


def planar_wrench_to_spatial(planar_wrench: Array) -> Array:
    """`(fx, fy, mz)` (..., 3) -> the paper's force-first `(fx, fy, 0, 0, 0, mz)` (..., 6)."""
    zero = jnp.zeros_like(planar_wrench[..., 0])
    return jnp.stack(
        [planar_wrench[..., 0], planar_wrench[..., 1], zero, zero, zero, planar_wrench[..., 2]], -1
    )


def spatial_twist_to_planar(spatial_twist: Array) -> Array:
    """The paper's angular-first twist (..., 6) -> `(vx, vy, wz)` (..., 3), out of plane dropped."""
    return jnp.stack([spatial_twist[..., 3], spatial_twist[..., 4], spatial_twist[..., 2]], -1)


def cross2(a: Array, b: Array) -> Array:
    """z component (...) of the cross product of planar vectors (..., 2): `a_x b_y - a_y b_x`."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def embed_point(point: Array) -> Array:
    """A planar point (..., 2) as a spatial one (..., 3) with z = 0."""
    return jnp.concatenate([point, jnp.zeros_like(point[..., :1])], axis=-1)
