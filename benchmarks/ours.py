"""rrr3jax on the scenario of `common`: its `Simulation`, compiled batched rollouts, gradients.

Simulators (`KINDS`):
- `"task"`: `TaskModel()` (the fast full-model formulation);
- `"constrained"`: `ConstrainedModel()` (the robust one);
- `"paper"`: `PaperModel(home)` (eq. 31).

All with `JointSetpoint` + `PD()`, continuous control, RK4 and `save_every = num_steps`
(the trajectory keeps the initial and the final sample only). The robots of a batch
differ in their set points only (`VARIED`): `rrr3jax.simulation.simulate_batch(sim,
{"reference.theta": targets})`, in its default chunks (`DEFAULT_CHUNK`) unless
`chunk_size` is given, and with a `mesh` the batch split over its devices.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from common import DT, KD, KP, NUM_STEPS, ROBOT, set_point_poses

from rrr3jax import robots
from rrr3jax.controllers import PD, Gains, JointSetpoint
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.reduced import assemble
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.simulation import (
    DEFAULT_CHUNK,
    InitialState,
    Simulation,
    ideal_actuation,
    resolve,
    rollout,
    simulate,
    simulate_batch,
    with_values,
)

KINDS = ("task", "constrained", "paper")
DTYPES = {"float64": jnp.float64, "float32": jnp.float32}
VARIED = "reference.theta"
"""The leaf in which the robots of a batch differ: their PD set points (B, 3)."""


@functools.cache
def robot(dtype_name: str):
    """`(params, home pose)` of canonical-1 in a dtype."""
    config = robots.load(ROBOT, dtype=DTYPES[dtype_name])
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, DTYPES[dtype_name]), config.params)
    return params, jnp.asarray(config.initial_pose, DTYPES[dtype_name])


def model_of(kind: str, dtype_name: str):
    """The rrr3jax model of a simulator kind."""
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


def set_points(dtype_name: str, batch: int) -> jnp.ndarray:
    """PD targets (B, 3) of the batch [rad] (the same for every kind)."""
    params, home = robot(dtype_name)
    return jnp.asarray(
        joint_angles(set_point_poses(np.asarray(home), batch), dtype_name), params.gravity.dtype
    )


def simulation(
    kind: str,
    dtype_name: str = "float64",
    *,
    num_steps: int = NUM_STEPS,
    dt: float = DT,
    save_every: int | None = None,
    checkpoint: bool = False,
    model=None,
    stage_loop: bool | None = None,
) -> Simulation:
    """One robot of the scenario, the robot of a batch of 1 (`set_points(dtype, 1)`).

    Args:
      kind: a simulator of `KINDS`.
      dtype_name: a key of `DTYPES`.
      num_steps: steps of the rollout.
      dt: integrator step [s].
      save_every: steps per saved sample (default `num_steps`: the final sample only).
      checkpoint: `Simulation.checkpoint`.
      model: the dynamics (default `model_of(kind, dtype_name)`).
      stage_loop: `Simulation.stage_loop`.
    """
    params, home = robot(dtype_name)
    dtype = params.gravity.dtype
    return Simulation(
        model=model_of(kind, dtype_name) if model is None else model,
        controller=PD(),
        params=params,
        gains=Gains(jnp.full(3, KP, dtype), jnp.full(3, KD, dtype)),
        reference=JointSetpoint(set_points(dtype_name, 1)[-1]),
        initial=InitialState(home, jnp.zeros(3, dtype)),
        actuation=ideal_actuation(dtype),
        dt=jnp.asarray(dt, dtype),
        num_steps=num_steps,
        save_every=save_every or num_steps,
        checkpoint=checkpoint,
        stage_loop=stage_loop,
    )


def batched(
    kind: str, dtype_name: str, batch: int, num_steps: int = NUM_STEPS
) -> tuple[Simulation, dict]:
    """`(sim, {VARIED: set points (B, 3)})`: the arguments of `simulate_batch` for a batch."""
    return simulation(kind, dtype_name, num_steps=num_steps), {
        VARIED: set_points(dtype_name, batch)
    }


def stacked(sim: Simulation, values: Mapping[str, jax.Array]) -> Simulation:
    """`sim` with the named leaves replaced by their batched values (B, ...): the
    argument of `jax.vmap(f, in_axes=(batch_axes(sim, values),))`."""
    paths = {resolve(sim, name).path: jnp.asarray(v) for name, v in values.items()}
    return jax.tree_util.tree_map_with_path(lambda path, leaf: paths.get(path, leaf), sim)


def compile_rollout(sim: Simulation, values, chunk_size="default", mesh=None):
    """`(compiled, {"lower_s", "compile_s"})` of `simulate_batch(sim, values, ...)`, trace +
    lower and XLA compile timed apart; call it as `compiled(sim, values)`."""
    start = time.perf_counter()
    chunk = DEFAULT_CHUNK if chunk_size == "default" else chunk_size
    lowered = simulate_batch.lower(sim, values, chunk_size=chunk, mesh=mesh)
    lowered_at = time.perf_counter()
    compiled = lowered.compile()
    done = time.perf_counter()
    return compiled, dict(lower_s=lowered_at - start, compile_s=done - lowered_at)


def final_pose(output) -> np.ndarray:
    """Final poses (B, 3) from a compiled rollout's output."""
    return np.asarray(output.pose[:, -1])


def state_dtype(output) -> str:
    """The dtype a compiled rollout's state ran in."""
    return str(output.final_state.position.dtype)


# --- Trajectories for the accuracy check ------------------------------------------------------


def theta_trajectory(kind: str, dtype_name: str, dt: float, num_steps: int, save_every: int):
    """Actuated angles (num_steps / save_every + 1, 3) of `simulation(kind, dtype_name)`."""
    sim = simulation(kind, dtype_name, num_steps=num_steps, dt=dt, save_every=save_every)
    return np.asarray(simulate(sim).theta, np.float64)


# --- Gradients --------------------------------------------------------------------------------

GRADIENT_SLICES = {
    "gains.kp": slice(0, 3),
    "gains.kd": slice(3, 6),
    "inertia.rotor": slice(6, 9),
    "inertia.proximal_mass": slice(9, 12),
    "inertia.platform_mass": 12,
}
"""The 13 differentiated values: each leaf's entries in the parameter vector."""
GRADIENT_LEAVES = tuple(
    name if isinstance(part, int) else f"{name}[0:{part.stop - part.start}]"
    for name, part in GRADIENT_SLICES.items()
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
    stage_loop: bool | None = None,
):
    """`loss(p (13,)) -> ()`: final-state error of a rollout of `num_steps` steps,
    `|theta(T) - theta_set|^2 + 0.01 |thetadot(T)|^2`, with the 13 leaves set from p
    (`GRADIENT_SLICES`) in `simulation(kind, ...)` (of `model`, default `model_of(kind)`,
    and `stage_loop`)."""
    sim = simulation(
        kind,
        dtype_name,
        num_steps=num_steps,
        save_every=save_every,
        checkpoint=checkpoint,
        model=model,
        stage_loop=stage_loop,
    )
    target = sim.reference.theta

    def loss(p):
        values = {name: p[part] for name, part in GRADIENT_SLICES.items()}
        trajectory = rollout(with_values(sim, values))
        theta, theta_rate = trajectory.theta[-1], trajectory.theta_rate[-1]
        return jnp.sum((theta - target) ** 2) + 0.01 * jnp.sum(theta_rate**2)

    return loss
