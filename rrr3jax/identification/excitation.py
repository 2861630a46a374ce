"""Identification layer: excitation trajectories, a multi-sine of the platform pose.

A sum of harmonics of one base frequency with Schroeder phases (a low crest
factor: every harmonic at full amplitude without large peaks), around a pose
well inside the workspace. It is a `Reference` (`pose` and `joints`), so the
computed-torque and PD controllers track it; the joint motion follows from
inverse kinematics, its rates and accelerations from automatic differentiation
in t, as for `rrr3jax.controllers.CircleTrajectory`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax.controllers.references import Motion, joint_motion, path_motion
from rrr3jax.kinematics.ik import inverse_kinematics
from rrr3jax.robots.params import RobotParams


class MultiSinePose(NamedTuple):
    """`X(t) = center + sum_k amplitude_k * sin(2 pi f_k t + phase_k)`, per coordinate.

    Attributes:
      center: (3,) pose the motion is centred on [m, m, rad].
      amplitudes: (K, 3) amplitude of harmonic k in each coordinate [m, m, rad].
      frequencies: (K,) [Hz].
      phases: (K, 3) [rad].
      theta_start: (3,) joint angles at t = 0, to unwrap inverse kinematics near them.
    """

    center: Array
    amplitudes: Array
    frequencies: Array
    phases: Array
    theta_start: Array

    def _pose_at(self, t: Array) -> Array:
        angle = 2.0 * jnp.pi * self.frequencies[:, None] * t + self.phases
        return self.center + jnp.sum(self.amplitudes * jnp.sin(angle), 0)

    def pose(self, params: RobotParams, t: Array) -> Motion:
        """Pose, twist and acceleration at time `t` () [s] (`params` unused)."""
        return path_motion(self._pose_at, jnp.asarray(t, self.center.dtype))

    def joints(self, params: RobotParams, t: Array) -> Motion:
        """Joint motion at time `t` () [s], by inverse kinematics of the pose for `params`
        (`rrr3jax.controllers.references.joint_motion`)."""
        return joint_motion(
            params, self._pose_at, self.theta_start, jnp.asarray(t, self.center.dtype)
        )


def multisine_pose(
    params: RobotParams,
    center,
    amplitude,
    base_frequency: float,
    harmonics=(1, 2, 3, 5),
    seed: int = 0,
    dtype=None,
) -> MultiSinePose:
    """A multi-sine pose reference with Schroeder phases, staggered between coordinates.

    Args:
      params: the robot (its geometry unwraps the joint angles).
      center: (3,) pose the motion is centred on [m, m, rad].
      amplitude: (3,) peak excursion of each coordinate [m, m, rad]; each of the
        `K` harmonics gets `amplitude / K`, so `|X - center| <= amplitude`.
      base_frequency: [Hz]; harmonic k runs at `k * base_frequency`.
      harmonics: the multiples of the base frequency in the signal.
      seed: shifts the phases of each coordinate so the three are not in step.
      dtype: float dtype of the reference's leaves (default: JAX's default float).

    Returns:
      The `MultiSinePose`, its `theta_start` the joint angles at t = 0.

    Raises:
      ValueError: for a non-positive frequency or an empty set of harmonics.
    """
    if base_frequency <= 0 or not harmonics:
        raise ValueError(
            f"multisine needs a positive base frequency and harmonics, got {base_frequency} "
            f"and {tuple(harmonics)}"
        )
    dtype = dtype or jnp.result_type(float)
    k = np.asarray(harmonics, float)
    count = len(k)
    schroeder = -np.pi * np.arange(count) * (np.arange(count) + 1) / count
    rng = np.random.default_rng(seed)
    phases = schroeder[:, None] + rng.uniform(0.0, 2.0 * np.pi, (1, 3))
    amplitudes = np.broadcast_to(np.asarray(amplitude, float) / count, (count, 3))
    center = jnp.asarray(center, dtype)
    theta_start = inverse_kinematics(params.geometry, center).theta
    reference = MultiSinePose(
        center,
        jnp.asarray(amplitudes, dtype),
        jnp.asarray(k * base_frequency, dtype),
        jnp.asarray(phases, dtype),
        theta_start,
    )
    start = reference._pose_at(jnp.zeros((), dtype))
    return reference._replace(theta_start=inverse_kinematics(params.geometry, start).theta)


def excitation_data(
    model,
    params: RobotParams,
    reference,
    duration: float,
    dt: float,
    *,
    gains=(400.0, 40.0),
    space: str = "task",
    save_every: int = 1,
    integrator: str = "rk4",
):
    """Simulates computed-torque tracking of `reference` and returns what sensors record.

    The controller is `ComputedTorque(model, space)` with gains `(kp, kd)` [1/s^2, 1/s]
    on the true robot, so the motion follows the reference closely; the robot
    starts on the reference.

    Args:
      model: the dynamics model of the true robot.
      params: the true robot.
      reference: the excitation, e.g. a `MultiSinePose`.
      duration: simulated time [s].
      dt: integrator step [s].
      gains: `(kp, kd)` of the computed-torque controller, one number each.
      space: "task" or "joint", the controller's error space.
      save_every: integrator steps per saved sample.
      integrator: a name of `rrr3jax.integrators.NAMES`.

    Returns:
      `(measurements, trajectory)`: a `Measurements` of `t`, `theta`, `theta_rate`
      and `tau` every `save_every` steps, and the simulator's `Trajectory`.

    Raises:
      ValueError: if the simulation stopped (a singularity or a failed assembly).
    """
    from rrr3jax.controllers import ComputedTorque, Gains
    from rrr3jax.dynamics.base import STATUS_NAMES
    from rrr3jax.identification.data import Measurements
    from rrr3jax.simulation import InitialState, Simulation, ideal_actuation, simulate

    dtype = params.gravity.dtype
    start = reference.pose(params, jnp.zeros((), dtype))
    kp, kd = gains
    sim = Simulation(
        model=model,
        controller=ComputedTorque(model, space),
        params=params,
        gains=Gains(jnp.full(3, kp, dtype), jnp.full(3, kd, dtype)),
        reference=reference,
        initial=InitialState(start.value, start.rate),
        actuation=ideal_actuation(dtype),
        dt=jnp.asarray(dt, dtype),
        num_steps=round(duration / dt),
        save_every=save_every,
        integrator=integrator,
    )
    trajectory = simulate(sim)
    status = np.asarray(trajectory.status)
    if np.any(status != 0):
        first = int(np.argmax(status != 0))
        raise ValueError(
            f"the excitation stopped at t = {float(trajectory.t[first]):.4g} s "
            f"({STATUS_NAMES.get(int(status[first]), status[first])}); reduce its amplitude"
        )
    data = Measurements(
        t=np.asarray(trajectory.t),
        theta=np.asarray(trajectory.theta),
        theta_rate=np.asarray(trajectory.theta_rate),
        tau=np.asarray(trajectory.tau),
    )
    return data, trajectory
