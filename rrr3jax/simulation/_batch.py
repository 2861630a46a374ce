"""Simulation layer: the jitted entry points, one robot (`simulate`) or a batch.

A batch is a mapping `{dotted name: values (B, ...)}` of the leaves that differ between
its B elements (see `rrr3jax.simulation.with_values`); everything else is shared.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from rrr3jax.simulation._leaves import with_values
from rrr3jax.simulation._rollout import Trajectory, rollout
from rrr3jax.simulation._simulation import Simulation
from rrr3jax.simulation._xla import COMPILER_OPTIONS, DEFAULT_CHUNK

simulate = jax.jit(rollout, compiler_options=COMPILER_OPTIONS)
"""Jitted `rollout`: `simulate(sim) -> Trajectory`, compiled once per structure of `sim`."""


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh (axis `"batch"`) for `simulate_batch` over `devices` (default: all)."""
    return Mesh(np.asarray(jax.devices() if devices is None else devices), ("batch",))


def _batch_size(batch: Mapping[str, jax.Array]) -> int:
    sizes = {np.shape(v)[0] if np.ndim(v) else None for v in batch.values()}
    if not batch or len(sizes) != 1 or None in sizes:
        raise ValueError(
            "a batch needs at least one name and values of one leading size B for every "
            f"name, got sizes {[np.shape(v) for v in batch.values()]}"
        )
    return sizes.pop()


def rollout_batch(
    sim: Simulation, batch: Mapping[str, jax.Array], *, chunk_size: int | None = DEFAULT_CHUNK
) -> Trajectory:
    """`rollout` of every element of a batch, in chunks of `chunk_size` elements.

    Element i is `with_values(sim, {name: values[i]})`. The chunks, each one `vmap`, run
    one after another (`lax.map`); one `vmap` where `chunk_size` is None or the batch is
    no larger.

    Args:
      sim: the nominal simulation; its other leaves are shared by every element.
      batch: `{dotted name: (B, ...) values}`, of one leading size B.
      chunk_size: elements per vmapped chunk (see `DEFAULT_CHUNK`).

    Returns:
      The `Trajectory` of every element, each leaf with a leading axis B.
    """
    size = _batch_size(batch)
    # The robot parameters go in per element even where the batch shares them: in the
    # loop, a shared value meets the batched state through broadcasts, while per element
    # everything runs vectorized alike (~1.4x faster for the task model, ~1.7x for the
    # paper model).
    params = jax.tree_util.tree_map(
        lambda x: jnp.broadcast_to(x, (size, *jnp.shape(x))), sim.params
    )

    def one(element):
        values, params = element
        return rollout(with_values(sim.replace(params=params), values))

    if chunk_size is None or size <= chunk_size:
        return jax.vmap(one)((dict(batch), params))
    return jax.lax.map(one, (dict(batch), params), batch_size=chunk_size)


@functools.partial(
    jax.jit, static_argnames=("chunk_size", "mesh"), compiler_options=COMPILER_OPTIONS
)
def simulate_batch(
    sim: Simulation,
    batch: Mapping[str, jax.Array],
    *,
    chunk_size: int | None = DEFAULT_CHUNK,
    mesh: Mesh | None = None,
) -> Trajectory:
    """Jitted `rollout_batch`, the batch split over the devices of `mesh` where one is given.

    Compiled once per structure of `sim`, set of names and shapes. With a 1-D `mesh`
    (see `batch_mesh`), the batch is padded to a multiple of its device count by
    repeating its first element, and each device runs its share in chunks of
    `chunk_size`.

    Examples:
      >>> import numpy as np
      >>> from rrr3jax import robots
      >>> from rrr3jax.simulation import Simulation, simulate_batch
      >>> sim = Simulation.from_config(robots.load("canonical-1")).replace(num_steps=10)
      >>> simulate_batch(sim, {"gains.kp": np.linspace(1.0, 8.0, 4)}).theta.shape
      (4, 11, 3)

    Raises:
      ValueError: for a mesh of more than one axis, or values of unequal batch sizes.
    """
    batch = {name: jnp.asarray(values) for name, values in batch.items()}
    local = functools.partial(rollout_batch, chunk_size=chunk_size)
    if mesh is None:
        return local(sim, batch)
    if len(mesh.axis_names) != 1:
        raise ValueError(f"mesh must have one axis, got axes {mesh.axis_names}; use batch_mesh()")
    size, count = _batch_size(batch), mesh.devices.size
    padding = -size % count
    if padding:
        batch = jax.tree_util.tree_map(
            lambda x: jnp.concatenate([x, jnp.repeat(x[:1], padding, 0)]), batch
        )
    spec = PartitionSpec(mesh.axis_names[0])
    sharded = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=(PartitionSpec(), spec),
        out_specs=spec,
        check_vma=False,  # robots are independent; the scan carries start unvarying
    )
    out = sharded(sim, batch)
    return jax.tree_util.tree_map(lambda x: x[:size], out) if padding else out
