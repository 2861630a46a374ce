"""Dynamics layer: the robust full-model formulation: redundant coordinates and Lagrange
multipliers.

State `Phase(q, qdot)` with `q = (theta (3), psi (3), X (3))`. At each instant

    [ M    Phi_q^T ] [ qddot   ]   [ Q - h                         ]
    [ Phi_q   0    ] [ -lambda ] = [ -(dPhi_q/dt) qdot - baumgarte ]

solved through the 6x6 Schur complement `Phi_q M^-1 Phi_q^T`, built and factored
in 2x2 blocks, one a chain (block-diagonal `M^-1` in closed form, an unrolled block
Cholesky; nothing is assembled densely). `Phi_q` keeps full rank through
type I singularities of a chain and through type II singularities of the
platform, so the mechanism moves through both as the physical one does, the
working modes and assembly mode changing on the way. Drift is removed after
every step by projecting positions onto `Phi = 0` (Gauss-Newton) and rates
onto `Phi_q qdot = 0`, both in the metric of `M` (kinetic energy is changed
least), with the same factor of the Schur complement.
The accelerations and the projection are differentiated implicitly, through the
equations their results satisfy, not through the steps that compute them.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.ad_checkpoint import checkpoint_name

from rrr3jax.algebra.phase import Phase
from rrr3jax.dynamics import bodies, reduced
from rrr3jax.dynamics.base import (
    CONSTRAINT_SINGULAR,
    OK,
    Diagnostics,
    Model,
    Observation,
)
from rrr3jax.dynamics.health import configuration_diagnostics
from rrr3jax.kinematics.jacobians import platform_wrench
from rrr3jax.kinematics.positions import distal_angles
from rrr3jax.robots.params import RobotParams


class _Blocks(NamedTuple):
    """`Phi_q` and `M^-1` by chain, never assembled densely (no 9x9 scatters, fewer ops).

    Attributes:
      chain: (3, 2, 2) `K_i`, the columns of `(theta_i, psi_i)` in rows `2i, 2i+1` of `Phi_q`.
      pose: (3, 2, 3) `P_i`, the columns of `(x, y, phi)` in those rows.
      chain_inverse_mass: (3, 2, 2) inverse of each chain's 2x2 block of `M`.
      platform_inverse_mass: (3,) `1 / (m_p, m_p, I_zz)`.
    """

    chain: Array
    pose: Array
    chain_inverse_mass: Array
    platform_inverse_mass: Array


@jax.jit  # traced once for the several calls of a rollout (rate, projection, status)
def _blocks(params: RobotParams, q: Array) -> _Blocks:
    jac = bodies.constraint_jacobian(params, q)
    chains, platform = bodies.mass_blocks(params, q)
    det = chains[:, 0, 0] * chains[:, 1, 1] - chains[:, 0, 1] * chains[:, 1, 0]
    adjugate = jnp.stack(
        [
            jnp.stack([chains[:, 1, 1], -chains[:, 0, 1]], -1),
            jnp.stack([-chains[:, 1, 0], chains[:, 0, 0]], -1),
        ],
        -2,
    )
    return _Blocks(
        jnp.stack([jac.theta, jac.psi], -1), jac.pose, adjugate / det[:, None, None], 1.0 / platform
    )


def _matvec(a: Array, v: Array) -> Array:
    """`a @ v` for `a` (..., m, n) and `v` (..., n), as a multiply and a sum.

    The products with a vector are written so: XLA's CPU backend runs each `dot` as a
    kernel of its own, where it fuses the elementwise form with its neighbours. The
    matrix products that build and factor the Schur complement stay dots: written so,
    XLA copied them into their many consumers and the B = 1024 rollout ran half as fast.
    """
    return jnp.sum(a * v[..., None, :], -1)


def _rmatvec(a: Array, v: Array) -> Array:
    """`a^T @ v` for `a` (..., m, n) and `v` (..., m), as a multiply and a sum."""
    return jnp.sum(a * v[..., :, None], -2)


def _by_chain(v: Array) -> tuple[Array, Array]:
    """`v` (9,) -> per-chain pairs `(v_theta_i, v_psi_i)` (3, 2) and the pose part (3,)."""
    return jnp.stack([v[:3], v[3:6]], -1), v[6:]


def _from_chain(chain: Array, pose: Array) -> Array:
    """Inverse of `_by_chain`: (3, 2) and (3,) -> (9,)."""
    return jnp.concatenate([chain[:, 0], chain[:, 1], pose])


def _jacobian_times(blocks: _Blocks, v: Array) -> Array:
    """`Phi_q v` (3, 2) for `v` (9,)."""
    chain, pose = _by_chain(v)
    return _matvec(blocks.chain, chain) + _matvec(blocks.pose, pose)


def _jacobian_transpose_times(blocks: _Blocks, multipliers: Array) -> Array:
    """`Phi_q^T mu` (9,) for `mu` (3, 2)."""
    pose = jnp.sum(_rmatvec(blocks.pose, multipliers), 0)
    return _from_chain(_rmatvec(blocks.chain, multipliers), pose)


def _block_diagonal_times(chain: Array, platform: Array, v: Array) -> Array:
    """`W v` (9,) for `W = diag(chain (3, 2, 2), platform (3,))` and `v` (9,)."""
    chain_part, pose = _by_chain(v)
    return _from_chain(_matvec(chain, chain_part), platform * pose)


def _inverse_mass_times(blocks: _Blocks, f: Array) -> Array:
    """`M^-1 f` (9,) for `f` (9,)."""
    return _block_diagonal_times(blocks.chain_inverse_mass, blocks.platform_inverse_mass, f)


def _schur(blocks: _Blocks) -> Array:
    """`Phi_q M^-1 Phi_q^T` (3, 2, 3, 2): chain blocks on the diagonal only, the platform
    coupling every pair of chains."""
    diagonal = jnp.einsum("cia,cab,cjb->cij", blocks.chain, blocks.chain_inverse_mass, blocks.chain)
    coupling = jnp.einsum("cik,k,djk->cidj", blocks.pose, blocks.platform_inverse_mass, blocks.pose)
    eye = jnp.eye(3, dtype=diagonal.dtype)
    return coupling + eye[:, None, :, None] * diagonal[:, :, None, :]


def _inverse_cholesky2(a: Array) -> tuple[Array, Array]:
    """`(L^-1 (2, 2), diag(L) (2,))` of the Cholesky factor `L` of a 2x2 SPD matrix `a`."""
    l00 = jnp.sqrt(a[0, 0])
    l10 = a[1, 0] / l00
    l11 = jnp.sqrt(a[1, 1] - l10**2)
    zero = jnp.zeros_like(l00)
    inverse = jnp.stack([jnp.stack([1.0 / l00, zero]), jnp.stack([-l10 / (l00 * l11), 1.0 / l11])])
    return inverse, jnp.stack([l00, l11])


class _BlockCholesky(NamedTuple):
    """Cholesky factor `L` of a (3, 2, 3, 2) SPD matrix in 2x2 blocks: the inverses of
    its diagonal blocks, its blocks below the diagonal, and its diagonal (6,)."""

    inverse_diagonal: tuple[Array, Array, Array]
    below: tuple[Array, Array, Array]  # L_10, L_20, L_21
    pivots: Array


def _block_cholesky(s: Array) -> _BlockCholesky:
    """The factor of the scalar Cholesky of the (6, 6) matrix, in 2x2 operations."""
    g0, d0 = _inverse_cholesky2(s[0, :, 0])
    l10 = s[1, :, 0] @ g0.T
    l20 = s[2, :, 0] @ g0.T
    g1, d1 = _inverse_cholesky2(s[1, :, 1] - l10 @ l10.T)
    l21 = (s[2, :, 1] - l20 @ l10.T) @ g1.T
    g2, d2 = _inverse_cholesky2(s[2, :, 2] - l20 @ l20.T - l21 @ l21.T)
    return _BlockCholesky((g0, g1, g2), (l10, l20, l21), jnp.concatenate([d0, d1, d2]))


def _factor_solve(factor: _BlockCholesky, rhs: Array) -> Array:
    """Solves `L L^T mu = rhs` (3, 2) with the block Cholesky factor `L` of `s`."""
    (g0, g1, g2), (l10, l20, l21), _ = factor
    y0 = _matvec(g0, rhs[0])
    y1 = _matvec(g1, rhs[1] - _matvec(l10, y0))
    y2 = _matvec(g2, rhs[2] - _matvec(l20, y0) - _matvec(l21, y1))
    x2 = _rmatvec(g2, y2)
    x1 = _rmatvec(g1, y1 - _rmatvec(l21, x2))
    x0 = _rmatvec(g0, y0 - _rmatvec(l10, x1) - _rmatvec(l20, x2))
    return jnp.stack([x0, x1, x2])


def _loads(baumgarte, params, q, qdot, tau) -> tuple[Array, Array]:
    """The right-hand sides of `M qddot = f + Phi_q^T mu`, `Phi_q qddot = c`: `f = Q - h`
    (9,) and `c` (3, 2), `-(dPhi_q/dt) qdot` less the Baumgarte terms."""
    forces = bodies.applied_forces(params, q, qdot, tau) - bodies.velocity_forces(params, q, qdot)
    closure = -bodies.constraint_bias(params, q, qdot)
    alpha, beta = baumgarte
    if alpha or beta:
        blocks = _blocks(params, q)
        closure = (
            closure
            - 2.0 * alpha * _jacobian_times(blocks, qdot)
            - beta**2 * bodies.constraints(params, q)
        )
    return forces, closure


def _kkt_solve(
    blocks: _Blocks, factor: _BlockCholesky, forces: Array, closure: Array
) -> tuple[Array, Array]:
    """`(qddot (9,), mu (3, 2))` with `M qddot = forces + Phi_q^T mu`, `Phi_q qddot = closure`,
    `factor` that of `Phi_q M^-1 Phi_q^T`."""
    free = _inverse_mass_times(blocks, forces)
    multipliers = _factor_solve(factor, closure - _jacobian_times(blocks, free))
    qddot = free + _inverse_mass_times(blocks, _jacobian_transpose_times(blocks, multipliers))
    return qddot, multipliers


def _solved(baumgarte, params, q, qdot, tau):
    """`_kkt_solve` of the loads at a state, with its blocks and factor."""
    blocks = _blocks(params, q)
    factor = _block_cholesky(_schur(blocks))
    return *_kkt_solve(blocks, factor, *_loads(baumgarte, params, q, qdot, tau)), blocks, factor


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _accelerations(baumgarte, params: RobotParams, q: Array, qdot: Array, tau: Array) -> Array:
    """`qddot` (9,) of the constrained equations of motion at `(q, qdot)` (9,) under
    `tau` (3,), Baumgarte gains `baumgarte` (static).

    Differentiated implicitly, through the equations it satisfies: the tangent solves the
    same system (same blocks, same factor) with the tangents of their residuals at the
    solution, `d(f - M qddot + Phi_q^T mu)` and `d(c - Phi_q qddot)`, not the derivative of
    the inverse mass and of the factorization.
    """
    return _solved(baumgarte, params, q, qdot, tau)[0]


@_accelerations.defjvp
def _accelerations_jvp(baumgarte, primals, tangents):
    qddot, multipliers, blocks, factor = _solved(baumgarte, *primals)

    def residuals(params, q, qdot, tau):
        forces, closure = _loads(baumgarte, params, q, qdot, tau)
        at = _blocks(params, q)
        return (
            forces
            - _block_diagonal_times(*bodies.mass_blocks(params, q), qddot)
            + _jacobian_transpose_times(at, multipliers),
            closure - _jacobian_times(at, qddot),
        )

    dforces, dclosure = jax.jvp(residuals, primals, tangents)[1]
    return qddot, _kkt_solve(blocks, factor, dforces, dclosure)[0]


def _corrected(blocks: _Blocks, factor: _BlockCholesky, v: Array, violation: Array) -> Array:
    """`v - M^-1 Phi_q^T mu` (9,) with `Phi_q M^-1 Phi_q^T mu = violation` (3, 2), `factor`
    that of `Phi_q M^-1 Phi_q^T`: the change of `v` smallest in the metric of `M` that
    removes `violation` from `Phi_q v` (a Gauss-Newton step for `v = q`, `violation = Phi`)."""
    multipliers = _factor_solve(factor, violation)
    return v - _inverse_mass_times(blocks, _jacobian_transpose_times(blocks, multipliers))


def _settled(iterations: int, params: RobotParams, state: Phase) -> tuple[Phase, Array]:
    """`_settle`: each iteration factors `Phi_q M^-1 Phi_q^T` once, at its positions, and
    with that factor takes the Gauss-Newton step of the positions and projects the rates."""

    def iteration(_, carry):
        q, qdot, _ = carry
        blocks = _blocks(params, q)
        factor = _block_cholesky(_schur(blocks))
        violations = jnp.stack([bodies.constraints(params, q), _jacobian_times(blocks, qdot)])
        q, qdot = jax.vmap(functools.partial(_corrected, blocks, factor))(
            jnp.stack([q, qdot]), violations
        )
        return q, qdot, jnp.min(factor.pivots)

    q, qdot = state
    q, qdot, pivot = jax.lax.fori_loop(0, iterations, iteration, (q, qdot, jnp.zeros((), q.dtype)))
    return jax.tree.map(lambda x: checkpoint_name(x, "settled_state"), Phase(q, qdot)), pivot


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _settle(iterations: int, params: RobotParams, state: Phase) -> tuple[Phase, Array]:
    """`state` (9,) moved onto `Phi = 0` and its rates onto `Phi_q qdot = 0`, both in the
    metric of `M` (`iterations` >= 1 Gauss-Newton steps; the rates are projected at the
    positions before the last step, which the steps before it have converged), and the
    smallest Cholesky pivot of `Phi_q M^-1 Phi_q^T` at those positions.

    Differentiated as the projection it converges to (implicit differentiation): the
    tangent keeps `Phi` and `Phi_q qdot` at zero, moving along `range(M^-1 Phi_q^T)`. Terms
    in the residuals the step removed (`Phi` and `Phi_q qdot` before it, the integrator's
    drift) are left out.
    """
    return _settled(iterations, params, state)


@_settle.defjvp
def _settle_jvp(iterations, primals, tangents):
    params, state = primals
    dparams, dstate = tangents
    settled, pivot = _settled(iterations, params, state)
    q, qdot = settled
    blocks = _blocks(params, q)
    factor = _block_cholesky(_schur(blocks))
    # J dq* + Phi_p dp = 0 with M (dq* - dq) in range(J^T)
    dphi = jax.jvp(bodies.constraints, (params, q), (dparams, dstate.position))[1]
    dq = _corrected(blocks, factor, dstate.position, dphi)
    # J dv* + d(J) v* = 0 with M (dv* - dv) in range(J^T)
    dclosure = jax.jvp(
        lambda p, q: _jacobian_times(_blocks(p, q), qdot), (params, q), (dparams, dq)
    )[1]
    violation = _jacobian_times(blocks, dstate.velocity) + dclosure
    dqdot = _corrected(blocks, factor, dstate.velocity, violation)
    return (settled, pivot), (Phase(dq, dqdot), jnp.zeros_like(pivot))


@jax.jit  # traced once for the status of a rollout's first state, steps and samples
def _min_pivot(s: Array) -> Array:
    """Smallest diagonal entry of the Cholesky factor of `s` (3, 2, 3, 2) (NaN where not SPD)."""
    return jnp.min(_block_cholesky(s).pivots)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ConstrainedModel(Model):
    """Full closed-chain dynamics in redundant coordinates with loop-closure constraints.

    Attributes:
      baumgarte: `(alpha, beta)` stabilization gains [1/s] (static); 0 leaves drift to
        the projection after each step.
      projection_iterations: Gauss-Newton iterations of the projection (static, >= 1).
      pivot_threshold: smallest Cholesky pivot of `Phi_q M^-1 Phi_q^T` below which the
        state is reported `CONSTRAINT_SINGULAR` (static).
    """

    baumgarte: tuple[float, float] = dataclasses.field(
        default=(0.0, 0.0), metadata=dict(static=True)
    )
    projection_iterations: int = dataclasses.field(default=2, metadata=dict(static=True))
    pivot_threshold: float = dataclasses.field(default=1e-9, metadata=dict(static=True))

    def __post_init__(self):
        if not (isinstance(self.projection_iterations, int) and self.projection_iterations >= 1):
            raise ValueError(
                f"projection_iterations={self.projection_iterations!r}: give an integer >= 1 "
                "(each iteration factors the Schur complement the status is read from)"
            )

    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        """`Phase(q (9,), qdot (9,))` assembled at the pose by inverse kinematics.

        The chains take the configured working modes; `q = (theta, psi, X)` [rad, rad,
        (m, m, rad)] and `qdot` the rates that keep them closed.
        """
        a = reduced.assemble(params, jnp.asarray(pose), jnp.asarray(pose_rate))
        return Phase(a.q, a.qdot)

    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        """`Phase(qdot, qddot)` (9,) each, `qddot` from the constrained equations of motion.

        `tau` (3,) [N m] acts on `theta`; the loop-closure forces follow from the
        multipliers of the module docstring's system.
        """
        return Phase(
            state.velocity,
            _accelerations(self.baumgarte, params, state.position, state.velocity, tau),
        )

    def observe(self, params: RobotParams, state: Phase) -> Observation:
        """The `theta` and `X` parts of `q` and `qdot` (no computation)."""
        q, qdot = state
        return Observation(q[:3], qdot[:3], q[6:], qdot[6:])

    def energy(self, params: RobotParams, state: Phase) -> Array:
        """`qdot^T M qdot / 2 + V(q)` () [J]."""
        q, qdot = state
        return bodies.kinetic_energy(params, q, qdot) + bodies.potential_energy(params, q)

    def project(self, params: RobotParams, state: Phase) -> Phase:
        """The state moved onto `Phi = 0` and its rates onto `Phi_q qdot = 0` (see `settle`)."""
        return self.settle(params, state)[0]

    def settle(self, params: RobotParams, state: Phase) -> tuple[Phase, Array]:
        """`(project(state), status)` from one loop of Gauss-Newton steps.

        `projection_iterations` steps in the metric of `M`; the status is read from
        the smallest Cholesky pivot of the last factor.
        """
        # reverse mode stores the settled state and recomputes from it what the tangent
        # needs, not the Gauss-Newton iterations (faster than storing it all)
        settle = jax.checkpoint(
            functools.partial(_settle, self.projection_iterations),
            policy=jax.checkpoint_policies.save_only_these_names("settled_state"),
        )
        settled, pivot = settle(params, state)
        return settled, self._status_of(pivot)

    def status(self, params: RobotParams, state: Phase) -> Array:
        """() int32 status: `CONSTRAINT_SINGULAR` or `OK`.

        `CONSTRAINT_SINGULAR` where the smallest Cholesky pivot of `Phi_q M^-1 Phi_q^T`
        is not above `pivot_threshold`.
        """
        return self._status_of(_min_pivot(_schur(_blocks(params, state.position))))

    def _status_of(self, pivot: Array) -> Array:
        return jnp.where(pivot > self.pivot_threshold, OK, CONSTRAINT_SINGULAR).astype(jnp.int32)

    def diagnostics(
        self, params: RobotParams, state: Phase, status: Array | None = None
    ) -> Diagnostics:
        """`Diagnostics` of the configuration `q` (see `Model.diagnostics`)."""
        status = self.status(params, state) if status is None else status
        return configuration_diagnostics(params, state.position, status)

    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        """`tau_x = Jx^T Jq^-1 tau` (3,) at the observed configuration."""
        return platform_wrench(params.geometry, observation.pose, observation.theta, tau)

    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        """`tau = M_theta thetaddot + b_theta` (3,) [N m] at the observed configuration.

        From the task-space terms of `rrr3jax.dynamics.reduced`, the distal angles
        recomputed from the observed pose and joint angles.
        """
        return reduced.torque_for_joint_acceleration(
            self._terms(params, observation), joint_acceleration
        )

    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        """`tau = J^-T (M_X Xddot + b_X)` (3,) [N m] at the observed configuration."""
        return reduced.torque_for_pose_acceleration(
            self._terms(params, observation), pose_acceleration
        )

    def _terms(self, params: RobotParams, observation: Observation) -> reduced.TaskTerms:
        psi = distal_angles(params.geometry, observation.pose, observation.theta)
        return reduced.task_terms(
            params, observation.theta, psi, observation.pose, observation.pose_rate
        )
