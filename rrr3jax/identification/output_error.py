"""Identification layer: output error, multiple shooting through `rrr3jax.simulation.rollout`.

The record is cut into S segments of L sample intervals. Each segment is
simulated from its own initial joint state, a free variable that starts at
the measured one: for the full model the pose at a segment start is the
forward kinematics of its joint angles, from the measured pose (the previous
one of the FK sweep) as guess, and its twist follows from `Jx Xdot = Jq
thetadot`. The input is the measured torque replayed by an `OpenLoop`
controller (or the simulation's own controller in closed loop). The residuals are
the simulated minus the measured joint angles (and rates, where measured) at
every sample, divided by their noise level, plus continuity penalties that
tie the end of each segment to the start of the next. Short segments keep the
unstable open-loop dynamics from running away and the problem close to
convex; the continuity terms make the segments one trajectory.

Torque replay. With `control="continuous"` (torques sampled from a smooth
signal) the torques are resampled at the integrator's stage times by cubic
interpolation of the samples, so that RK4 sees them to O(dt^4); with
`control="sampled"` (a digital controller's zero-order hold) each sample is
held over its own interval, as in the simulator's sampled mode.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax.algebra.phase import Phase
from rrr3jax.algebra.safe_math import unwrap_near
from rrr3jax.controllers.base import Gains
from rrr3jax.controllers.open_loop import OpenLoop
from rrr3jax.controllers.references import JointSetpoint
from rrr3jax.identification.data import DataError
from rrr3jax.identification.optimize import Solution, levenberg_marquardt, minimize
from rrr3jax.identification.physical import Parametrization
from rrr3jax.identification.regressor import is_paper
from rrr3jax.identification.samples import Samples
from rrr3jax.kinematics.fk import forward_kinematics
from rrr3jax.kinematics.jacobians import pose_rate
from rrr3jax.robots.params import RobotParams
from rrr3jax.simulation import InitialState, Simulation, ideal_actuation, rollout

CONTROL = ("continuous", "sampled")


class Shooting(NamedTuple):
    """A record cut into S segments of L intervals for multiple shooting (a pytree).

    Attributes:
      theta, theta_rate: (S, L + 1, 3) measured joint angles and rates of each segment.
      start_theta, start_rate: (S, 3) the (smoothed) joint state at each segment start,
        where the free start states begin.
      start_pose: (S, 3) measured (forward-kinematics) pose at each segment start.
      times: (S, K) torque knot times from the segment start [s].
      torques: (S, K, 3) torques at those knots [N m].
      start_time: (S,) [s].
      dt: () sample interval [s].
      rate_measured: () bool: whether the rates enter the residuals.
    """

    theta: Array
    theta_rate: Array
    start_theta: Array
    start_rate: Array
    start_pose: Array
    times: Array
    torques: Array
    start_time: Array
    dt: Array
    rate_measured: Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Shifted:
    """A controller run from `t0` on, with the nominal parameters it was designed with."""

    controller: object
    params: RobotParams
    t0: Array

    def torque(self, gains, params, observation, reference, t):
        return self.controller.torque(gains, self.params, observation, reference, t + self.t0)


def upsample_torques(tau: Array, factor: int) -> Array:
    """Torques (N, 3) [N m] resampled at `factor` points per sample interval.

    Cubic Lagrange interpolation of the four nearest samples, with cubic
    extrapolation past the ends, so the end intervals are as accurate as the rest.

    Args:
      tau: (N, 3) torques at uniform sample times [N m].
      factor: points per interval (static); 1 returns `tau`.

    Returns:
      ((N - 1) factor + 1, 3) torques, the samples at every `factor`-th row.

    Raises:
      ValueError: for fewer than 4 samples (with `factor` > 1).
    """
    if factor == 1:
        return tau
    if tau.shape[0] < 4:
        raise ValueError(f"torque upsampling needs at least 4 samples, got {tau.shape[0]}")
    before = 4 * tau[0] - 6 * tau[1] + 4 * tau[2] - tau[3]
    after = 4 * tau[-1] - 6 * tau[-2] + 4 * tau[-3] - tau[-4]
    padded = jnp.concatenate([before[None], tau, after[None]])
    s = jnp.arange(factor, dtype=tau.dtype) / factor  # fractions of an interval
    weights = jnp.stack(
        [
            -s * (s - 1) * (s - 2) / 6,
            (s + 1) * (s - 1) * (s - 2) / 2,
            -(s + 1) * s * (s - 2) / 2,
            (s + 1) * s * (s - 1) / 6,
        ],
        -1,
    )  # (factor, 4)
    n = tau.shape[0]
    windows = jnp.stack([padded[k : k + n - 1] for k in range(4)], 1)  # (N - 1, 4, 3)
    inner = jnp.einsum("fk,nkj->nfj", weights, windows).reshape(-1, tau.shape[1])
    return jnp.concatenate([inner, tau[-1:]])


def shooting(
    samples: Samples, segment_samples: int, substeps: int = 1, control: str = "continuous"
) -> Shooting:
    """Cuts `samples` into segments of `segment_samples` intervals for multiple shooting.

    The tail that does not fill a segment is dropped.

    Args:
      samples: the prepared trajectory, at uniform sample times.
      segment_samples: L, sample intervals a segment.
      substeps: integrator steps a sample interval.
      control: "continuous" (torques resampled at the stage times) or "sampled"
        (each held over its interval); see the module docstring.

    Returns:
      The `Shooting`.

    Raises:
      ValueError: for an unknown control mode, sampled control with substeps, or
        counts that are not positive.
      DataError: for non-uniform sample times (naming the sample) or a record
        shorter than one segment.
    """
    if control not in CONTROL:
        raise ValueError(f"unknown control {control!r}: choose one of {', '.join(CONTROL)}")
    if control == "sampled" and substeps != 1:
        raise ValueError(
            "control='sampled' holds each torque sample over one integrator step: use substeps=1"
        )
    if segment_samples < 1 or substeps < 1:
        raise ValueError(
            f"segment_samples ({segment_samples}) and substeps ({substeps}) must be positive"
        )
    t = np.asarray(samples.t, np.float64)
    steps = np.diff(t)
    dt = float(np.median(steps))
    uneven = np.abs(steps - dt) > 1e-6 * dt
    if np.any(uneven):
        row = int(np.argmax(uneven)) + 1
        raise DataError(
            f"sample {row} (t = {t[row]:.9g} s): output error needs a uniform sample interval "
            f"(the median is {dt:.6g} s, this one {steps[row - 1]:.6g} s); resample the record "
            "or use the equation error"
        )
    count = (t.size - 1) // segment_samples
    if count < 1:
        raise DataError(
            f"{t.size} samples do not fill one segment of {segment_samples} intervals; shorten "
            "the segments"
        )
    starts = np.arange(count) * segment_samples
    window = starts[:, None] + np.arange(segment_samples + 1)
    factor = 2 * substeps if control == "continuous" else 1
    dense = upsample_torques(samples.tau, factor)
    knots = starts[:, None] * factor + np.arange(segment_samples * factor + 1)
    dtype = samples.t.dtype
    return Shooting(
        theta=samples.measured_theta[window],
        theta_rate=samples.measured_rate[window],
        start_theta=samples.theta[starts],
        start_rate=samples.theta_rate[starts],
        start_pose=samples.pose[starts],
        times=jnp.asarray(
            np.broadcast_to(np.arange(knots.shape[1]) * dt / factor, knots.shape), dtype
        ),
        torques=dense[knots],
        start_time=jnp.asarray(t[starts], dtype),
        dt=jnp.asarray(dt, dtype),
        rate_measured=samples.rate_measured,
    )


class Options(NamedTuple):
    """Static settings of the segment simulations (the integrator is the simulation's).

    Attributes:
      segment_samples: L, sample intervals a segment.
      substeps: integrator steps a sample interval.
      control: "continuous" or "sampled" (see the module docstring).
      replay_controller: drive each segment with the simulation's controller in
        closed loop instead of the measured torques.
    """

    segment_samples: int
    substeps: int = 1
    control: str = "continuous"
    replay_controller: bool = False


def segment_simulation(
    sim: Simulation, params, pose, twist, times, torques, start_time, dt, options: Options
) -> Simulation:
    """The `Simulation` of one segment: `sim`'s model and integrator from a start state.

    Args:
      sim: the nominal closed loop (its model and integrator; with
        `options.replay_controller` also its controller, which sees `sim.params`,
        the robot it was tuned on, gains, reference and torque limit).
      params: the robot being estimated.
      pose, twist: (3,) the segment's initial platform state.
      times, torques: (K,) [s] from the segment start and (K, 3) [N m], the torques
        replayed open loop.
      start_time: () the segment's start in the record [s] (for the controller).
      dt: () sample interval [s].
      options: the static `Options`.
    """
    dtype = pose.dtype
    if options.replay_controller:
        controller = _Shifted(sim.controller, sim.params, start_time)
        gains, reference = sim.gains, sim.reference
        actuation = ideal_actuation(dtype)._replace(torque_limit=sim.actuation.torque_limit)
    else:
        controller = OpenLoop(times, torques)
        gains = Gains(jnp.zeros(3, dtype), jnp.zeros(3, dtype))
        reference, actuation = JointSetpoint(jnp.zeros(3, dtype)), ideal_actuation(dtype)
    return sim.replace(
        controller=controller,
        params=params,
        gains=gains,
        reference=reference,
        initial=InitialState(pose, twist),
        actuation=actuation,
        dt=dt / options.substeps,
        num_steps=options.segment_samples * options.substeps,
        save_every=options.substeps,
        control=options.control,
        checkpoint=False,
    )


def simulate_segment(
    sim: Simulation, params, theta0, rate0, guess, times, torques, start_time, dt, options
):
    """Joint angles and rates (L + 1, 3) each simulated from one segment's initial joint state.

    Args:
      sim: the nominal closed loop (see `segment_simulation`).
      params: the robot being estimated.
      theta0, rate0: (3,) the segment's initial joint angles [rad] and rates [rad/s].
      guess: (3,) pose near the start, for forward kinematics (full model).
      times, torques, start_time, dt, options: as for `segment_simulation`.

    Returns:
      `(theta, theta_rate)`, absolute joint angles [rad] and rates [rad/s].
    """
    model = sim.model
    if is_paper(model):  # the pose of its linear map, as it observes it
        deviation = unwrap_near(theta0 - model.linearization(params)[0], jnp.zeros_like(theta0))
        observed = model.observe(params, Phase(deviation, rate0))
        pose, twist = observed.pose, observed.pose_rate
    else:
        pose = forward_kinematics(params.geometry, theta0, guess).pose
        twist = pose_rate(params.geometry, pose, theta0, rate0)
    segment = segment_simulation(sim, params, pose, twist, times, torques, start_time, dt, options)
    trajectory = rollout(segment)
    return trajectory.theta, trajectory.theta_rate


class Weights(NamedTuple):
    """Noise levels the residuals are divided by.

    Attributes:
      theta: () [rad]. theta_rate: () [rad/s].
      continuity: () weight of the continuity penalties relative to the data.
    """

    theta: Array
    theta_rate: Array
    continuity: Array


# vmap axes of a `Shooting` over its segments.
_SEGMENT_AXES = Shooting(0, 0, 0, 0, 0, 0, 0, 0, None, None)


def split(parametrization: Parametrization, z: Array, segments: int):
    """`z` (n + 6 S,) -> `(u (n,), start offsets (S, 6))`, offsets in units of the noise levels."""
    n = parametrization.size
    return z[:n], z[n:].reshape(segments, 6)


def _sigmas(weights: Weights) -> Array:
    return jnp.concatenate([jnp.full(3, weights.theta), jnp.full(3, weights.theta_rate)])


def _segment_outputs(sim, options, parametrization, weights, segment, u, offset):
    """Simulated `[theta, thetadot]` (L + 1, 6) of one segment (a `Shooting` without
    its segment axis), started at the measured state plus `offset * sigma`."""
    start = jnp.concatenate([segment.start_theta, segment.start_rate]) + _sigmas(weights) * offset
    theta, rate = simulate_segment(
        sim,
        parametrization.params(u),
        start[:3],
        start[3:],
        segment.start_pose,
        segment.times,
        segment.torques,
        segment.start_time,
        segment.dt,
        options,
    )
    return jnp.concatenate([unwrap_near(theta, segment.theta), rate], -1)


def _measured(data: Shooting) -> Array:
    return jnp.concatenate([data.theta, data.theta_rate], -1)  # (S, L + 1, 6)


def _output_weights(data: Shooting, weights: Weights) -> Array:
    rate = jnp.where(data.rate_measured, 1.0, 0.0) / weights.theta_rate
    return jnp.concatenate([jnp.full(3, 1.0 / weights.theta), jnp.full(3, rate)])


def _residuals(outputs, data, weights, offsets):
    """Output residuals (S, L + 1, 6) and continuity residuals (S - 1, 6)."""
    measured = _measured(data)
    output = (outputs - measured) * _output_weights(data, weights)
    starts = jnp.concatenate([data.start_theta, data.start_rate], -1)
    start_next = starts[1:] + _sigmas(weights) * offsets[1:]
    continuity = (outputs[:-1, -1] - start_next) * (weights.continuity / _sigmas(weights))
    return output, continuity


def _outputs(sim, options, parametrization, data, weights, z):
    u, offsets = split(parametrization, z, data.theta.shape[0])
    one = functools.partial(_segment_outputs, sim, options, parametrization, weights, u=u)
    return jax.vmap(lambda segment, offset: one(segment, offset=offset), (_SEGMENT_AXES, 0))(
        data, offsets
    )


def residuals(sim: Simulation, options, parametrization, data: Shooting, weights: Weights, z):
    """Weighted output and continuity residuals (flat) at `z = (u, offsets)` (n + 6 S,).

    Returns:
      (S (L + 1) 6 + (S - 1) 6,) the output residuals, then the continuity residuals.
    """
    outputs = _outputs(sim, options, parametrization, data, weights, z)
    output, continuity = _residuals(
        outputs, data, weights, split(parametrization, z, data.theta.shape[0])[1]
    )
    return jnp.concatenate([output.ravel(), continuity.ravel()])


@functools.partial(jax.jit, static_argnames=("options",))
def evaluate(sim: Simulation, parametrization, data, weights, z, *, options: Options):
    """Residuals (m,), their Jacobian (m, n + 6 S) and the simulated angles (S, L + 1, 3).

    The Jacobian is built from per-segment forward-mode sensitivities: a segment
    depends on `u` and on its own start offsets only, so each takes `n + 6`
    tangents instead of `n + 6 S`.
    """
    segments, n = data.theta.shape[0], parametrization.size
    u, offsets = split(parametrization, z, segments)

    def one(segment, offset):
        def outputs(x):
            out = _segment_outputs(sim, options, parametrization, weights, segment, x[:n], x[n:])
            return out, out

        return jax.jacfwd(outputs, has_aux=True)(jnp.concatenate([u, offset]))

    jac, outputs = jax.vmap(one, (_SEGMENT_AXES, 0))(data, offsets)  # (S, L+1, 6, n+6)
    output, continuity = _residuals(outputs, data, weights, offsets)
    rows = output.shape[1] * 6
    w_out = _output_weights(data, weights)[:, None]
    jac_out = jac * w_out
    eye = jnp.eye(segments, dtype=z.dtype)
    blocks = jnp.einsum("kl,krc->krlc", eye, jac_out[..., n:].reshape(segments, rows, 6))
    j_output = jnp.concatenate(
        [
            jac_out[..., :n].reshape(segments * rows, n),
            blocks.reshape(segments * rows, 6 * segments),
        ],
        1,
    )
    w_c = (weights.continuity / _sigmas(weights))[:, None]
    end = jac[:-1, -1] * w_c  # (S - 1, 6, n + 6)
    same = jnp.einsum("kl,kic->kilc", jnp.eye(segments - 1, segments, dtype=z.dtype), end[..., n:])
    following = jnp.einsum(
        "kl,ic->kilc",
        jnp.eye(segments - 1, segments, 1, dtype=z.dtype),
        -weights.continuity * jnp.eye(6, dtype=z.dtype),
    )
    j_continuity = jnp.concatenate(
        [end[..., :n].reshape(-1, n), (same + following).reshape(-1, 6 * segments)], 1
    )
    residual = jnp.concatenate([output.ravel(), continuity.ravel()])
    return residual, jnp.concatenate([j_output, j_continuity]), outputs[..., :3]


def solve(
    sim: Simulation,
    parametrization: Parametrization,
    data: Shooting,
    weights: Weights,
    z0,
    *,
    options: Options,
    max_iterations: int = 40,
    first: str = "states",
):
    """Minimizes the multiple-shooting output error from `z0 = (u, offsets)` (n + 6 S,).

    By Levenberg-Marquardt on the compiled `evaluate` (see
    `optimize.levenberg_marquardt`).

    Two stages, then everything together: `first="states"` fits the segment start
    states with the parameters held (the right start from a good parameter guess,
    e.g. the equation error's: measured start states are noisy, and open-loop
    segments from them can run away); `first="parameters"` fits the parameters
    with the starts held at the measured states (the right start far from the
    solution on clean data: freeing the starts at once lets them absorb what the
    parameters should explain, the damping over short segments, and the
    iteration wanders).

    Returns:
      `(solution, residual, jacobian, simulated theta (S, L + 1, 3))` at the end;
      `solution.iterations` counts both stages.
    """

    def run(z):
        r, j, _ = evaluate(sim, parametrization, data, weights, jnp.asarray(z), options=options)
        return np.asarray(r, np.float64), np.asarray(j, np.float64)

    if first not in ("states", "parameters"):
        raise ValueError(f"first must be 'states' or 'parameters', got {first!r}")
    z0 = np.asarray(z0, np.float64)
    parameters = np.zeros(z0.size, bool)
    parameters[: parametrization.size] = True
    limit = np.where(parameters, 1.0, np.inf)
    stage_free = parameters if first == "parameters" else ~parameters
    stage, _, _ = levenberg_marquardt(
        run, z0, stage_free, limit, max_iterations=max_iterations, tolerance=1e-6
    )
    solution, r, j = levenberg_marquardt(run, stage.x, None, limit, max_iterations=max_iterations)
    _, _, theta = evaluate(
        sim, parametrization, data, weights, jnp.asarray(solution.x), options=options
    )
    solution = solution._replace(iterations=stage.iterations + solution.iterations)
    return solution, r, j, np.asarray(theta)


@functools.partial(jax.jit, static_argnames=("options", "max_iterations"))
def solve_lbfgs(
    sim: Simulation,
    parametrization: Parametrization,
    data: Shooting,
    weights: Weights,
    z0: Array,
    scale: Array | None = None,
    *,
    options: Options,
    max_iterations: int = 300,
) -> Solution:
    """The output-error minimization with optax's L-BFGS in one jitted loop.

    It vmaps over datasets, but compiles the gradient through the scan twice, which
    is slow on the CPU; `rrr3jax.identification.identify` uses `solve`.
    """
    fun = functools.partial(residuals, sim, options, parametrization, data, weights)
    return minimize(fun, z0, scale, max_iterations=max_iterations)
