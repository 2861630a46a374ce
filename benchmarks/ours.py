"""rrr3jax on the scenario of `common`: batched arguments, compiled rollouts, gradients.

Simulators (`KINDS`):
- `"task"`: `TaskModel()` (the fast full-model formulation), `rrr3jax.simulate.simulate_batch`;
- `"constrained"`: `ConstrainedModel()` (the robust one), same entry point;
- `"paper"`: `PaperModel(home)` (eq. 31), same entry point.

All with `JointSetpoint` + `PD()`, continuous control, RK4, `save_every = num_steps`
(the trajectory keeps the initial and the final sample only), `simulate_batch`'s
default chunks (`DEFAULT_CHUNK`) unless `chunk_size` is given, and with a `mesh`
the batch split over its devices.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np
from common import KD, KP, ROBOT, set_point_poses

from rrr3jax import robots
from rrr3jax.controllers import PD, Gains, JointSetpoint
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.reduced import assemble
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.simulate import (
    DEFAULT_CHUNK,
    ideal_actuation,
    rollout,
    simulate,
    simulate_batch,
)

KINDS = ("task", "constrained", "paper")
DTYPES = {"float64": jnp.float64, "float32": jnp.float32}


@functools.cache
def robot(dtype_name: str):
    """`(params, home pose)` of canonical-1 in a dtype."""
    config = robots.load(ROBOT, dtype=DTYPES[dtype_name])
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, DTYPES[dtype_name]), config.params)
    return params, jnp.asarray(config.initial_pose, DTYPES[dtype_name])


def model_of(kind: str, dtype_name: str):
    """The rrr3jax model of a simulator kind (the prototype uses `TaskModel`'s threshold)."""
    if kind == "paper":
        return PaperModel(robot(dtype_name)[1])
    return ConstrainedModel() if kind == "constrained" else TaskModel()


def joint_angles(poses: np.ndarray, dtype_name: str = "float64") -> np.ndarray:
    """rrr3jax's actuated angles (B, 3) of poses (B, 3), on the task model's branch."""
    params, _ = robot(dtype_name)
    zeros = jnp.zeros(3, params.gravity.dtype)
    theta = jax.jit(jax.vmap(lambda pose: assemble(params, pose, zeros).q[:3]))(
        jnp.asarray(poses, params.gravity.dtype)
    )
    return np.asarray(theta)


def set_points(kind: str, dtype_name: str, batch: int) -> jnp.ndarray:
    """PD targets (B, 3) of the batch (deviations from the linearization for the paper model)."""
    params, home = robot(dtype_name)
    theta = jnp.asarray(
        joint_angles(set_point_poses(np.asarray(home), batch), dtype_name), params.gravity.dtype
    )
    if kind == "paper":
        theta = theta - model_of(kind, dtype_name).linearization(params)[0]
    return theta


def batched_arguments(kind: str, dtype_name: str, batch: int, set_point=None):
    """Positional arguments of `simulate_batch` (model and controller included) for a batch."""
    params, home = robot(dtype_name)
    dtype = params.gravity.dtype
    broadcast = lambda x: jnp.broadcast_to(jnp.asarray(x), (batch,) + jnp.shape(x))  # noqa: E731
    target = set_points(kind, dtype_name, batch) if set_point is None else set_point
    gains = Gains(jnp.full(3, KP, dtype), jnp.full(3, KD, dtype))
    return (
        model_of(kind, dtype_name),
        PD(),
        jax.tree_util.tree_map(broadcast, params),
        jax.tree_util.tree_map(broadcast, gains),
        JointSetpoint(jnp.asarray(target, dtype)),
        broadcast(home),
        broadcast(jnp.zeros(3, dtype)),
        jax.tree_util.tree_map(broadcast, ideal_actuation(dtype)),
        1e-3,
    )


def compile_rollout(
    kind: str, args, num_steps: int, chunk_size="default", mesh=None, integrator="rk4"
):
    """`(compiled, {"lower_s", "compile_s"})`: trace+lower and XLA compile timed apart."""
    start = time.perf_counter()
    chunk = DEFAULT_CHUNK if chunk_size == "default" else chunk_size
    lowered = simulate_batch.lower(
        *args,
        num_steps=num_steps,
        save_every=num_steps,
        chunk_size=chunk,
        mesh=mesh,
        integrator=integrator,
    )
    lowered_at = time.perf_counter()
    compiled = lowered.compile()
    done = time.perf_counter()
    return compiled, dict(lower_s=lowered_at - start, compile_s=done - lowered_at)


def final_pose(kind: str, output) -> np.ndarray:
    """Final poses (B, 3) (deviations for the paper model) from a compiled rollout's output."""
    return np.asarray(output.pose[:, -1])


def state_dtype(kind: str, output) -> str:
    return str(output.final_state.position.dtype)


# --- Trajectories for the accuracy check ------------------------------------------------------


def theta_trajectory(kind: str, dtype_name: str, dt: float, num_steps: int, save_every: int):
    """Actuated angles (num_steps / save_every + 1, 3) of the robot with step scale 1."""
    params, home = robot(dtype_name)
    dtype = params.gravity.dtype
    model = model_of(kind, dtype_name)
    target = set_points(kind, dtype_name, 1)[-1]
    gains = Gains(jnp.full(3, KP, dtype), jnp.full(3, KD, dtype))
    trajectory = simulate(
        model,
        PD(),
        params,
        gains,
        JointSetpoint(target),
        home,
        jnp.zeros(3, dtype),
        ideal_actuation(dtype),
        dt,
        num_steps=num_steps,
        save_every=save_every,
    )
    theta = np.asarray(trajectory.theta, np.float64)
    if kind == "paper":
        theta = theta + np.asarray(model.linearization(params)[0])
    return theta


# --- Gradients --------------------------------------------------------------------------------

GRADIENT_LEAVES = (
    "gains.kp[0:3]",
    "gains.kd[0:3]",
    "inertia.rotor[0:3]",
    "inertia.proximal_mass[0:3]",
    "inertia.platform_mass",
)


def parameter_vector(dtype_name: str = "float64") -> np.ndarray:
    """The 13 differentiated values at canonical-1 (order of `GRADIENT_LEAVES`)."""
    params, _ = robot(dtype_name)
    i = params.inertia
    return np.concatenate(
        [
            np.full(3, KP),
            np.full(3, KD),
            np.asarray(i.rotor),
            np.asarray(i.proximal_mass),
            [float(i.platform_mass)],
        ]
    )


def make_loss(
    kind: str,
    num_steps: int,
    dtype_name: str = "float64",
    checkpoint: bool = False,
    save_every: int | None = None,
    model=None,
):
    """`loss(p (13,)) -> ()`: final-state error of a rollout of `num_steps` steps,
    `|theta(T) - theta_set|^2 + 0.01 |thetadot(T)|^2`, with the 13 leaves set from p
    (of `model`, default `model_of(kind)`)."""
    params, home = robot(dtype_name)
    dtype = params.gravity.dtype
    model = model_of(kind, dtype_name) if model is None else model
    target = set_points(kind, dtype_name, 1)[-1]
    save_every = save_every or num_steps

    def loss(p):
        inertia = params.inertia._replace(rotor=p[6:9], proximal_mass=p[9:12], platform_mass=p[12])
        robot_params = params._replace(inertia=inertia)
        gains = Gains(p[0:3], p[3:6])
        args = (
            robot_params,
            gains,
            JointSetpoint(target),
            home,
            jnp.zeros(3, dtype),
            ideal_actuation(dtype),
            1e-3,
        )
        trajectory = rollout(
            model, PD(), *args, num_steps=num_steps, save_every=save_every, checkpoint=checkpoint
        )
        theta, theta_rate = trajectory.theta[-1], trajectory.theta_rate[-1]
        return jnp.sum((theta - target) ** 2) + 0.01 * jnp.sum(theta_rate**2)

    return loss
