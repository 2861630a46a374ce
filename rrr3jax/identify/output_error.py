"""Output-error identification by multiple shooting through `rrr3jax.simulate.rollout`.

The record is cut into S segments of L sample intervals. Each segment is
simulated from its own initial joint state, a free variable that starts at
the measured one: for the full model the pose at a segment start is the
forward kinematics of its joint angles, from the measured pose (the previous
one of the FK sweep) as guess, and its twist follows from `Jx Xdot = Jq
thetadot`. The input is the measured torque replayed by an `OpenLoop`
controller (or the config's own controller in closed loop). The residuals are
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

from rrr3jax.controllers.base import Gains
from rrr3jax.controllers.open_loop import OpenLoop
from rrr3jax.controllers.references import JointSetpoint
from rrr3jax.identify.optimize import Solution, minimize
from rrr3jax.identify.physical import Parametrization
from rrr3jax.identify.regressor import is_paper
from rrr3jax.identify.samples import Samples
from rrr3jax.kinematics.fk import forward_kinematics
from rrr3jax.kinematics.jacobians import pose_rate
from rrr3jax.params import RobotParams
from rrr3jax.safe_math import unwrap_near
from rrr3jax.simulate import Actuation, rollout

CONTROL = ("continuous", "sampled")


class Shooting(NamedTuple):
    """A record cut into S segments of L intervals for multiple shooting (a pytree).

    Attributes:
      theta, theta_rate: (S, L + 1, 3) measured joint angles and rates of each segment.
      start_pose: (S, 3) measured (forward-kinematics) pose at each segment start.
      times: (S, K) torque knot times from the segment start [s].
      torques: (S, K, 3) torques at those knots [N m].
      start_time: (S,) [s].
      dt: () sample interval [s].
      rate_measured: () bool: whether the rates enter the residuals.
    """

    theta: Array
    theta_rate: Array
    start_pose: Array
    times: Array
    torques: Array
    start_time: Array
    dt: Array
    rate_measured: Array


class Replay(NamedTuple):
    """The config's closed loop, for replaying a controller instead of measured torques.

    Attributes:
      controller: any controller; it sees `params` (the nominal robot it was tuned
        on), not the parameters being estimated.
      params: the nominal robot.
      gains: its gains. reference: its reference (times from the record's start).
      torque_limit: (3,) saturation [N m].
    """

    controller: object
    params: RobotParams
    gains: Gains
    reference: object
    torque_limit: Array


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
    """Torques (N, 3) at `factor` points per sample interval ((N - 1) factor + 1, 3),
    by cubic Lagrange interpolation of the four nearest samples (linear
    extrapolation past the ends)."""
    if factor == 1:
        return tau
    padded = jnp.concatenate([2 * tau[:1] - tau[1:2], tau, 2 * tau[-1:] - tau[-2:-1]])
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
    samples: Samples,
    segment_samples: int,
    substeps: int = 1,
    control: str = "continuous",
    source: str = "<arrays>",
) -> Shooting:
    """Cuts `samples` into segments of `segment_samples` intervals (the tail that does
    not fill one is dropped).

    Raises:
      ValueError: for an unknown control mode, sampled control with substeps,
        non-uniform sample times (naming the row), or a record shorter than one
        segment.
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
        raise ValueError(
            f"{source}: sample {row} (t = {t[row]:.9g} s): output error needs a uniform sample "
            f"interval (the median is {dt:.6g} s, this one {steps[row - 1]:.6g} s); resample the "
            "record or use the equation error"
        )
    count = (t.size - 1) // segment_samples
    if count < 1:
        raise ValueError(
            f"{source}: {t.size} samples do not fill one segment of {segment_samples} intervals; "
            "shorten the segments"
        )
    starts = np.arange(count) * segment_samples
    window = starts[:, None] + np.arange(segment_samples + 1)
    factor = 2 * substeps if control == "continuous" else 1
    dense = upsample_torques(samples.tau, factor)
    knots = starts[:, None] * factor + np.arange(segment_samples * factor + 1)
    dtype = samples.t.dtype
    return Shooting(
        theta=samples.theta[window],
        theta_rate=samples.theta_rate[window],
        start_pose=samples.pose[starts],
        times=jnp.asarray(np.broadcast_to(np.arange(knots.shape[1]) * dt / factor, knots.shape), dtype),
        torques=dense[knots],
        start_time=jnp.asarray(t[starts], dtype),
        dt=jnp.asarray(dt, dtype),
        rate_measured=samples.rate_measured,
    )


class Options(NamedTuple):
    """Static settings of the segment simulations.

    Attributes:
      segment_samples: L, sample intervals a segment.
      substeps: integrator steps a sample interval.
      integrator: a name of `rrr3jax.integrators`.
      control: "continuous" or "sampled" (see the module docstring).
    """

    segment_samples: int
    substeps: int = 1
    integrator: str = "rk4"
    control: str = "continuous"


def simulate_segment(
    model, params, theta0, rate0, guess, times, torques, start_time, dt, options, replay=None
):
    """Joint angles and rates (L + 1, 3) simulated from one segment's initial joint state."""
    dtype = theta0.dtype
    if is_paper(model):
        theta_lin, pose_lin, jac = model.linearization(params)
        deviation = unwrap_near(theta0 - theta_lin, jnp.zeros(3, dtype))
        pose, twist = pose_lin + jac @ deviation, jac @ rate0
    else:
        pose = forward_kinematics(params.geometry, theta0, guess).pose
        twist = pose_rate(params.geometry, pose, theta0, rate0)
    if replay is None:
        controller = OpenLoop(times, torques)
        gains = Gains(jnp.zeros(3, dtype), jnp.zeros(3, dtype))
        reference, limit = JointSetpoint(jnp.zeros(3, dtype)), jnp.full(3, jnp.inf, dtype)
    else:
        controller = _Shifted(replay.controller, replay.params, start_time)
        gains, reference, limit = replay.gains, replay.reference, replay.torque_limit
    actuation = Actuation(limit, jnp.zeros(3, dtype), jax.random.key_data(jax.random.key(0)))
    trajectory = rollout(
        model,
        controller,
        params,
        gains,
        reference,
        pose,
        twist,
        actuation,
        dt / options.substeps,
        num_steps=options.segment_samples * options.substeps,
        save_every=options.substeps,
        integrator=options.integrator,
        control="sampled" if options.control == "sampled" else "continuous",
    )
    theta = trajectory.theta
    if is_paper(model):
        theta = theta + theta_lin
    return theta, trajectory.theta_rate


class Weights(NamedTuple):
    """Noise levels the residuals are divided by.

    Attributes:
      theta: () [rad]. theta_rate: () [rad/s].
      continuity: () weight of the continuity penalties relative to the data.
    """

    theta: Array
    theta_rate: Array
    continuity: Array


def split(parametrization: Parametrization, z: Array, segments: int):
    """`z` -> `(u (n,), start offsets (S, 6))`."""
    n = parametrization.size
    return z[:n], z[n:].reshape(segments, 6)


def residuals(model, options, parametrization, data: Shooting, weights: Weights, replay, z):
    """Weighted output and continuity residuals (flat) at `z = (u, offsets)`."""
    segments = data.theta.shape[0]
    u, offsets = split(parametrization, z, segments)
    params = parametrization.params(u)
    theta0 = data.theta[:, 0] + weights.theta * offsets[:, :3]
    rate0 = data.theta_rate[:, 0] + weights.theta_rate * offsets[:, 3:]
    run = functools.partial(simulate_segment, model, params, options=options, replay=replay)
    theta, rate = jax.vmap(lambda *a: run(*a[:6], dt=data.dt))(
        theta0, rate0, data.start_pose, data.times, data.torques, data.start_time
    )
    theta = unwrap_near(theta, data.theta)
    rate_weight = jnp.where(data.rate_measured, 1.0, 0.0) / weights.theta_rate
    output = [
        ((theta - data.theta) / weights.theta).ravel(),
        ((rate - data.theta_rate) * rate_weight).ravel(),
    ]
    gap_theta = (theta[:-1, -1] - theta0[1:]) / weights.theta
    gap_rate = (rate[:-1, -1] - rate0[1:]) / weights.theta_rate
    continuity = weights.continuity * jnp.concatenate([gap_theta.ravel(), gap_rate.ravel()])
    return jnp.concatenate([*output, continuity])


@functools.partial(jax.jit, static_argnames=("options", "max_iterations"))
def solve(
    model,
    parametrization: Parametrization,
    data: Shooting,
    weights: Weights,
    z0: Array,
    scale: Array | None = None,
    replay=None,
    *,
    options: Options,
    max_iterations: int = 300,
) -> Solution:
    """Minimizes the multiple-shooting output error from `z0 = (u, offsets)`,
    preconditioned by `scale` (see `optimize.minimize`); vmaps over datasets."""
    fun = functools.partial(residuals, model, options, parametrization, data, weights, replay)
    return minimize(fun, z0, scale, max_iterations=max_iterations)


@functools.partial(jax.jit, static_argnames=("options",))
def jacobian(model, parametrization, data, weights, z, replay=None, *, options: Options):
    """`d residuals / d z`, for the Fisher information."""
    fun = functools.partial(residuals, model, options, parametrization, data, weights, replay)
    return jax.jacfwd(fun)(z)


@functools.partial(jax.jit, static_argnames=("options",))
def evaluate(model, parametrization, data, weights, z, replay=None, *, options: Options):
    """`(residuals, simulated theta (S, L + 1, 3))` at `z`, for reports and plots."""
    segments = data.theta.shape[0]
    u, offsets = split(parametrization, z, segments)
    params = parametrization.params(u)
    theta0 = data.theta[:, 0] + weights.theta * offsets[:, :3]
    rate0 = data.theta_rate[:, 0] + weights.theta_rate * offsets[:, 3:]
    run = functools.partial(simulate_segment, model, params, options=options, replay=replay)
    theta, _ = jax.vmap(lambda *a: run(*a[:6], dt=data.dt))(
        theta0, rate0, data.start_pose, data.times, data.torques, data.start_time
    )
    fun = functools.partial(residuals, model, options, parametrization, data, weights, replay)
    return fun(z), unwrap_near(theta, data.theta)
