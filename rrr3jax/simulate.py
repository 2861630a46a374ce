"""The positional entry points of earlier releases, on top of `rrr3jax.simulation`.

`rollout(model, controller, params, gains, reference, initial_pose, initial_pose_rate,
actuation, dt, *, num_steps, ...)` and its jitted and batched forms build a
`Simulation` and run it; new code builds the `Simulation` itself.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import Array
from jax.sharding import PartitionSpec

from rrr3jax import simulation
from rrr3jax.controllers.base import Controller, Gains
from rrr3jax.controllers.references import Reference
from rrr3jax.dynamics.base import Model
from rrr3jax.params import RobotParams
from rrr3jax.simulation import (
    COMPILER_OPTIONS,
    DEFAULT_CHUNK,
    Actuation,
    InitialState,
    Simulation,
    Trajectory,
    batch_mesh,
    ideal_actuation,
)

__all__ = [
    "COMPILER_OPTIONS",
    "DEFAULT_CHUNK",
    "Actuation",
    "Trajectory",
    "batch_mesh",
    "ideal_actuation",
    "rollout",
    "rollout_batch",
    "simulate",
    "simulate_batch",
]


def rollout(
    model: Model,
    controller: Controller,
    params: RobotParams,
    gains: Gains,
    reference: Reference,
    initial_pose: Array,
    initial_pose_rate: Array,
    actuation: Actuation,
    dt: Array,
    *,
    num_steps: int,
    save_every: int = 1,
    integrator: str = "rk4",
    control: str = "continuous",
    checkpoint: bool = False,
) -> Trajectory:
    """`rrr3jax.simulation.rollout` of the `Simulation` of these arguments.

    Raises:
      ValueError: as `Simulation` does.
    """
    sim = Simulation(
        model,
        controller,
        params,
        gains,
        reference,
        InitialState(initial_pose, initial_pose_rate),
        actuation,
        dt,
        num_steps=num_steps,
        save_every=save_every,
        integrator=integrator,
        control=control,
        checkpoint=checkpoint,
    )
    return simulation.rollout(sim)


simulate = jax.jit(
    rollout,
    static_argnames=("num_steps", "save_every", "integrator", "control", "checkpoint"),
    compiler_options=COMPILER_OPTIONS,
)
simulate.__doc__ = "Jitted `rollout`: " + (rollout.__doc__ or "")


def rollout_batch(
    model,
    controller,
    params,
    gains,
    reference,
    initial_pose,
    initial_pose_rate,
    actuation,
    dt,
    *,
    num_steps,
    save_every=1,
    integrator="rk4",
    control="continuous",
    chunk_size=DEFAULT_CHUNK,
) -> Trajectory:
    """`rollout` over a leading batch axis B, in chunks of `chunk_size` robots.

    `params`, `gains`, `reference`, `initial_pose` (B, 3), `initial_pose_rate` (B, 3)
    and `actuation` all carry the batch axis (broadcast them first); `model`,
    `controller` and `dt` are shared. The chunks, each one `vmap`, run one after
    another (`lax.map`); one `vmap` where `chunk_size` is None or the batch is no
    larger. The other arguments are those of `rollout`.

    Returns:
      The `Trajectory` of every robot, each leaf with a leading axis B.
    """
    run = functools.partial(
        rollout,
        model,
        controller,
        num_steps=num_steps,
        save_every=save_every,
        integrator=integrator,
        control=control,
    )
    batched = (params, gains, reference, initial_pose, initial_pose_rate, actuation)
    one = lambda leaves: run(*leaves, dt)  # noqa: E731
    if chunk_size is None or initial_pose.shape[0] <= chunk_size:
        return jax.vmap(one)(batched)
    return jax.lax.map(one, batched, batch_size=chunk_size)


@functools.partial(
    jax.jit,
    static_argnames=("num_steps", "save_every", "integrator", "control", "chunk_size", "mesh"),
    compiler_options=COMPILER_OPTIONS,
)
def simulate_batch(
    model,
    controller,
    params,
    gains,
    reference,
    initial_pose,
    initial_pose_rate,
    actuation,
    dt,
    *,
    num_steps,
    save_every=1,
    integrator="rk4",
    control="continuous",
    chunk_size=DEFAULT_CHUNK,
    mesh=None,
) -> Trajectory:
    """Jitted `rollout_batch`, the batch split over the devices of `mesh` where one is given.

    With a 1-D `mesh` (see `batch_mesh`), the batch is padded to a multiple of its
    device count by repeating the first robot, and each device runs its share in
    chunks of `chunk_size`. The other arguments are those of `rollout_batch`.

    Returns:
      The `Trajectory` of every robot, each leaf with a leading axis B.

    Raises:
      ValueError: for a mesh of more than one axis.
    """
    local = functools.partial(
        rollout_batch,
        num_steps=num_steps,
        save_every=save_every,
        integrator=integrator,
        control=control,
        chunk_size=chunk_size,
    )
    batched = (params, gains, reference, initial_pose, initial_pose_rate, actuation)
    dt = jnp.asarray(dt, initial_pose.dtype)
    if mesh is None:
        return local(model, controller, *batched, dt)
    if len(mesh.axis_names) != 1:
        raise ValueError(f"mesh must have one axis, got axes {mesh.axis_names}; use batch_mesh()")
    size, count = initial_pose.shape[0], mesh.devices.size
    padding = -size % count
    if padding:
        batched = jax.tree_util.tree_map(
            lambda x: jnp.concatenate([x, jnp.repeat(x[:1], padding, 0)]), batched
        )
    spec = PartitionSpec(mesh.axis_names[0])
    sharded = jax.shard_map(
        lambda m, c, b, step: local(m, c, *b, step),
        mesh=mesh,
        in_specs=(PartitionSpec(), PartitionSpec(), spec, PartitionSpec()),
        out_specs=spec,
        check_vma=False,  # robots are independent; the scan carries start unvarying
    )
    out = sharded(model, controller, batched, dt)
    return jax.tree_util.tree_map(lambda x: x[:size], out) if padding else out
