"""Dynamics layer: task- and joint-space dynamics of the full model, in the pose coordinates `X`.

With the pose `X` as the independent coordinates, each chain's rates follow
from its closure constraint: `K_i (thetadot_i, psidot_i) + P_i Xdot = 0`, with
`K_i = [l1 perp(e(theta_i)), l2 perp(e(psi_i))]` singular exactly at a type I
singularity of chain i. Projecting the equations of `bodies` onto the
constraint manifold gives

    M_X(X) Xddot + b_X(X, Xdot) = J^T tau,     J = dtheta/dX = Jq^-1 Jx,

and with `thetaddot = J Xddot + gamma_theta`, the joint-space form
`M_theta thetaddot + b_theta = tau`, `M_theta = J^-T M_X J^-1`.

Every term is written per chain on the link directions `e(theta_i)`,
`e(psi_i)`, elementwise over the chain axis (3,): inverse kinematics gives the
directions from its triangle without an angle, so an evaluation needs one
sin/cos (of phi) and no atan2, and under `vmap` every value is a (B, 3) block
that XLA fuses into a few loops. These are the equations of `bodies` (the
tests check them against its mass matrix and against Lagrange's equations
through inverse kinematics).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import solve3
from rrr3jax.algebra.safe_math import quotient, safe_atan2, safe_sqrt
from rrr3jax.dynamics.bodies import chain_inertia, offset_components
from rrr3jax.kinematics.ik import REACHED, TOO_CLOSE, TOO_FAR
from rrr3jax.robots.params import Geometry, RobotParams


class ChainFrames(NamedTuple):
    """Per-chain vectors at one configuration, each component (3,).

    Attributes:
      offset: `R(phi) c_i` [m], components x, y.
      proximal: `e(theta_i)`, the unit vector `A_i -> B_i`.
      distal: `e(psi_i)`, the unit vector `B_i -> C_i`.
    """

    offset: tuple[Array, Array]
    proximal: tuple[Array, Array]
    distal: tuple[Array, Array]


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


def frames_at_angles(geometry: Geometry, theta: Array, psi: Array, pose: Array) -> ChainFrames:
    """`ChainFrames` of an assembled configuration given by its angles (3,) and pose (3,)."""
    return ChainFrames(
        offset_components(geometry, pose[2]),
        (jnp.cos(theta), jnp.sin(theta)),
        (jnp.cos(psi), jnp.sin(psi)),
    )


def task_terms_at(params: RobotParams, frames: ChainFrames, pose_rate: Array) -> TaskTerms:
    """Task-space terms at an assembled configuration's `frames` with a platform twist.

    Args:
      params: the robot.
      frames: the `ChainFrames` of the configuration.
      pose_rate: (3,) platform twist `Xdot` `(xdot [m/s], ydot [m/s], phidot [rad/s])`.

    Returns:
      The `TaskTerms`.
    """
    g, i = params.geometry, params.inertia
    l1, l2 = g.proximal_length, g.distal_length
    (ox, oy), (ct, st), (ux, uy) = frames
    k00, k10, k01, k11 = -l1 * st, l1 * ct, -l2 * uy, l2 * ux  # K = [l1 perp e_t, l2 perp e_p]
    det = k00 * k11 - k01 * k10
    inv = 1.0 / det
    # G = -K^-1 P with P = [-I, -perp(R c)]: rows d theta_i / dX and d psi_i / dX
    g0 = (k11 * inv, -k01 * inv, -(k11 * oy + k01 * ox) * inv)
    g1 = (-k10 * inv, k00 * inv, (k10 * oy + k00 * ox) * inv)
    xd, yd, phid = pose_rate[0], pose_rate[1], pose_rate[2]
    theta_rate = g0[0] * xd + g0[1] * yd + g0[2] * phid
    psi_rate = g1[0] * xd + g1[1] * yd + g1[2] * phid
    # gamma = -K^-1 (d/dt Phi_q) qdot, the chain accelerations at Xddot = 0
    bias_x = -l1 * ct * theta_rate**2 - l2 * ux * psi_rate**2 + ox * phid**2
    bias_y = -l1 * st * theta_rate**2 - l2 * uy * psi_rate**2 + oy * phid**2
    gamma_t = -(k11 * bias_x - k01 * bias_y) * inv
    gamma_p = -(k00 * bias_y - k10 * bias_x) * inv
    ci = chain_inertia(params)
    a, b = ci.proximal, ci.distal
    coupling = ci.coupling * (ct * ux + st * uy)  # c cos(theta - psi)
    s = ci.coupling * (st * ux - ct * uy)  # c sin(theta - psi)
    gx, gy = params.gravity[0], params.gravity[1]
    free_t = (
        ci.proximal_moment * (ct * gy - st * gx) - i.joint_damping * theta_rate - s * psi_rate**2
    )
    free_p = ci.distal_moment * (ux * gy - uy * gx) + s * theta_rate**2
    rhs_t = free_t - (a * gamma_t + coupling * gamma_p)
    rhs_p = free_p - (coupling * gamma_t + b * gamma_p)

    def chain_sum(r, col):
        m0 = a * g0[r] + coupling * g1[r]
        m1 = coupling * g0[r] + b * g1[r]
        return jnp.sum(m0 * g0[col] + m1 * g1[col])

    m = [[chain_sum(r, col) if col >= r else None for col in range(3)] for r in range(3)]
    mass = jnp.stack(
        [
            jnp.stack([m[0][0] + i.platform_mass, m[0][1], m[0][2]]),
            jnp.stack([m[0][1], m[1][1] + i.platform_mass, m[1][2]]),
            jnp.stack([m[0][2], m[1][2], m[2][2] + i.platform_inertia]),
        ]
    )
    free_pose = (i.platform_mass * gx, i.platform_mass * gy, jnp.zeros_like(gx))
    bias = jnp.stack([-(free_pose[r] + jnp.sum(g0[r] * rhs_t + g1[r] * rhs_p)) for r in range(3)])
    return TaskTerms(
        mass,
        bias,
        jnp.stack(g0, -1),
        jnp.stack([theta_rate, psi_rate], -1),
        jnp.stack([gamma_t, gamma_p], -1),
        det,
    )


def task_terms(
    params: RobotParams, theta: Array, psi: Array, pose: Array, pose_rate: Array
) -> TaskTerms:
    """Task-space terms at an assembled configuration `(theta, psi, X)` with twist `Xdot`.

    Args:
      params: the robot.
      theta: (3,) actuated joint angles [rad].
      psi: (3,) absolute distal link angles [rad].
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.
    """
    return task_terms_at(params, frames_at_angles(params.geometry, theta, psi, pose), pose_rate)


def pose_acceleration(terms: TaskTerms, tau: Array) -> Array:
    """`Xddot = M_X^-1 (J^T tau - b_X)` (3,) [m/s^2, m/s^2, rad/s^2] for `tau` (3,) [N m]."""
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


class ChainPose(NamedTuple):
    """Inverse kinematics of a pose in the configured working modes, without angles.

    Attributes:
      frames: the `ChainFrames` (where a chain is out of reach, those of the nearest
        stretched or folded configuration).
      to_platform: `C_i - A_i` [m], components x, y (3,) each.
      elbow: `(cos gamma_i, sin gamma_i)` (3,) each, the elbow angle at `A_i` between
        `C_i - A_i` and the proximal link (sin >= 0).
      ik_status: (3,) int32 per chain, as `inverse_kinematics` (`REACHED` = 0).
    """

    frames: ChainFrames
    to_platform: tuple[Array, Array]
    elbow: tuple[Array, Array]
    ik_status: Array


@jax.jit  # traced once for the several calls of a rollout (rate, status, diagnostics)
def chain_pose(geometry: Geometry, pose: Array) -> ChainPose:
    """The chains at a pose (3,) in `geometry.working_modes`, from the triangles `A_i B_i C_i`.

    `e(theta_i) = R(m_i gamma_i) (C_i - A_i) / |C_i - A_i|` and
    `e(psi_i) = (C_i - B_i) / l2_i`, with `m_i` the working mode and `gamma_i` the
    elbow angle at `A_i`.
    """
    ox, oy = offset_components(geometry, pose[2])
    dx = pose[0] + ox - geometry.base[:, 0]
    dy = pose[1] + oy - geometry.base[:, 1]
    l1, l2, mode = geometry.proximal_length, geometry.distal_length, geometry.working_modes
    reach = safe_sqrt(dx * dx + dy * dy)
    safe_reach = jnp.maximum(reach, jnp.finfo(reach.dtype).tiny)
    cos_gamma = quotient(l1**2 + reach**2 - l2**2, 2.0 * l1 * safe_reach)
    sin_gamma = safe_sqrt(1.0 - cos_gamma**2)
    cos_gamma = jnp.clip(cos_gamma, -1.0, 1.0)
    ct = quotient(dx * cos_gamma - mode * dy * sin_gamma, safe_reach)
    st = quotient(dy * cos_gamma + mode * dx * sin_gamma, safe_reach)
    ux, uy = quotient(dx - l1 * ct, l2), quotient(dy - l1 * st, l2)
    status = jnp.where(
        reach > l1 + l2, TOO_FAR, jnp.where(reach < jnp.abs(l1 - l2), TOO_CLOSE, REACHED)
    ).astype(jnp.int32)
    return ChainPose(
        ChainFrames((ox, oy), (ct, st), (ux, uy)), (dx, dy), (cos_gamma, sin_gamma), status
    )


def _branch_shift(geometry: Geometry, heading: Array) -> Array:
    center = jnp.mean(geometry.base, 0) - geometry.base
    to_center = safe_atan2(center[:, 1], center[:, 0])
    return 2.0 * jnp.pi * jax.lax.stop_gradient(jnp.round((to_center - heading) / (2.0 * jnp.pi)))


def chain_angles(geometry: Geometry, chains: ChainPose) -> tuple[Array, Array]:
    """`(theta (3,), psi (3,))` [rad] of `chains`, on a branch continuous in ordinary motion.

    Each chain's angles are shifted by the multiple of `2 pi` that puts its heading
    `A_i -> C_i` within `pi` of the heading `A_i ->` base centroid.

    Headings measured in `(-pi, pi]` jump by `2 pi` where a platform joint crosses the
    ray pointing along `-x` from its base joint, inside the workspace for some chains
    (for canonical-1, the chain based at `(1.5, 0)` when its platform joint drops below
    the base line, 0.33 s into the free fall). Cutting instead along the ray pointing
    away from the base centroid, out of the way of ordinary motion, keeps the angles
    continuous; at poses whose headings are within `pi` of those directions
    (canonical-1's home) nothing changes.
    """
    dx, dy = chains.to_platform
    heading = safe_atan2(dy, dx)
    shift = _branch_shift(geometry, heading)
    gamma = jnp.arctan2(chains.elbow[1], chains.elbow[0])
    ux, uy = chains.frames.distal
    theta = _angle_of(heading + shift + geometry.working_modes * gamma, *chains.frames.proximal)
    return theta, safe_atan2(uy, ux) + shift


@jax.custom_jvp
def _angle_of(angle: Array, cos: Array, sin: Array) -> Array:
    """`angle`, differentiated through its unit direction `(cos, sin)` as `cos dsin - sin dcos`.

    The derivative of the two `atan2` the angle is made of would divide; this one
    does not.
    """
    return angle


@_angle_of.defjvp
def _angle_of_jvp(primals, tangents):
    angle, cos, sin = primals
    _, dcos, dsin = tangents
    return angle, cos * dsin - sin * dcos


def type_i_margin(frames: ChainFrames) -> Array:
    """`|sin(psi_i - theta_i)|` (3,): 0 at a type I singularity of chain i."""
    (ct, st), (ux, uy) = frames.proximal, frames.distal
    return jnp.abs(st * ux - ct * uy)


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


@jax.jit  # traced once for the several calls of a rollout (observation, energy, diagnostics)
def assemble(params: RobotParams, pose: Array, pose_rate: Array) -> Assembled:
    """Angles and rates of every link for a pose (3,) and twist (3,), by inverse kinematics.

    In the working modes of `params.geometry`, the angles on the branch of
    `chain_angles`.
    """
    chains = chain_pose(params.geometry, pose)
    theta, psi = chain_angles(params.geometry, chains)
    terms = task_terms_at(params, chains.frames, pose_rate)
    q = jnp.concatenate([theta, psi, pose])
    qdot = jnp.concatenate([terms.chain_rates[:, 0], terms.chain_rates[:, 1], pose_rate])
    return Assembled(q, qdot, terms, chains.ik_status)
