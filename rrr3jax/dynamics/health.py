"""Dynamics layer: diagnostics of a full-model configuration: margins, modes, closure."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import det3
from rrr3jax.dynamics import bodies
from rrr3jax.dynamics.base import NON_FINITE, Diagnostics
from rrr3jax.kinematics.ik import working_modes_of
from rrr3jax.kinematics.jacobians import jacobian_x
from rrr3jax.kinematics.singularity import type_ii_margin
from rrr3jax.robots.params import RobotParams


def configuration_diagnostics(params: RobotParams, q: Array, status: Array) -> Diagnostics:
    """`Diagnostics` of a configuration `q = (theta, psi, X)` (9,) with a known `status`."""
    theta, psi, pose = bodies.split(q)
    geometry = params.geometry
    closure = jnp.max(jnp.abs(bodies.constraints(params, q)))
    status = jnp.where(jnp.all(jnp.isfinite(q)), status, NON_FINITE).astype(jnp.int32)
    return Diagnostics(
        type_i_margin=jnp.min(jnp.abs(jnp.sin(psi - theta))),
        type_ii_margin=type_ii_margin(geometry, pose, theta),
        working_modes=working_modes_of(geometry, pose, theta),
        assembly_sign=jnp.sign(det3(jacobian_x(geometry, pose, theta))),
        closure=closure,
        status=status,
    )
