"""Identification layer: the linear least-squares baseline, `tau = Y_base beta` in closed form.

The stacked regressor of the measured motion (see `regressor`) is reduced to
its independent columns, which determine the base parameters `beta`; their
least-squares estimate, its covariance `sigma^2 (Y_b^T Y_b)^-1` and the
identifiability report come out together.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from rrr3jax.identification.regressor import (
    Identifiability,
    identifiability,
    linear_names,
    stacked_regressor,
)
from rrr3jax.identification.samples import Samples
from rrr3jax.robots.params import RobotParams

_stacked = jax.jit(stacked_regressor)


class LeastSquares(NamedTuple):
    """A least-squares estimate of the base parameters.

    Attributes:
      identifiability: rank, null space and base parameters of the data's regressor.
      base: (r,) estimated base parameters `beta`.
      covariance: (r, r) `sigma^2 (Y_b^T Y_b)^-1`, sigma the torque noise (given, or
        estimated from the residuals).
      standard_errors: (r,) square roots of its diagonal.
      residual_rms: () RMS torque residual [N m].
      condition_number: () of the column-normalized base regressor.
    """

    identifiability: Identifiability
    base: np.ndarray
    covariance: np.ndarray
    standard_errors: np.ndarray
    residual_rms: float
    condition_number: float


def regressor_of(model, params: RobotParams, samples: Samples) -> np.ndarray:
    """The stacked regressor (3 N, p) of the samples' motion (every sample), in float64."""
    return np.asarray(_stacked(model, params, samples.observation, samples.theta_accel), np.float64)


def solve_base(stacked: np.ndarray, tau: np.ndarray, independent: np.ndarray) -> np.ndarray:
    """Base parameters `beta` (r,) minimizing `|tau - Y[:, independent] beta|`.

    The columns are scaled to unit norm for the solve (conditioning), the result back.

    Args:
      stacked: (3 N, p) stacked regressor `Y`.
      tau: (3 N,) torques [N m], sample-major.
      independent: (r,) the columns kept (`Identifiability.independent`).
    """
    columns = stacked[:, independent]
    norms = np.linalg.norm(columns, axis=0)
    solution, *_ = np.linalg.lstsq(columns / norms, tau, rcond=None)
    return solution / norms


def least_squares(
    model,
    params: RobotParams,
    samples: Samples,
    tau_sigma: float | None = None,
    tolerance: float = 1e-8,
) -> LeastSquares:
    """Least-squares base parameters of `model` from `samples` (measured torques needed).

    Args:
      model: the dynamics model (full, or paper with reading eq31).
      params: geometry and gravity (the inertia is not used).
      samples: the prepared trajectory.
      tau_sigma: torque noise standard deviation [N m] for the covariance; None
        estimates it from the residuals.
      tolerance: relative threshold of the rank decision (see `identifiability`).
    """
    names = linear_names(model)
    rows = np.repeat(np.asarray(samples.weight) > 0, 3)  # the ends of smoothed records out
    stacked = regressor_of(model, params, samples)[rows]
    report = identifiability(stacked, names, tolerance)
    tau = np.ravel(np.asarray(samples.tau, np.float64))[rows]
    base = solve_base(stacked, tau, report.independent)
    columns = stacked[:, report.independent]
    residual = tau - columns @ base
    dof = max(tau.size - report.rank, 1)
    variance = tau_sigma**2 if tau_sigma else float(residual @ residual) / dof
    norms = np.linalg.norm(columns, axis=0)
    unit = columns / norms
    covariance = variance * np.linalg.inv(unit.T @ unit) / np.outer(norms, norms)
    singular = np.linalg.svd(unit, compute_uv=False)
    return LeastSquares(
        identifiability=report,
        base=base,
        covariance=covariance,
        standard_errors=np.sqrt(np.diag(covariance)),
        residual_rms=float(np.sqrt(np.mean(residual**2))),
        condition_number=float(singular[0] / singular[-1]),
    )
