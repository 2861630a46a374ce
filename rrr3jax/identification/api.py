"""Identification layer: `identify`, every estimator on one trajectory, with confidence intervals.

The identifiability of the data (regressor rank, base parameters) comes with it, and
tables of the estimates for reports."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.identification import equation_error, output_error
from rrr3jax.identification.data import DataError, Measurements, Noise, validate_measurements
from rrr3jax.identification.least_squares import LeastSquares, least_squares
from rrr3jax.identification.optimize import fisher, jacobi_scale, propagate, standard_errors
from rrr3jax.identification.options import ESTIMATORS, IdentifyOptions
from rrr3jax.identification.physical import Parametrization, parametrization, unidentified
from rrr3jax.identification.regressor import (
    Identifiability,
    identifiability,
    is_paper,
    linear_names,
    linear_parameters,
)
from rrr3jax.identification.samples import Samples, prepare
from rrr3jax.robots.params import RobotParams
from rrr3jax.simulation import Simulation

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


def _estimate(method, setup, u, jac, residual, known, solution, t0) -> Estimate:
    """An `Estimate` of a gradient estimator at `u` (n,), with its Fisher covariances."""
    model, report, param = setup.sim.model, setup.report, setup.param
    info = fisher(jac, residual, known)
    n = param.size
    cov_u = info.covariance[:n, :n]
    base_of = _base_function(model, report, param)
    g_values = np.asarray(jax.jacfwd(param.values)(u))
    g_base = np.asarray(jax.jacfwd(base_of)(u))
    cov_base = propagate(cov_u, g_base)
    return Estimate(
        method=method,
        names=param.names(),
        values=np.asarray(param.values(u)),
        standard_errors=standard_errors(propagate(cov_u, g_values)),
        params=param.params(u),
        base=np.asarray(base_of(u)),
        base_standard_errors=standard_errors(cov_base),
        base_covariance=cov_base,
        loss=float(solution.loss),
        iterations=int(solution.iterations),
        gradient_norm=float(solution.gradient_norm),
        residual_variance=info.residual_variance,
        seconds=time.perf_counter() - t0,
    )


def _sigma(noise: Noise) -> tuple[Noise, Noise]:
    """(weights, given): the weights in use and which noise levels were actually given."""
    weights = Noise(*(g if g > 0 else d for g, d in zip(noise, DEFAULT_SIGMA, strict=True)))
    return weights, noise


class _Setup(NamedTuple):
    """What every estimator of one `identify` call shares."""

    sim: Simulation
    data: Measurements
    samples: Samples
    options: IdentifyOptions
    weights: Noise
    given: Noise
    report: Identifiability | None
    param: Parametrization
    u0: jax.Array
    start_jacobian: jax.Array

    @property
    def tau_sigma(self) -> jax.Array:
        """() the torque weight [N m], in the robot's dtype."""
        return jnp.asarray(self.weights.tau, self.sim.params.gravity.dtype)

    @property
    def torque_noise_known(self) -> bool:
        """Whether the torque noise alone was given: the torque residuals' exact weights."""
        given = self.given
        return given.tau > 0 and given.theta == 0 and given.theta_rate == 0


def _check_torques(data: Measurements, options: IdentifyOptions) -> None:
    needs_torque = [
        e for e in options.estimators if e != "output_error" or not options.replay_controller
    ]
    if data.tau is None and needs_torque:
        raise DataError(
            f"no torque columns tau1..3, which {', '.join(needs_torque)} need; add them, or run "
            "output_error with the config's controller (replay_controller)"
        )


def _check_segment(data: Measurements, options: IdentifyOptions) -> None:
    interval = float(np.median(np.diff(data.t)))
    if "output_error" in options.estimators and options.segment_duration < interval:
        raise DataError(
            f"segment_duration = {options.segment_duration:g} s is shorter than the data's "
            f"sample interval {interval:g} s; give at least {interval:g} s (the output error "
            "simulates segments of whole sample intervals)"
        )


def _least_squares_estimate(setup: _Setup, lsq: LeastSquares, t0: float) -> Estimate:
    tau = setup.samples.tau
    weight = setup.weights.tau
    rss = lsq.residual_rms**2 * tau.size
    dof = max(tau.size - lsq.identifiability.rank, 1)
    return Estimate(
        method="least_squares",
        names=lsq.identifiability.base_names,
        values=lsq.base,
        standard_errors=lsq.standard_errors,
        params=None,
        base=lsq.base,
        base_standard_errors=lsq.standard_errors,
        base_covariance=lsq.covariance,
        loss=0.5 * rss / weight**2,
        iterations=0,
        gradient_norm=0.0,
        residual_variance=1.0 if setup.torque_noise_known else rss / weight**2 / dof,
        seconds=time.perf_counter() - t0,
    )


def _equation_error_estimate(setup: _Setup, t0: float) -> Estimate:
    model, param, samples = setup.sim.model, setup.param, setup.samples
    solution = equation_error.solve(
        model, param, samples, setup.tau_sigma, setup.u0,
        jacobi_scale(setup.start_jacobian), max_iterations=setup.options.max_iterations,
    )  # fmt: skip
    jac = equation_error.jacobian(model, param, samples, setup.tau_sigma, solution.x)
    residual = equation_error.residuals(model, param, samples, setup.tau_sigma, solution.x)
    return _estimate(
        "equation_error", setup, solution.x, jac, residual, setup.torque_noise_known,
        solution, t0,
    )  # fmt: skip


def _output_error_estimate(
    setup: _Setup, warm: RobotParams | None, t0: float
) -> tuple[Estimate, np.ndarray]:
    """The output-error `Estimate` and the joint angles (N', 3) its segments simulate."""
    sim, options, param, given = setup.sim, setup.options, setup.param, setup.given
    dtype = sim.params.gravity.dtype
    t = setup.data.t
    segment = round(options.segment_duration / float(np.median(np.diff(t))))  # >= 1
    settings = output_error.Options(
        segment, options.substeps, options.control, options.replay_controller
    )
    shots = output_error.shooting(setup.samples, segment, options.substeps, options.control)
    weights = output_error.Weights(
        jnp.asarray(setup.weights.theta, dtype),
        jnp.asarray(setup.weights.theta_rate, dtype),
        jnp.asarray(options.continuity_weight, dtype),
    )
    start, first = setup.u0, "parameters"
    if warm is not None:
        # Within a factor 20 of the prior: on noisy data the equation error can
        # drive a mass to its bound at zero, where the simulation degenerates.
        start, first = jnp.clip(param.raw(warm), -np.log(20.0), np.log(20.0)), "states"
    z0 = jnp.concatenate([start, jnp.zeros(shots.theta.shape[0] * 6, dtype)])
    solution, residual, jac, theta = output_error.solve(
        sim, param, shots, weights, z0, options=settings, first=first
    )
    rate_measured = setup.data.theta_rate is not None
    known = given.theta > 0 and (given.theta_rate > 0 or not rate_measured) and given.tau == 0
    u = jnp.asarray(solution.x[: param.size])
    estimate = _estimate("output_error", setup, u, jac, residual, known, solution, t0)
    fit = np.concatenate([np.asarray(theta[:, :-1]).reshape(-1, 3), np.asarray(theta[-1, -1:])])
    return estimate, fit


def _prepare(sim: Simulation, data: Measurements, options: IdentifyOptions) -> _Setup:
    """Validates the data and builds what the estimators share (raising before any runs)."""
    data = validate_measurements(data)
    _check_torques(data, options)
    _check_segment(data, options)
    model, prior = sim.model, sim.params
    if "least_squares" in options.estimators:
        linear_names(model)  # raises where the model is not linear in its parameters
    samples = prepare(
        model, prior, data, sim.initial.pose, method=options.derivative,
        smoothing=options.smoothing,
    )  # fmt: skip
    weights, given = _sigma(options.noise)
    param = parametrization(model, prior, options.free)
    dtype = prior.gravity.dtype
    initial = options.initial
    u0 = param.raw(initial) if initial is not None else jnp.zeros(param.size, dtype)
    tau_sigma = jnp.asarray(weights.tau, dtype)
    start_jacobian = equation_error.jacobian(model, param, samples, tau_sigma, u0)
    blind = unidentified(param.names(), start_jacobian)
    if blind:
        raise DataError(
            "the free parameters are not separately identifiable from these data: "
            f"{'; '.join(blind)} leaves the torques unchanged; fix one of each (pass fewer "
            "free fields) or excite the robot more"
        )
    return _Setup(sim, data, samples, options, weights, given, None, param, u0, start_jacobian)


def identify(
    sim: Simulation,
    data: Measurements,
    options: IdentifyOptions = IdentifyOptions(),  # noqa: B008 (frozen, immutable)
    *,
    callback: Callable[[str, Estimate], None] | None = None,
) -> Identification:
    """Estimates the inertial parameters of `sim`'s robot from a measured trajectory.

    Args:
      sim: the robot and its model: `sim.params` (geometry, gravity, working modes;
        its inertia is the prior, the starting point and the value of every
        parameter not estimated), `sim.model` (full or paper), `sim.initial.pose`
        (near the first sample, for forward kinematics), `sim.integrator` (the
        output error's) and, for `options.replay_controller`, the closed loop
        (controller, gains, reference, torque limit). Its step count, step and
        sampling are not used: the output error simulates at the data's samples.
      data: the measured trajectory (validated here).
      options: which estimators run, on what, weighted how (`IdentifyOptions`).
      callback: called on the host after each estimator, in order, as
        `callback(method, estimate)`; None for none. Prints nothing itself.

    Returns:
      The `Identification`: the estimates, identifiability and fits.

    Raises:
      DataError: for bad data (naming the sample and column), torques missing where
        an estimator needs them, or free parameters the data cannot separate
        (naming the combination); `error.at(path, csv_rows=True)` names a file's
        rows instead.
      ValueError: for a model without the linear structure least squares needs, or
        free fields the model does not have.
    """
    setup = _prepare(sim, data, options)
    model, samples = sim.model, setup.samples
    linear = not is_paper(model) or model.reading == "eq31"
    lsq = None
    if linear:
        known = setup.given.tau if setup.torque_noise_known else None
        lsq = least_squares(model, sim.params, samples, known)
        setup = setup._replace(report=lsq.identifiability)
    estimates, fit = {}, {}
    for method in options.estimators:
        t0 = time.perf_counter()
        if method == "least_squares":
            estimates[method] = _least_squares_estimate(setup, lsq, t0)
        elif method == "equation_error":
            estimates[method], fit[method] = _equation_error_estimate(setup, t0), None
        else:
            warm = None
            if options.warm_start and "equation_error" in estimates:
                warm = estimates["equation_error"].params
            estimates[method], fit[method] = _output_error_estimate(setup, warm, t0)
        if callback is not None:
            callback(method, estimates[method])
    return Identification(model, samples, setup.report, setup.param, estimates, lsq, fit)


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
    "IdentifyOptions",
    "identify",
    "markdown_table",
    "physical_table",
    "relative_errors",
    "identifiability",
    "linear_names",
]
