"""Identification layer: estimates over many noisy copies of one trajectory, and their spread.

Errors, spread and Fisher intervals over the copies.

The copies are prepared one by one (differentiation is NumPy/SciPy), stacked,
and the least-squares regressor and the equation-error L-BFGS are vmapped over
them; the output error, whose Jacobian is compiled for one dataset, loops.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.identification import equation_error
from rrr3jax.identification.api import DEFAULT_SIGMA, Identification, base_parameters, identify
from rrr3jax.identification.data import Measurements, Noise, add_noise, smoothing_penalties
from rrr3jax.identification.least_squares import solve_base
from rrr3jax.identification.optimize import fisher, jacobi_scale, propagate, standard_errors
from rrr3jax.identification.options import IdentifyOptions
from rrr3jax.identification.regressor import linear_parameters, stacked_regressor
from rrr3jax.identification.samples import prepare
from rrr3jax.robots.params import RobotParams
from rrr3jax.simulation import Simulation

_batched_regressor = jax.jit(jax.vmap(stacked_regressor, in_axes=(None, None, 0, 0)))
_batched_equation_error = jax.vmap(equation_error.solve, in_axes=(None, None, 0, None, None, None))
_batched_jacobian = jax.vmap(equation_error.jacobian, in_axes=(None, None, 0, None, 0))
_batched_residuals = jax.jit(jax.vmap(equation_error.residuals, in_axes=(None, None, 0, None, 0)))
STUDY_OPTIONS = IdentifyOptions(estimators=("least_squares", "equation_error"), smoothing=None)
"""`noise_study`'s default: least squares and equation error, smoothing chosen for the noise."""


class Study(NamedTuple):
    """One estimator over K noisy datasets.

    Attributes:
      method: the estimator.
      names: (r,) base parameter names.
      truth: (r,) true base parameters.
      estimates: (K, r) the estimates.
      standard_errors: (K, r) Fisher standard errors of each.
    """

    method: str
    names: tuple[str, ...]
    truth: np.ndarray
    estimates: np.ndarray
    standard_errors: np.ndarray

    @property
    def relative_error(self) -> np.ndarray:
        """(K, r) `(estimate - truth) / |truth|`."""
        return (self.estimates - self.truth) / np.abs(self.truth)

    @property
    def z_scores(self) -> np.ndarray:
        """(K, r) `(estimate - truth) / standard error`."""
        return (self.estimates - self.truth) / self.standard_errors

    def coverage(self, k: float = 2.0) -> float:
        """Fraction () of (dataset, parameter) pairs with the truth within `k` standard errors."""
        return float(np.mean(np.abs(self.z_scores) <= k))

    def markdown(self) -> str:
        """A markdown table: per base parameter, the relative error and its predicted spread.

        The mean and spread of the relative error, the spread the Fisher information
        predicts, and above the table the 2- and 3-sigma coverage.
        """
        rel = self.relative_error
        predicted = np.mean(self.standard_errors, 0) / np.abs(self.truth)
        lines = [
            f"**{self.method}** over {self.estimates.shape[0]} datasets: "
            f"{100 * self.coverage(2):.0f} % of truths within 2 sigma, "
            f"{100 * self.coverage(3):.0f} % within 3 sigma",
            "",
            "| base parameter | true | mean rel. error | std rel. error | Fisher sigma (rel.) |",
            "|---|---|---|---|---|",
        ]
        for k, name in enumerate(self.names):
            lines.append(
                f"| `{name}` | {self.truth[k]:.6g} | {np.mean(rel[:, k]):+.2e} | "
                f"{np.std(rel[:, k], ddof=1):.2e} | {predicted[k]:.2e} |"
            )
        return "\n".join(lines)


def _stack(items):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *items)


def noise_study(
    sim: Simulation,
    clean: Measurements,
    truth: RobotParams,
    noise: Noise,
    count: int,
    options: IdentifyOptions = STUDY_OPTIONS,
    *,
    seed: int = 0,
    reference: Identification | None = None,
    output_error_records: int | None = None,
) -> dict[str, Study]:
    """Repeats the estimators over `count` noisy copies of `clean`.

    Args:
      sim: the robot and model, as for `identify`.
      clean: the noiseless trajectory; `noise` is added to each copy.
      truth: the robot that made `clean`, for the errors.
      noise: measurement noise standard deviations, also the residual weights (it
        replaces `options.noise`).
      count: the number of noisy copies.
      options: `options.estimators` run on every copy; `options.derivative` and
        `options.smoothing` differentiate the noisy angles: with smoothing None
        (the default here) a smoothing spline whose penalty per joint is chosen by
        generalized cross-validation, once for all copies from the first where the
        rates are not measured, else per copy; with exact angles (no angle or rate
        noise) the splines interpolate. The other options are `identify`'s for the
        output error.
      seed: of the NumPy generator the noise is drawn from.
      reference: an `identify` result on `clean` (made here if not given: least
        squares on `clean` with the other options): its identifiability and
        parametrization are reused.
      output_error_records: run the output error on the first this many copies only.

    Returns:
      `{estimator name: Study}`.
    """
    model, prior = sim.model, sim.params
    estimators, derivative, smoothing = options.estimators, options.derivative, options.smoothing
    if reference is None:
        on_clean = options.replace(
            estimators=("least_squares",), noise=Noise(), derivative="spline", smoothing=0.0
        )
        reference = identify(sim, clean, on_clean)
    report, param = reference.identifiability, reference.parametrization
    true_base = base_parameters(model, report, param, truth)
    names = reference.base_names()
    rng = np.random.default_rng(seed)
    copies = [add_noise(clean, noise, rng) for _ in range(count)]
    if not (noise.theta or noise.theta_rate):
        smoothing = 0.0  # the angles are exact: interpolate
    elif smoothing is None and clean.theta_rate is None and derivative == "spline":
        # one GCV penalty per joint, from the first copy, for every copy
        smoothing = smoothing_penalties(copies[0].t, copies[0].theta)
    guess = sim.initial.pose
    batch = _stack(
        [prepare(model, prior, c, guess, method=derivative, smoothing=smoothing) for c in copies]
    )
    weights = noise._replace(
        **{
            k: v if v > 0 else d
            for (k, v), d in zip(noise._asdict().items(), DEFAULT_SIGMA, strict=True)
        }
    )
    tau_known = noise.tau > 0 and noise.theta == 0 and noise.theta_rate == 0
    results = {}
    if "least_squares" in estimators:
        stacked = np.asarray(
            _batched_regressor(model, prior, batch.observation, batch.theta_accel), np.float64
        )
        taus = np.asarray(batch.tau, np.float64).reshape(count, -1)
        rows = np.repeat(np.asarray(batch.weight) > 0, 3, axis=1)  # smoothed ends out
        estimates, errors = [], []
        for y, tau, keep in zip(stacked, taus, rows, strict=True):
            y, tau = y[keep], tau[keep]
            base = solve_base(y, tau, report.independent)
            columns = y[:, report.independent]
            residual = tau - columns @ base
            variance = noise.tau**2 if tau_known else residual @ residual / (tau.size - report.rank)
            info = fisher(columns, residual, True)
            estimates.append(base)
            errors.append(np.sqrt(variance * np.diag(info.covariance)))
        results["least_squares"] = Study(
            "least_squares", names, true_base, np.array(estimates), np.array(errors)
        )
    if "equation_error" in estimators:
        tau_sigma = jnp.asarray(weights.tau, prior.gravity.dtype)
        u0 = jnp.zeros(param.size, prior.gravity.dtype)
        first = jax.tree_util.tree_map(lambda x: x[0], batch)
        scale = jacobi_scale(equation_error.jacobian(model, param, first, tau_sigma, u0))
        solutions = _batched_equation_error(model, param, batch, tau_sigma, u0, scale)
        jacobians = np.asarray(_batched_jacobian(model, param, batch, tau_sigma, solutions.x))
        residuals = np.asarray(_batched_residuals(model, param, batch, tau_sigma, solutions.x))
        base_of = _base_map(model, report, param)
        estimates, errors = [], []
        for u, j, r in zip(np.asarray(solutions.x), jacobians, residuals, strict=True):
            info = fisher(j, r, tau_known)
            g = np.asarray(jax.jacfwd(base_of)(jnp.asarray(u)))
            estimates.append(np.asarray(base_of(jnp.asarray(u))))
            errors.append(standard_errors(propagate(info.covariance, g)))
        results["equation_error"] = Study(
            "equation_error", names, true_base, np.array(estimates), np.array(errors)
        )
    if "output_error" in estimators:
        runs = copies[: output_error_records or count]
        estimates, errors = [], []
        fitting = options.replace(
            estimators=("equation_error", "output_error"), noise=noise, smoothing=smoothing
        )
        for copy in runs:
            fitted = identify(sim, copy, fitting)
            estimate = fitted.estimates["output_error"]
            estimates.append(estimate.base)
            errors.append(estimate.base_standard_errors)
        results["output_error"] = Study(
            "output_error", names, true_base, np.array(estimates), np.array(errors)
        )
    return results


def _base_map(model, report, param):
    if report is None:
        return param.values
    matrix = jnp.asarray(report.base_matrix)
    return lambda u: matrix @ linear_parameters(model, param.params(u))
