"""Identification layer: the inverse dynamics, linear in the inertia, `tau = Y(q, qdot, qddot) pi`.

Full model. The rigid-body terms (`rrr3jax.dynamics.bodies`) depend on the
inertia only through the chain coefficients of `bodies.chain_inertia`, the
platform's mass and inertia and the joint damping. Per chain i

    proximal_i        a = rotor + J1 + m1 r1^2 + m2 l1^2   [kg m^2]
    distal_i          b = J2 + m2 r2^2                     [kg m^2]
    proximal_moment_i   m1 r1 + m2 l1                      [kg m]
    distal_moment_i     m2 r2                              [kg m]

and the coupling `c = m2 l1 r2 = l1 * distal_moment` is not a parameter of its
own. With `platform_inertia`, `damping_i` and `platform_mass`: 17 linear
parameters `pi`. `params_from_linear` realizes any `pi` as a `RobotParams`
(COMs at the far joints, no proximal inertia), linearly, so the regressor is
`jax.jacfwd` of the model's own joint-space inverse dynamics and `Y pi` is that
torque exactly.

Paper model (reading eq31): `tau = D_q qddot - J^T (m_p gravity, 0)`, linear in
`(rotor_1..3, platform_mass)`; `I_zz` does not enter it. Reading eq32_34 is not
linear in the parameters (it multiplies `D_q` by `D`) and has no regressor.

Not all of `pi` is identifiable from joint torques: the stacked regressor
loses rank. `identifiability` finds the rank and the null space (SVD) and
regroups `pi` into base parameters, combinations `beta = P pi` with
`tau = Y_base beta`, keeping the parameters in the order of `pi` and folding
later dependent ones into earlier ones. For canonical-1 the platform mass is
the one folded: a third of it moves to each platform joint `C_i`, where it is
indistinguishable from distal-link mass.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax.dynamics.base import Observation
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.robots.params import RobotParams

_CHAIN_FIELDS = ("proximal", "distal", "proximal_moment", "distal_moment")
FULL_NAMES: tuple[str, ...] = (
    *(f"{field}_{i}" for field in _CHAIN_FIELDS for i in (1, 2, 3)),
    "platform_inertia",
    *(f"damping_{i}" for i in (1, 2, 3)),
    "platform_mass",
)
PAPER_NAMES: tuple[str, ...] = ("rotor_1", "rotor_2", "rotor_3", "platform_mass")


def is_paper(model) -> bool:
    """Whether `model` is the paper's constant-Jacobian model."""
    return isinstance(model, PaperModel)


def linear_names(model) -> tuple[str, ...]:
    """Names of the linear parameters `pi` of `model`.

    Raises:
      ValueError: for the paper model's eq32_34 reading, which is not linear.
    """
    if is_paper(model):
        if model.reading != "eq31":
            raise ValueError(
                f"the paper model's reading {model.reading!r} is not linear in the inertial "
                'parameters: use reading = "eq31" for least squares, or a gradient estimator'
            )
        return PAPER_NAMES
    return FULL_NAMES


def linear_parameters(model, params: RobotParams) -> Array:
    """`pi` of `params` (see the module docstring), (17,) full or (4,) paper."""
    linear_names(model)
    i = params.inertia
    if is_paper(model):
        return jnp.concatenate([i.rotor, i.platform_mass[None]])
    g = params.geometry
    l1, l2 = g.proximal_length, g.distal_length
    r1, r2 = i.proximal_com * l1, i.distal_com * l2
    return jnp.concatenate(
        [
            i.rotor + i.proximal_inertia + i.proximal_mass * r1**2 + i.distal_mass * l1**2,
            i.distal_inertia + i.distal_mass * r2**2,
            i.proximal_mass * r1 + i.distal_mass * l1,
            i.distal_mass * r2,
            i.platform_inertia[None],
            i.joint_damping,
            i.platform_mass[None],
        ]
    )


def params_from_linear(model, linear: Array, params: RobotParams) -> RobotParams:
    """`params` with an inertia whose linear parameters are `linear`; linear in `linear`.

    The realization puts both COMs at the far joints (`B_i`, `C_i`) and gives the
    proximal link no inertia of its own; masses and inertias may come out
    negative, which the dynamics do not mind.
    """
    linear_names(model)
    i = params.inertia
    if is_paper(model):
        return params._replace(inertia=i._replace(rotor=linear[:3], platform_mass=linear[3]))
    g = params.geometry
    l1, l2 = g.proximal_length, g.distal_length
    proximal, distal = linear[0:3], linear[3:6]
    proximal_moment, distal_moment = linear[6:9], linear[9:12]
    distal_mass = distal_moment / l2
    ones = jnp.ones_like(l1)
    inertia = i._replace(
        rotor=proximal - proximal_moment * l1,
        proximal_mass=proximal_moment / l1 - distal_mass,
        proximal_com=ones,
        proximal_inertia=jnp.zeros_like(l1),
        distal_mass=distal_mass,
        distal_com=ones,
        distal_inertia=distal - distal_moment * l2,
        platform_inertia=linear[12],
        joint_damping=linear[13:16],
        platform_mass=linear[16],
    )
    return params._replace(inertia=inertia)


def regressor(
    model, params: RobotParams, observation: Observation, joint_acceleration: Array
) -> Array:
    """`Y` (3, p) at one sample: `model.inverse_dynamics(...) = Y @ pi` for every `pi`.

    Args:
      model: the dynamics model (its `inverse_dynamics` is differentiated).
      params: geometry and gravity; the inertia is not used.
      observation: the state, as the model's `observe` gives it.
      joint_acceleration: (3,) `thetaddot` [rad/s^2].
    """

    def torque(linear):
        return model.inverse_dynamics(
            params_from_linear(model, linear, params), observation, joint_acceleration
        )

    zero = jnp.zeros(len(linear_names(model)), params.gravity.dtype)
    return jax.jacfwd(torque)(zero)


def stacked_regressor(
    model, params: RobotParams, observations: Observation, joint_accelerations: Array
) -> Array:
    """`Y` of N samples stacked (3 N, p), rows ordered sample-major (sample 0 joints 1-3, ...)."""
    per_sample = jax.vmap(regressor, in_axes=(None, None, 0, 0))(
        model, params, observations, joint_accelerations
    )
    return per_sample.reshape(-1, per_sample.shape[-1])


class Identifiability(NamedTuple):
    """Which combinations of the linear parameters a stacked regressor determines.

    Attributes:
      names: (p,) names of the linear parameters `pi`.
      rank: number of identifiable combinations (base parameters).
      singular_values: (p,) of the column-normalized stacked regressor, descending.
      null_space: (p, p - rank) unit vectors `n` (in units of `pi`) with `Y n = 0`.
      independent: (rank,) indices of `pi` kept as base parameters.
      dependent: (p - rank,) indices folded into them.
      base_matrix: (rank, p) `P`: the base parameters are `beta = P pi`.
      base_names: (rank,) names of the base parameters: the kept parameter's,
        with a `'` where something was folded into it.
      expressions: (rank,) `beta_j` in words, e.g. `proximal_1 + 0.0533333 platform_mass`.
    """

    names: tuple[str, ...]
    rank: int
    singular_values: np.ndarray
    null_space: np.ndarray
    independent: np.ndarray
    dependent: np.ndarray
    base_matrix: np.ndarray
    base_names: tuple[str, ...]
    expressions: tuple[str, ...]

    def base(self, linear) -> np.ndarray:
        """`beta = P pi` for one (p,) or a batch (..., p) of linear parameters."""
        return np.asarray(linear) @ self.base_matrix.T


def identifiability(
    stacked: np.ndarray, names: tuple[str, ...], tolerance: float = 1e-8
) -> Identifiability:
    """Rank, null space and base parameters of a stacked regressor (3 N, p).

    Columns are normalized first (the parameters have different units); a column
    is dependent where its distance from the span of the earlier kept columns is
    below `tolerance` (relative); a column of zeros is dependent.

    Args:
      stacked: (3 N, p) the stacked regressor.
      names: (p,) names of the linear parameters.
      tolerance: relative threshold of the rank decision.

    Raises:
      ValueError: for a regressor without rows or whose columns do not match `names`.
    """
    y = np.asarray(stacked, float)
    if y.ndim != 2 or y.shape[0] == 0 or y.shape[1] != len(names):
        raise ValueError(f"the stacked regressor must be (3 N, {len(names)}), got {y.shape}")
    norms = np.linalg.norm(y, axis=0)
    scale = np.where(norms > 0, norms, 1.0)
    unit = y / scale
    singular_values = np.linalg.svd(unit, compute_uv=False)
    kept: list[int] = []
    basis = np.zeros((y.shape[0], 0))
    for j in range(y.shape[1]):
        column = unit[:, j]
        residual = column - basis @ (basis.T @ column)
        residual = residual - basis @ (basis.T @ residual)  # re-orthogonalize
        size = np.linalg.norm(residual)
        if norms[j] > 0 and size > tolerance:
            kept.append(j)
            basis = np.concatenate([basis, (residual / size)[:, None]], 1)
    independent = np.asarray(kept, int)
    dependent = np.asarray([j for j in range(y.shape[1]) if j not in kept], int)
    fold, *_ = np.linalg.lstsq(y[:, independent], y[:, dependent], rcond=None)
    base_matrix = np.zeros((len(kept), y.shape[1]))
    base_matrix[np.arange(len(kept)), independent] = 1.0
    base_matrix[:, dependent] = fold
    null_space = np.zeros((y.shape[1], len(dependent)))
    null_space[dependent, np.arange(len(dependent))] = 1.0
    null_space[independent] = -fold
    null_space /= np.linalg.norm(null_space, axis=0, keepdims=True)
    base_names, expressions = [], []
    for row, j in enumerate(independent):
        terms = [
            f"{'+' if fold[row, d] > 0 else '-'} {abs(fold[row, d]):.6g} {names[k]}"
            for d, k in enumerate(dependent)
            if abs(fold[row, d]) > 1e-9 * max(1.0, np.max(np.abs(fold[row])))
        ]
        base_names.append(names[j] + ("'" if terms else ""))
        expressions.append(" ".join([names[j], *terms]))
    return Identifiability(
        names=tuple(names),
        rank=len(kept),
        singular_values=singular_values,
        null_space=null_space,
        independent=independent,
        dependent=dependent,
        base_matrix=base_matrix,
        base_names=tuple(base_names),
        expressions=tuple(expressions),
    )
