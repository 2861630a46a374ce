"""From a `Config` to the objects `simulate` takes: model, controller, gains, reference.

Examples:
  >>> from rrr3jax import robots
  >>> from rrr3jax.problem import build_problem
  >>> problem = build_problem(robots.load("canonical-1"))
  >>> type(problem.model).__name__, type(problem.controller).__name__, problem.num_steps
  ('ConstrainedModel', 'NoTorque', 1000)
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.config import Config, ConfigError
from rrr3jax.controllers import (
    PD,
    CircleTrajectory,
    ComputedTorque,
    Gains,
    JointSetpoint,
    NoTorque,
    OpenLoop,
    PDGravity,
    PoseSetpoint,
    read_torque_csv,
)
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.simulate import Actuation, Trajectory, rollout, simulate


@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything one simulation needs: the arguments of `rrr3jax.simulate.rollout`.

    Attributes:
      model: the dynamics model.
      controller: the controller.
      params: the robot, `RobotParams`.
      gains: the controller's `Gains`.
      reference: what the controller tracks.
      initial_pose: (3,) platform pose (x [m], y [m], phi [rad]) at t = 0.
      initial_pose_rate: (3,) platform twist [m/s, m/s, rad/s] at t = 0.
      actuation: torque saturation and sensor noise.
      dt: integrator step [s].
      num_steps: integrator steps.
      save_every: steps per saved sample.
      integrator: a name of `rrr3jax.integrators.NAMES`.
      control: "continuous" or "sampled" (see `rollout`).
    """

    model: object
    controller: object
    params: object
    gains: Gains
    reference: object
    initial_pose: jax.Array
    initial_pose_rate: jax.Array
    actuation: Actuation
    dt: float
    num_steps: int
    save_every: int
    integrator: str
    control: str

    def arguments(self) -> tuple:
        """Positional arguments of `rollout`, in order (model and controller first)."""
        return (
            self.model,
            self.controller,
            self.params,
            self.gains,
            self.reference,
            self.initial_pose,
            self.initial_pose_rate,
            self.actuation,
            self.dt,
        )

    def options(self) -> dict:
        """Static keyword arguments of `rollout`."""
        return dict(
            num_steps=self.num_steps,
            save_every=self.save_every,
            integrator=self.integrator,
            control=self.control,
        )

    def run(self, jit: bool = True) -> Trajectory:
        """Simulates the problem: `simulate` (jitted) by default, `rollout` with `jit=False`."""
        return (simulate if jit else rollout)(*self.arguments(), **self.options())


def build_model(config: Config, dtype):
    """The dynamics model `[model]` names: `PaperModel`, `ConstrainedModel` or `TaskModel`.

    Args:
      config: the configuration.
      dtype: float dtype of the paper model's linearization pose.
    """
    model = config.model
    if model.kind == "paper":
        return PaperModel(jnp.asarray(model.linearization_pose, dtype), reading=model.reading)
    return ConstrainedModel() if model.formulation == "constrained" else TaskModel()


def _joint_target(model, params, pose, dtype):
    state = model.initial_state(params, jnp.asarray(pose, dtype), jnp.zeros(3, dtype))
    return model.observe(params, state).theta


def build_reference(config: Config, model, params, dtype):
    """The reference of `[controller]`; without a target, the initial configuration held.

    The paper model's coordinates are deviations from its linearization pose (its
    observed pose is `X - X0`), so its pose set points are given as deviations too.

    Args:
      config: the configuration.
      model: the model `build_model` made (its initial state gives the joint angles).
      params: the robot, in `dtype`.
      dtype: float dtype of the reference's leaves.

    Raises:
      ConfigError: for a trajectory with the paper model.
    """
    c = config.controller
    paper = isinstance(model, PaperModel)
    origin = model.linearization_pose if paper else jnp.zeros(3, dtype)
    if c.trajectory is not None:
        if paper:
            where = "" if config.source == "<dict>" else f"{config.source}: "
            raise ConfigError(
                f"{where}controller.trajectory: the paper model tracks set points only (its "
                "coordinates are deviations from model.linearization_pose); use "
                "controller.target_pose or target_joints, or model.kind = 'full'"
            )
        tr = c.trajectory
        start = np.array([tr.center[0] + tr.radius, tr.center[1], tr.phi])
        return CircleTrajectory(
            jnp.asarray(tr.center, dtype),
            jnp.asarray(tr.radius, dtype),
            jnp.asarray(tr.period, dtype),
            jnp.asarray(tr.phi, dtype),
            _joint_target(model, params, start, dtype),
        )
    if c.target_joints is not None:
        return JointSetpoint(jnp.asarray(c.target_joints, dtype))
    target = c.target_pose if c.target_pose is not None else config.initial_pose
    pose = jnp.asarray(target, dtype)
    return PoseSetpoint(pose - origin, _joint_target(model, params, pose, dtype))


def build_controller(config: Config, model, dtype):
    """The controller of `[controller]`; open loop reads its torque file here.

    Args:
      config: the configuration.
      model: the model (held by gravity compensation and computed torque).
      dtype: float dtype of an open-loop controller's samples.
    """
    c = config.controller
    if c.kind == "none":
        return NoTorque()
    if c.kind == "pd":
        return PD()
    if c.kind == "pd_gravity":
        return PDGravity(model)
    if c.kind == "computed_torque":
        return ComputedTorque(model, space=c.space or "joint")
    times, torques = read_torque_csv(c.torque_file, duration=config.simulation.duration)
    return OpenLoop(jnp.asarray(times, dtype), jnp.asarray(torques, dtype))


def build_problem(config: Config, dtype=None) -> Problem:
    """A `Problem` from a config, every array in `dtype` (default: JAX's default float).

    The control mode is "sampled" where the config asks for sensor noise, else
    "continuous".
    """
    dtype = dtype or jnp.result_type(float)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), config.params)
    model = build_model(config, dtype)
    c = config.controller
    kp = c.kp if c.kp is not None else np.zeros(3)
    kd = c.kd if c.kd is not None else np.zeros(3)
    noise = c.noise_std if c.noise_std is not None else np.zeros(3)
    limit = c.torque_limit if c.torque_limit is not None else np.full(3, np.inf)
    actuation = Actuation(
        jnp.asarray(limit, dtype),
        jnp.asarray(noise, dtype),
        jax.random.key_data(jax.random.key(c.noise_seed)),
    )
    sim = config.simulation
    return Problem(
        model=model,
        controller=build_controller(config, model, dtype),
        params=params,
        gains=Gains(jnp.asarray(kp, dtype), jnp.asarray(kd, dtype)),
        reference=build_reference(config, model, params, dtype),
        initial_pose=jnp.asarray(config.initial_pose, dtype),
        initial_pose_rate=jnp.asarray(config.initial_velocity, dtype),
        actuation=actuation,
        dt=sim.dt,
        num_steps=sim.num_steps,
        save_every=sim.save_every,
        integrator=sim.integrator,
        control="sampled" if np.any(noise > 0) else "continuous",
    )
