"""Identification layer: equation error, the inverse dynamics matched to the measured torques.

At each sample the model's joint-space inverse dynamics
(`reduced.torque_for_joint_acceleration` through `model.inverse_dynamics`)
is evaluated at the measured `theta`, `thetadot` and `thetaddot` (the latter
differentiated from the data where not measured) and compared with the
measured torque. The residuals are linear in the base parameters but not in
the physical parametrization `u`, so they are minimized by L-BFGS; with exact
derivatives, noiseless data are fitted exactly.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.identification.optimize import Solution, minimize
from rrr3jax.identification.physical import Parametrization
from rrr3jax.identification.samples import Samples


def torques(model, params, samples: Samples) -> Array:
    """The model's inverse-dynamics torques (N, 3) [N m] along the measured motion.

    Args:
      model: the dynamics model.
      params: the robot whose inertia is evaluated.
      samples: the prepared trajectory (its observations and accelerations).
    """
    return jax.vmap(model.inverse_dynamics, in_axes=(None, 0, 0))(
        params, samples.observation, samples.theta_accel
    )


def residuals(
    model, parametrization: Parametrization, samples: Samples, tau_sigma: Array, u: Array
) -> Array:
    """`weight (ID(u) - tau) / sigma_tau` (3 N,), sample-major (see `Samples.weight`).

    Args:
      model: the dynamics model.
      parametrization: maps `u` to the robot.
      samples: the prepared trajectory.
      tau_sigma: () or (3,) torque noise standard deviation [N m].
      u: (n,) the parametrization's variables.
    """
    predicted = torques(model, parametrization.params(u), samples)
    return jnp.ravel(samples.weight[:, None] * (predicted - samples.tau) / tau_sigma)


@functools.partial(jax.jit, static_argnames=("max_iterations",))
def solve(
    model,
    parametrization: Parametrization,
    samples: Samples,
    tau_sigma: Array,
    u0: Array,
    scale: Array | None = None,
    max_iterations: int = 400,
) -> Solution:
    """Minimizes the equation error by L-BFGS from `u0` (n,); pure, so it vmaps over datasets.

    Arguments as for `residuals`; `scale` (n,) preconditions (see `optimize.minimize`),
    `max_iterations` is static.

    Returns:
      The `Solution`, its `x` the estimate of `u`.
    """
    return minimize(
        functools.partial(residuals, model, parametrization, samples, tau_sigma),
        u0,
        scale,
        max_iterations=max_iterations,
    )


@jax.jit
def jacobian(model, parametrization: Parametrization, samples: Samples, tau_sigma, u) -> Array:
    """`d residuals / d u` (3 N, n) at `u` (n,), for the Fisher information.

    Arguments as for `residuals`.
    """
    return jax.jacfwd(functools.partial(residuals, model, parametrization, samples, tau_sigma))(u)
