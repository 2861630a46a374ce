"""`identify`: every estimator on one trajectory, with identifiability and confidence intervals."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.config import Config
from rrr3jax.identify import equation_error, output_error
from rrr3jax.identify.data import Measurements, Noise, validate_measurements
from rrr3jax.identify.least_squares import LeastSquares, least_squares
from rrr3jax.identify.optimize import fisher, jacobi_scale, propagate, standard_errors
from rrr3jax.identify.physical import Parametrization, parametrization, unidentified
from rrr3jax.identify.regressor import (
    Identifiability,
    identifiability,
    is_paper,
    linear_names,
    linear_parameters,
)
from rrr3jax.identify.samples import Samples, prepare
from rrr3jax.params import RobotParams

ESTIMATORS = ("least_squares", "equation_error", "output_error")
"""The estimators `identify` runs, in this order by default."""
DEFAULT_SIGMA = Noise(theta=1e-4, theta_rate=1e-3, tau=1e-2)
"""Residual weights where the noise of a channel is not given [rad, rad/s, N m]."""


class Estimate(NamedTuple):
    """One estimator's result.

    Attributes:
      method: "least_squares", "equation_error" or "output_error".
      names: (n,) estimated quantities: the free physical parameters (gradient
        estimators) or the base parameters (least squares).
      values: (n,) their estimates. standard_errors: (n,) from the Fisher information.
      params: the estimated robot (None for least squares).
      base: (r,) base parameters `beta` (see `Identifiability`), or the values
        where the model has no linear structure.
      base_standard_errors: (r,). base_covariance: (r, r).
      loss: () final `sum(r^2) / 2` of the weighted residuals.
      iterations: () optimizer iterations (0 for least squares).
      gradient_norm: () of the relative loss at the end.
      residual_variance: () 1 where the noise was given, else the reduced chi-square.
      seconds: () wall time (compilation included).
    """

    method: str
    names: tuple[str, ...]
    values: np.ndarray
    standard_errors: np.ndarray
    params: RobotParams | None
    base: np.ndarray
    base_standard_errors: np.ndarray
    base_covariance: np.ndarray
    loss: float
    iterations: int
    gradient_norm: float
    residual_variance: float
    seconds: float


class Identification(NamedTuple):
    """Everything `identify` found.

    Attributes:
      model: the dynamics model identified.
      samples: the prepared trajectory.
      identifiability: rank and base parameters (None for the paper model's eq32_34).
      parametrization: the free physical parameters of the gradient estimators.
      estimates: estimator name -> `Estimate`, in the order run.
      least_squares: the full least-squares result (None if not run).
      fit: estimator name -> (N, 3) joint angles the estimate reproduces
        (output error: the simulated segments; equation error: None).
    """

    model: object
    samples: Samples
    identifiability: Identifiability | None
    parametrization: Parametrization
    estimates: dict
    least_squares: LeastSquares | None
    fit: dict

    def base_of(self, params: RobotParams) -> np.ndarray:
        """Base parameters (r,) of a robot (e.g. the true one), comparable with `base`."""
        return base_parameters(self.model, self.identifiability, self.parametrization, params)

    def base_names(self) -> tuple[str, ...]:
        """Names of the base parameters."""
        if self.identifiability is None:
            return self.parametrization.names()
        return self.identifiability.base_names


def base_parameters(model, report, param: Parametrization, params: RobotParams) -> np.ndarray:
    """`beta = P pi(params)`, or the free values where there is no linear structure."""
    if report is None:
        return np.asarray(param.values(param.raw(params)))
    return report.base(np.asarray(linear_parameters(model, params)))


def _base_function(model, report, param):
    if report is None:
        return param.values
    matrix = jnp.asarray(report.base_matrix)
    return lambda u: matrix @ linear_parameters(model, param.params(u))


def _estimate(method, model, report, param, u, jac, residual, known, loss, iterations, gnorm, t0):
    info = fisher(jac, residual, known)
    n = param.size
    cov_u = info.covariance[:n, :n]
    g_values = np.asarray(jax.jacfwd(param.values)(u))
    g_base = np.asarray(jax.jacfwd(_base_function(model, report, param))(u))
    cov_base = propagate(cov_u, g_base)
    return Estimate(
        method=method,
        names=param.names(),
        values=np.asarray(param.values(u)),
        standard_errors=standard_errors(propagate(cov_u, g_values)),
        params=param.params(u),
        base=np.asarray(_base_function(model, report, param)(u)),
        base_standard_errors=standard_errors(cov_base),
        base_covariance=cov_base,
        loss=float(loss),
        iterations=int(iterations),
        gradient_norm=float(gnorm),
        residual_variance=info.residual_variance,
        seconds=time.perf_counter() - t0,
    )


def _sigma(noise: Noise | None) -> tuple[Noise, Noise]:
    """(weights, given): the weights in use and which noise levels were actually given."""
    given = noise or Noise()
    weights = Noise(*(g if g > 0 else d for g, d in zip(given, DEFAULT_SIGMA, strict=True)))
    return weights, given


def identify(
    config: Config,
    data: Measurements,
    *,
    estimators=ESTIMATORS,
    free=None,
    noise: Noise | None = None,
    derivative: str = "spline",
    smoothing=0.0,
    segment_duration: float = 0.1,
    substeps: int = 1,
    control: str = "continuous",
    replay_controller: bool = False,
    continuity_weight: float = 1.0,
    initial: RobotParams | None = None,
    warm_start: bool = True,
    max_iterations: int = 400,
    source: str = "<arrays>",
    csv_rows: bool = False,
    callback: Callable[[str, Estimate], None] | None = None,
) -> Identification:
    """Estimates the inertial parameters of `config`'s model from a trajectory.

    Args:
      config: the robot (geometry, gravity, working modes, prior inertia: the
        starting point and the value of every parameter not estimated), its
        model (full or paper) and, for `replay_controller`, its controller.
      data: the measured trajectory (validated again here).
      estimators: any of "least_squares" (linear, closed form), "equation_error"
        (inverse dynamics vs measured torque) and "output_error" (multiple
        shooting through the simulator).
      free: `Inertia` field names the gradient estimators estimate (default:
        `physical.default_free(model)`).
      noise: measurement noise standard deviations; where given (> 0), the
        residuals are weighted by them and the covariances use them; otherwise
        the noise level is estimated from the residuals.
      derivative, smoothing: how missing rates and accelerations are computed
        (`rrr3jax.identify.data.derivatives`).
      segment_duration: output-error segment length [s].
      substeps, control: output-error replay (see `output_error`).
      replay_controller: output error drives the model with the config's
        controller in closed loop instead of the measured torques.
      continuity_weight: weight of the multiple-shooting continuity penalties.
      initial: starting robot of the gradient estimators (default: the config's).
      warm_start: start the output error from the equation-error estimate when
        both run (each log-parametrized value clipped to within a factor 20 of
        the prior; the linear ones to 20 scales).
      max_iterations: L-BFGS iterations at most, per estimator.
      source: what the data came from, named in error messages (e.g. the CSV's path).
      csv_rows: error messages name CSV rows (the header is row 1) rather than
        sample indices.
      callback: called on the host after each estimator, in order, as
        `callback(method, estimate)`; None for none. Prints nothing itself.

    Returns:
      The `Identification`: the estimates, identifiability and fits.

    Raises:
      ValueError: for bad data (naming the row and column), an unknown estimator,
        torques missing where an estimator needs them, or free parameters the
        data cannot separate (naming the combination).
    """
    unknown = [e for e in estimators if e not in ESTIMATORS]
    if unknown or not estimators:
        raise ValueError(f"unknown estimator(s) {unknown}: choose from {', '.join(ESTIMATORS)}")
    data = validate_measurements(data, source, csv_rows)
    needs_torque = [e for e in estimators if e != "output_error" or not replay_controller]
    if data.tau is None and needs_torque:
        raise ValueError(
            f"{source}: no torque columns tau1..3, which {', '.join(needs_torque)} need; add "
            "them, or run output_error with the config's controller (replay_controller)"
        )
    from rrr3jax.problem import build_problem

    problem = build_problem(config, config.params.gravity.dtype)
    model, prior = problem.model, problem.params
    if "least_squares" in estimators:
        linear_names(model)  # raises where the model is not linear in its parameters
    samples = prepare(
        model, prior, data, problem.initial_pose, method=derivative, smoothing=smoothing,
        source=source, csv_rows=csv_rows,
    )  # fmt: skip
    weights, given = _sigma(noise)
    linear = not is_paper(model) or model.reading == "eq31"
    ls_known = given.tau > 0 and given.theta == 0 and given.theta_rate == 0
    lsq = least_squares(model, prior, samples, given.tau if ls_known else None) if linear else None
    report = lsq.identifiability if linear else None
    param = parametrization(model, prior, free)
    tau_sigma = jnp.asarray(weights.tau, prior.gravity.dtype)
    u0 = param.raw(initial) if initial is not None else jnp.zeros(param.size, prior.gravity.dtype)
    start_jacobian = equation_error.jacobian(model, param, samples, tau_sigma, u0)
    blind = unidentified(param.names(), start_jacobian)
    if blind:
        raise ValueError(
            f"{source}: the free parameters are not separately identifiable from these data: "
            f"{'; '.join(blind)} leaves the torques unchanged; fix one of each (pass fewer "
            "free fields) or excite the robot more"
        )
    estimates, fit = {}, {}
    rate_measured = data.theta_rate is not None
    for method in estimators:
        t0 = time.perf_counter()
        if method == "least_squares":
            rss = lsq.residual_rms**2 * samples.tau.size
            estimates[method] = Estimate(
                method=method,
                names=lsq.identifiability.base_names,
                values=lsq.base,
                standard_errors=lsq.standard_errors,
                params=None,
                base=lsq.base,
                base_standard_errors=lsq.standard_errors,
                base_covariance=lsq.covariance,
                loss=0.5 * rss / weights.tau**2,
                iterations=0,
                gradient_norm=0.0,
                residual_variance=1.0 if ls_known else rss / weights.tau**2 / max(
                    samples.tau.size - lsq.identifiability.rank, 1),
                seconds=time.perf_counter() - t0,
            )  # fmt: skip
        elif method == "equation_error":
            solution = equation_error.solve(
                model, param, samples, tau_sigma, u0, jacobi_scale(start_jacobian),
                max_iterations=max_iterations,
            )  # fmt: skip
            jac = equation_error.jacobian(model, param, samples, tau_sigma, solution.x)
            residual = equation_error.residuals(model, param, samples, tau_sigma, solution.x)
            known = given.tau > 0 and given.theta == 0 and given.theta_rate == 0
            estimates[method] = _estimate(
                method, model, report, param, solution.x, jac, residual, known, solution.loss,
                solution.iterations, solution.gradient_norm, t0,
            )  # fmt: skip
            fit[method] = None
        else:
            segment = max(1, round(segment_duration / float(np.median(np.diff(data.t)))))
            options = output_error.Options(segment, substeps, problem.integrator, control)
            shots = output_error.shooting(samples, segment, substeps, control, source)
            dtype = prior.gravity.dtype
            ow = output_error.Weights(
                jnp.asarray(weights.theta, dtype),
                jnp.asarray(weights.theta_rate, dtype),
                jnp.asarray(continuity_weight, dtype),
            )
            replay = None
            if replay_controller:
                replay = output_error.Replay(
                    problem.controller, prior, problem.gains, problem.reference,
                    problem.actuation.torque_limit,
                )  # fmt: skip
            start, first = u0, "parameters"
            if warm_start and "equation_error" in estimates:
                # Within a factor 20 of the prior: on noisy data the equation error can
                # drive a mass to its bound at zero, where the simulation degenerates.
                warm = param.raw(estimates["equation_error"].params)
                start, first = jnp.clip(warm, -np.log(20.0), np.log(20.0)), "states"
            z0 = jnp.concatenate([start, jnp.zeros(shots.theta.shape[0] * 6, dtype)])
            solution, residual, jac, theta = output_error.solve(
                model, param, shots, ow, z0, replay, options=options, first=first
            )
            known = (
                given.theta > 0 and (given.theta_rate > 0 or not rate_measured) and given.tau == 0
            )
            u = jnp.asarray(solution.x[: param.size])
            estimates[method] = _estimate(
                method, model, report, param, u, jac, residual, known, solution.loss,
                solution.iterations, solution.gradient_norm, t0,
            )  # fmt: skip
            fit[method] = np.concatenate(
                [np.asarray(theta[:, :-1]).reshape(-1, 3), np.asarray(theta[-1, -1:])]
            )
        if callback is not None:
            callback(method, estimates[method])
    return Identification(model, samples, report, param, estimates, lsq, fit)


def relative_errors(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """`|estimate - truth| / |truth|` per element."""
    truth = np.asarray(truth, float)
    return np.abs(np.asarray(estimate) - truth) / np.abs(truth)


def markdown_table(result: Identification, truth: RobotParams | None = None) -> str:
    """The base parameters of every estimate (and the truth), as a markdown table.

    Values are `estimate +- standard error`; with a truth, the relative error of
    each estimate follows in brackets.
    """
    names = result.base_names()
    expressions = (
        result.identifiability.expressions if result.identifiability is not None else names
    )
    true_base = result.base_of(truth) if truth is not None else None
    methods = list(result.estimates)
    header = ["base parameter", "combination"] + (["true"] if truth is not None else []) + methods
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for k, name in enumerate(names):
        row = [f"`{name}`", f"`{expressions[k]}`"]
        if true_base is not None:
            row.append(f"{true_base[k]:.6g}")
        for method in methods:
            est = result.estimates[method]
            cell = f"{est.base[k]:.6g} ± {est.base_standard_errors[k]:.2g}"
            if true_base is not None:
                cell += f" ({relative_errors(est.base[k], true_base[k]):.1e})"
            row.append(cell)
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def physical_table(result: Identification, truth: RobotParams | None = None) -> str:
    """The free physical parameters of the gradient estimates, as a markdown table."""
    param = result.parametrization
    methods = [m for m, e in result.estimates.items() if e.params is not None]
    true_values = np.asarray(param.values(param.raw(truth))) if truth is not None else None
    header = ["parameter", "prior"] + (["true"] if truth is not None else []) + methods
    prior = np.asarray(param.values(jnp.zeros(param.size)))
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for k, name in enumerate(param.names()):
        row = [f"`{name}`", f"{prior[k]:.6g}"]
        if true_values is not None:
            row.append(f"{true_values[k]:.6g}")
        for method in methods:
            est = result.estimates[method]
            row.append(f"{est.values[k]:.6g} ± {est.standard_errors[k]:.2g}")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


__all__ = [
    "ESTIMATORS",
    "Estimate",
    "Identification",
    "identify",
    "markdown_table",
    "physical_table",
    "relative_errors",
    "identifiability",
    "linear_names",
]
