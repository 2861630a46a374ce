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
    JointStep,
    NoTorque,
    OpenLoop,
    PDGravity,
    PoseSetpoint,
    read_torque_csv,
)
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.robots.config import Config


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


def joint_angles(model, params, pose: jax.Array) -> jax.Array:
    """The model's joint angles (3,) [rad] at a platform pose (3,) at rest (for the paper
    model, those of its linear map, `theta0 + J^-1 (X - X0)`)."""
    state = model.initial_state(params, pose, jnp.zeros_like(pose))
    return model.observe(params, state).theta


def build_reference(config: Config, model, params, dtype):
    """The reference of `[controller]`; without a target, the initial configuration held.

    Targets are absolute joint angles and poses for every model; a `joint_step` is
    taken from the model's joint angles at the initial pose.

    Args:
      config: the configuration.
      model: the model `build_model` made (its initial state gives the joint angles).
      params: the robot, in `dtype`.
      dtype: float dtype of the reference's leaves.
    """
    c = config.controller
    if c.trajectory is not None:
        tr = c.trajectory
        start = jnp.asarray([tr.center[0] + tr.radius, tr.center[1], tr.phi], dtype)
        return CircleTrajectory(
            jnp.asarray(tr.center, dtype),
            jnp.asarray(tr.radius, dtype),
            jnp.asarray(tr.period, dtype),
            jnp.asarray(tr.phi, dtype),
            joint_angles(model, params, start),
        )
    if c.target_joints is not None:
        return JointSetpoint(jnp.asarray(c.target_joints, dtype))
    if c.joint_step is not None:
        step = jnp.asarray(c.joint_step, dtype)
        initial = joint_angles(model, params, jnp.asarray(config.initial_pose, dtype))
        return JointStep(step, initial + step)
    target = c.target_pose if c.target_pose is not None else config.initial_pose
    pose = jnp.asarray(target, dtype)
    return PoseSetpoint(pose, joint_angles(model, params, pose))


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
