"""Kinematics layer: forward kinematics of the 3RRR: the platform pose for given actuated angles.

Newton's method from a guess on the loop-closure residuals
`r_i(X) = (|C_i(X) - B_i|^2 - l2_i^2) / (2 l2_i)`, whose Jacobian is exactly the
screw Jacobian `Jx` (eq. 17) when the chains are closed. Differentiated through
the implicit function theorem (`jax.lax.custom_root`), so gradients do not
unroll the iterations.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import solve3
from rrr3jax.kinematics.positions import elbows, platform_joints
from rrr3jax.robots.params import Geometry

CONVERGED = 0
NOT_CONVERGED = 1


class FKResult(NamedTuple):
    """Forward kinematics of one set of actuated angles.

    Attributes:
      pose: (3,) `(x, y, phi)` [m, m, rad].
      residual: () largest loop-closure error `max_i ||C_i - B_i| - l2_i|` [m].
      status: () int32, `CONVERGED` (0) or `NOT_CONVERGED` (1).
    """

    pose: Array
    residual: Array
    status: Array


def closure_residual(geometry: Geometry, pose: Array, theta: Array) -> Array:
    """Loop-closure residuals `(|C_i - B_i|^2 - l2_i^2) / (2 l2_i)`, zero where chain i closes.

    Their Jacobian in the pose is the screw Jacobian `Jx` (eq. 17) on the
    closure manifold.

    Args:
      geometry: the mechanism.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      theta: (3,) actuated joint angles [rad].

    Returns:
      (3,) residuals [m].
    """
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    l2 = geometry.distal_length
    return (jnp.sum(d * d, -1) - l2**2) / (2.0 * l2)


def _newton(geometry: Geometry, theta: Array, guess: Array, iterations: int) -> Array:
    residual = lambda pose: closure_residual(geometry, pose, theta)  # noqa: E731

    def update(_, pose):
        jac = jax.jacfwd(residual)(pose)
        return pose - solve3(jac, residual(pose))

    return jax.lax.fori_loop(0, iterations, update, guess)


def forward_kinematics(
    geometry: Geometry,
    theta: Array,
    guess: Array,
    iterations: int = 20,
    tolerance: float = 1e-10,
) -> FKResult:
    """The platform pose closing every chain for given actuated angles, by Newton from a guess.

    Newton converges to the assembly mode whose basin holds the guess; use
    `assembly_modes` for all of them. Differentiable in `geometry` and `theta`
    through the implicit function theorem.

    Args:
      geometry: the mechanism.
      theta: (3,) actuated joint angles [rad].
      guess: (3,) starting pose (x [m], y [m], phi [rad]).
      iterations: Newton iterations (static).
      tolerance: largest loop-closure error [m] reported `CONVERGED`.

    Returns:
      The `FKResult`: pose (3,), closure residual () [m] and status ().
    """

    def solve(_, initial):
        return _newton(geometry, theta, initial, iterations)

    def tangent_solve(g, y):
        return solve3(jax.jacfwd(g)(y), y)

    def f(pose):
        return closure_residual(geometry, pose, theta)

    pose = jax.lax.custom_root(f, guess, solve, tangent_solve)
    d = platform_joints(geometry, pose) - elbows(geometry, theta)
    closure = jnp.max(jnp.abs(jnp.sqrt(jnp.sum(d * d, -1)) - geometry.distal_length))
    ok = jnp.isfinite(closure) & (closure <= tolerance)
    return FKResult(pose, closure, jnp.where(ok, CONVERGED, NOT_CONVERGED).astype(jnp.int32))
