"""Identification layer: from validated measurements to the states a model sees.

Poses by forward kinematics, rates and accelerations by differentiation,
observations as the model's `observe` gives them (absolute angles and poses).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax.algebra.phase import Phase
from rrr3jax.algebra.safe_math import unwrap_near
from rrr3jax.dynamics.base import Observation
from rrr3jax.identification.data import (
    MIN_SAMPLES,
    DataError,
    Measurements,
    derivatives,
    smoothing_penalties,
)
from rrr3jax.identification.regressor import is_paper
from rrr3jax.kinematics.assembly import assembly_modes
from rrr3jax.kinematics.fk import forward_kinematics
from rrr3jax.kinematics.ik import working_modes_of
from rrr3jax.kinematics.jacobians import pose_rate
from rrr3jax.robots.params import Geometry, RobotParams


class Samples(NamedTuple):
    """A trajectory ready for identification, N samples (all arrays, a pytree).

    Attributes:
      t: (N,) [s].
      theta, theta_rate, theta_accel: (N, 3) absolute joint angles, rates and
        accelerations (measured, or differentiated) [rad, rad/s, rad/s^2].
      tau: (N, 3) measured torques [N m] (zeros where not measured).
      pose, pose_rate: (N, 3) platform pose and twist (forward kinematics for the
        full model; the paper model's linear map `X0 + J q` for the paper model).
      rate_measured: () bool, whether `theta_rate` was measured.
      measured_theta, measured_rate: (N, 3) the angles and rates as measured (not
        smoothed; rates differentiated where not measured), for the output error.
      weight: (N,) 1, or 0 for the samples at the ends of a smoothed record, where
        a smoothing spline's derivatives are wrong (its natural end conditions);
        the equation error and least squares skip them.
    """

    t: Array
    theta: Array
    theta_rate: Array
    theta_accel: Array
    tau: Array
    pose: Array
    pose_rate: Array
    rate_measured: Array
    measured_theta: Array
    measured_rate: Array
    weight: Array

    @property
    def observation(self) -> Observation:
        """The `Observation` of each sample (batched, N leading), as a model's `observe`
        gives it."""
        return Observation(self.theta, self.theta_rate, self.pose, self.pose_rate)


@jax.jit
def _fk_sweep(geometry: Geometry, theta: Array, first: Array):
    def step(guess, angles):
        fk = forward_kinematics(geometry, angles, guess)
        return fk.pose, fk

    _, results = jax.lax.scan(step, first, theta)
    modes = jax.vmap(working_modes_of, in_axes=(None, 0, 0))(geometry, results.pose, theta)
    return results, modes


JOINT_COLUMNS = "columns theta1-theta3"


def poses_from_joints(geometry: Geometry, theta: np.ndarray, guess) -> np.ndarray:
    """Platform poses (N, 3) for joint angles (N, 3) [rad] by forward kinematics.

    Each from the previous pose; the first from `guess` (3,), or else from the
    assembly mode in the configured working modes nearest to it.

    Args:
      geometry: the mechanism and its working modes.
      theta: (N, 3) joint angles [rad].
      guess: (3,) pose near the first sample (x [m], y [m], phi [rad]).

    Raises:
      DataError: naming the first sample where no pose closes the chains, or where
        the chains are not in the working modes of `geometry`.
    """
    theta = jnp.asarray(theta)
    guess = jnp.asarray(guess, theta.dtype)
    modes = np.asarray(geometry.working_modes)
    first = forward_kinematics(geometry, theta[0], guess)
    if int(first.status) != 0 or np.any(
        np.asarray(working_modes_of(geometry, first.pose, theta[0])) != modes
    ):
        candidates = assembly_modes(geometry, theta[0])
        best, distance = None, np.inf
        for pose, valid in zip(
            np.asarray(candidates.poses), np.asarray(candidates.valid), strict=True
        ):
            if valid and np.all(np.asarray(working_modes_of(geometry, pose, theta[0])) == modes):
                d = np.linalg.norm(pose - np.asarray(guess))
                best, distance = (pose, d) if d < distance else (best, distance)
        if best is None:
            raise DataError(
                f"no pose of the robot in working modes {modes.astype(int).tolist()} closes the "
                "chains at these joint angles; check that they are in rad and belong to the "
                "configured robot",
                0,
                JOINT_COLUMNS,
            )
        guess = jnp.asarray(best, theta.dtype)
    results, found_modes = _fk_sweep(geometry, theta, guess)
    status = np.asarray(results.status)
    wrong_modes = np.any(np.asarray(found_modes) != modes, axis=1)
    bad = (status != 0) | wrong_modes
    if np.any(bad):
        index = int(np.argmax(bad))
        if status[index] != 0:
            raise DataError(
                "no pose of the robot closes the chains at these joint angles (forward "
                f"kinematics from the previous pose left {float(results.residual[index]):.3g} "
                "m); the angles jump or leave the workspace",
                index,
                JOINT_COLUMNS,
            )
        raise DataError(
            f"the chains are in working modes {np.asarray(found_modes[index]).astype(int).tolist()}"
            f", not the configured {modes.astype(int).tolist()} (a type I singularity was "
            "crossed); identify the segment before it",
            index,
            JOINT_COLUMNS,
        )
    return np.asarray(results.pose)


def prepare(
    model,
    params: RobotParams,
    data: Measurements,
    guess,
    *,
    method: str = "spline",
    smoothing=0.0,
) -> Samples:
    """`Samples` of validated `data` for `model`.

    Args:
      model: the dynamics model; for the paper model the poses are those of its linear
        map of the joint angles.
      params: the robot (geometry and working modes).
      data: validated measurements.
      guess: (3,) pose near the first sample (the config's initial pose).
      method, smoothing: how missing rates and accelerations are computed (see
        `rrr3jax.identification.data.derivatives`); smoothing None chooses the penalties
        by GCV (`smoothing_penalties`). With smoothing, the samples within twice the
        spline's bandwidth `penalty^(1/4)` [s] of either end get weight 0.

    Raises:
      DataError: where no pose closes the chains or the working modes change
        (naming the sample), or where smoothing leaves too few samples.
    """
    dtype = params.gravity.dtype
    exact = method != "spline" or (smoothing is not None and np.all(np.asarray(smoothing) == 0))
    if method == "spline" and smoothing is None:
        fitted = data.theta if data.theta_rate is None else data.theta_rate
        smoothing = smoothing_penalties(data.t, fitted)
    theta, rate, accel = derivatives(
        data.t, data.theta, data.theta_rate, method=method, smoothing=smoothing
    )
    weight = np.ones(data.t.shape[0])
    if not exact:
        edge = 2.0 * float(np.max(smoothing)) ** 0.25
        weight[(data.t < data.t[0] + edge) | (data.t > data.t[-1] - edge)] = 0.0
        if weight.sum() < MIN_SAMPLES:
            raise DataError(
                f"the record ({data.t[-1] - data.t[0]:.3g} s) is too short for the smoothing "
                f"(the first and last {edge:.3g} s are dropped); lower the smoothing"
            )
    if data.theta_accel is not None:
        accel = data.theta_accel
    if data.theta_rate is not None and exact:
        rate = data.theta_rate
    measured_rate = rate if data.theta_rate is None else data.theta_rate
    theta, rate, accel = (jnp.asarray(v, dtype) for v in (theta, rate, accel))
    tau = jnp.zeros_like(theta) if data.tau is None else jnp.asarray(data.tau, dtype)
    if is_paper(model):  # the pose of its linear map, as it observes it
        deviation = unwrap_near(theta - model.linearization(params)[0], jnp.zeros(3, dtype))
        observed = jax.vmap(model.observe, in_axes=(None, 0))(params, Phase(deviation, rate))
        pose, twist = observed.pose, observed.pose_rate
    else:
        pose = jnp.asarray(poses_from_joints(params.geometry, theta, guess), dtype)
        twist = jax.vmap(pose_rate, in_axes=(None, 0, 0, 0))(params.geometry, pose, theta, rate)
    return Samples(
        t=jnp.asarray(data.t, dtype),
        theta=theta,
        theta_rate=rate,
        theta_accel=accel,
        tau=tau,
        pose=pose,
        pose_rate=twist,
        rate_measured=jnp.asarray(data.theta_rate is not None),
        measured_theta=jnp.asarray(data.theta, dtype),
        measured_rate=jnp.asarray(measured_rate, dtype),
        weight=jnp.asarray(weight, dtype),
    )
