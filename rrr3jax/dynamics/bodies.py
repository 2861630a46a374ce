"""Dynamics layer: rigid-body terms of the 3RRR in redundant absolute coordinates.

Coordinates `q = (theta (3), psi (3), X (3))`: the absolute angles of the
proximal and distal links and the platform pose, tied by six loop-closure
constraints `Phi_i(q) = A_i + l1_i e(theta_i) + l2_i e(psi_i) - p - R(phi) c_i = 0`.
In these coordinates the mass matrix is block diagonal (a 2x2 block per chain,
the platform's diagonal 3x3), and every term is in closed form:

    M(q) qddot + h(q, qdot) = Q(q, qdot, tau) + Phi_q(q)^T lambda.

Both full-model formulations (`task.py`, `constrained.py`) are built on this
module, so they share one set of physics.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.kinematics.positions import direction
from rrr3jax.robots.params import Geometry, RobotParams


def perp(v: Array) -> Array:
    """Rotates planar vectors (..., 2) by +90 degrees: `k x v`."""
    return jnp.stack([-v[..., 1], v[..., 0]], axis=-1)


class ChainInertia(NamedTuple):
    """Per-chain coefficients of the kinetic and the potential energy.

    `T_i = a/2 thetadot^2 + b/2 psidot^2 + c cos(theta - psi) thetadot psidot`.

    Attributes:
      proximal: (3,) `a` [kg m^2]: rotor, proximal link about `A_i`, distal mass at `B_i`.
      distal: (3,) `b` [kg m^2]: distal link about `B_i`.
      coupling: (3,) `c` [kg m^2].
      proximal_moment: (3,) first moment of the chain about `A_i` along the proximal
        link, for gravity [kg m].
      distal_moment: (3,) first moment of the distal link about `B_i` [kg m].
    """

    proximal: Array
    distal: Array
    coupling: Array
    proximal_moment: Array
    distal_moment: Array


def chain_inertia(params: RobotParams) -> ChainInertia:
    """Kinetic and gravitational coefficients of the three chains, (3,) each (`ChainInertia`)."""
    g, i = params.geometry, params.inertia
    l1, l2 = g.proximal_length, g.distal_length
    r1, r2 = i.proximal_com * l1, i.distal_com * l2
    return ChainInertia(
        proximal=i.rotor + i.proximal_inertia + i.proximal_mass * r1**2 + i.distal_mass * l1**2,
        distal=i.distal_inertia + i.distal_mass * r2**2,
        coupling=i.distal_mass * l1 * r2,
        proximal_moment=i.proximal_mass * r1 + i.distal_mass * l1,
        distal_moment=i.distal_mass * r2,
    )


def split(q: Array) -> tuple[Array, Array, Array]:
    """`q` (9,) -> `(theta (3,), psi (3,), pose (3,))`."""
    return q[:3], q[3:6], q[6:]


def mass_blocks(params: RobotParams, q: Array) -> tuple[Array, Array]:
    """Mass matrix blocks: chains (3, 2, 2) in `(theta_i, psi_i)` and platform (3,) diagonal."""
    ci = chain_inertia(params)
    theta, psi, _ = split(q)
    off = ci.coupling * jnp.cos(theta - psi)
    chains = jnp.stack([jnp.stack([ci.proximal, off], -1), jnp.stack([off, ci.distal], -1)], -2)
    i = params.inertia
    platform = jnp.stack([i.platform_mass, i.platform_mass, i.platform_inertia])
    return chains, platform


def mass_matrix(params: RobotParams, q: Array) -> Array:
    """The full (9, 9) mass matrix in `(theta, psi, X)` ordering [kg m^2; kg for x and y]."""
    chains, platform = mass_blocks(params, q)
    m = jnp.zeros((9, 9), chains.dtype)
    idx = jnp.arange(3)
    m = m.at[idx, idx].set(chains[:, 0, 0]).at[idx + 3, idx + 3].set(chains[:, 1, 1])
    m = m.at[idx, idx + 3].set(chains[:, 0, 1]).at[idx + 3, idx].set(chains[:, 1, 0])
    return m.at[6 + idx, 6 + idx].set(platform)


def velocity_forces(params: RobotParams, q: Array, qdot: Array) -> Array:
    """Coriolis and centrifugal terms `h(q, qdot)` (9,) [N m, N], on the left-hand side."""
    ci = chain_inertia(params)
    theta, psi, _ = split(q)
    theta_rate, psi_rate, _ = split(qdot)
    s = ci.coupling * jnp.sin(theta - psi)
    zeros = jnp.zeros(3, q.dtype)
    return jnp.concatenate([s * psi_rate**2, -s * theta_rate**2, zeros])


def applied_forces(params: RobotParams, q: Array, qdot: Array, tau: Array) -> Array:
    """Generalized forces `Q` (9,) [N m, N]: gravity, joint friction and torques `tau` (3,)."""
    ci = chain_inertia(params)
    theta, psi, _ = split(q)
    gravity = params.gravity
    on_theta = ci.proximal_moment * (perp(direction(theta)) @ gravity)
    on_psi = ci.distal_moment * (perp(direction(psi)) @ gravity)
    on_pose = jnp.concatenate([params.inertia.platform_mass * gravity, jnp.zeros(1, q.dtype)])
    friction = params.inertia.joint_damping * qdot[:3]
    return jnp.concatenate([on_theta + tau - friction, on_psi, on_pose])


def potential_energy(params: RobotParams, q: Array) -> Array:
    """`V = -sum m g . r_com` () [J], zero level at the origin (y = 0 for vertical gravity)."""
    ci = chain_inertia(params)
    g, i = params.geometry, params.inertia
    theta, psi, pose = split(q)
    chain_mass = i.proximal_mass + i.distal_mass
    first_moments = (
        chain_mass[:, None] * g.base
        + ci.proximal_moment[:, None] * direction(theta)
        + ci.distal_moment[:, None] * direction(psi)
    )
    total = jnp.sum(first_moments, 0) + i.platform_mass * pose[:2]
    return -jnp.dot(total, params.gravity)


def kinetic_energy(params: RobotParams, q: Array, qdot: Array) -> Array:
    """`T = qdot^T M qdot / 2` () [J]."""
    chains, platform = mass_blocks(params, q)
    rates = jnp.stack([qdot[:3], qdot[3:6]], -1)  # (3, 2)
    chain_t = jnp.einsum("ci,cij,cj->", rates, chains, rates)
    return 0.5 * (chain_t + jnp.dot(platform * qdot[6:], qdot[6:]))


def constraints(params: RobotParams, q: Array) -> Array:
    """Loop-closure residuals `Phi(q)` (3, 2) [m]: chain tip minus platform joint."""
    g = params.geometry
    theta, psi, pose = split(q)
    tip = (
        g.base
        + g.proximal_length[:, None] * direction(theta)
        + g.distal_length[:, None] * direction(psi)
    )
    return tip - platform_offsets(params, pose) - pose[:2]


def offset_components(geometry: Geometry, phi: Array) -> tuple[Array, Array]:
    """`R(phi) c_i` as its x and y components, (3,) each [m]."""
    c, s = jnp.cos(phi), jnp.sin(phi)
    local = geometry.platform
    return c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]


def platform_offsets(params: RobotParams, pose: Array) -> Array:
    """`R(phi) c_i` (3, 2) [m]."""
    return jnp.stack(offset_components(params.geometry, pose[2]), -1)


class ConstraintJacobian(NamedTuple):
    """`Phi_q` in blocks, per chain i (rows 2i, 2i+1).

    Attributes:
      theta: (3, 2) column of `theta_i`: `l1_i perp(e(theta_i))`.
      psi: (3, 2) column of `psi_i`: `l2_i perp(e(psi_i))`.
      pose: (3, 2, 3) columns of `(x, y, phi)`: `[-I, -perp(R c_i)]`.
    """

    theta: Array
    psi: Array
    pose: Array


def constraint_jacobian(params: RobotParams, q: Array) -> ConstraintJacobian:
    """The blocks of `Phi_q` at `q` (9,)."""
    g = params.geometry
    theta, psi, pose = split(q)
    offsets = platform_offsets(params, pose)
    eye = jnp.broadcast_to(-jnp.eye(2, dtype=q.dtype), (3, 2, 2))
    pose_cols = jnp.concatenate([eye, -perp(offsets)[:, :, None]], -1)
    return ConstraintJacobian(
        theta=g.proximal_length[:, None] * perp(direction(theta)),
        psi=g.distal_length[:, None] * perp(direction(psi)),
        pose=pose_cols,
    )


def dense_constraint_jacobian(jac: ConstraintJacobian) -> Array:
    """`Phi_q` (6, 9) from its blocks."""
    rows = []
    for i in range(3):
        block = jnp.zeros((2, 9), jac.theta.dtype)
        block = block.at[:, i].set(jac.theta[i]).at[:, 3 + i].set(jac.psi[i])
        rows.append(block.at[:, 6:].set(jac.pose[i]))
    return jnp.concatenate(rows, 0)


def constraint_bias(params: RobotParams, q: Array, qdot: Array) -> Array:
    """`(d/dt Phi_q) qdot` (3, 2) [m/s^2]: the centripetal part of the closure acceleration."""
    g = params.geometry
    theta, psi, pose = split(q)
    theta_rate, psi_rate, pose_rate = split(qdot)
    return (
        -g.proximal_length[:, None] * direction(theta) * theta_rate[:, None] ** 2
        - g.distal_length[:, None] * direction(psi) * psi_rate[:, None] ** 2
        + platform_offsets(params, pose) * pose_rate[2] ** 2
    )
