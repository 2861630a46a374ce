"""Simulation layer: the model, controller, reference and actuation a `Config` names.

What `Simulation.from_config` assembles; each builder reads one table of the config.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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
from rrr3jax.robots.config import Config, ConfigError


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


def build_gains(config: Config, dtype) -> Gains:
    """The `Gains` of `[controller]` (zero where a gain is not given)."""
    c = config.controller
    kp = c.kp if c.kp is not None else np.zeros(3)
    kd = c.kd if c.kd is not None else np.zeros(3)
    return Gains(jnp.asarray(kp, dtype), jnp.asarray(kd, dtype))


def build_actuation(config: Config, dtype) -> tuple[jax.Array, jax.Array, jax.Array]:
    """`(torque_limit, noise_std, key data)` of `[controller]`: infinite limits and no
    noise where not given."""
    c = config.controller
    noise = c.noise_std if c.noise_std is not None else np.zeros(3)
    limit = c.torque_limit if c.torque_limit is not None else np.full(3, np.inf)
    key = jax.random.key_data(jax.random.key(c.noise_seed))
    return jnp.asarray(limit, dtype), jnp.asarray(noise, dtype), key
