"""Sweeps layer: batched sweeps of a `Simulation` over any of its leaves.

`sweep(sim, batch, options)` simulates every element of a `Batch`
(`rrr3jax.sweeps.batches.grid` or `samples`) and keeps its response metrics. The batch
names leaves of `sim` by their paths in the tree, written with dots
(`rrr3jax.simulation.resolve`):

- robot parameters: `geometry.<field>`, `inertia.<field>`, `gravity`
  (a `params.` prefix is accepted);
- gains: `gains.kp`, `gains.kd`; initial state: `initial.pose`,
  `initial.pose_rate` (also spelled `initial_pose`, `initial_pose_rate`);
- the reference's leaves: `reference.<field>` (e.g. `reference.pose_target`);
- actuation: `actuation.torque_limit`, `actuation.noise_std`.

A name may end in an index, `gains.kp[0]` or `geometry.base[2,1]`, to set one
element; a scalar value given for a vector leaf broadcasts (`gains.kp` = 5 sets
all three joints). A unique last part is enough (`kp`, `platform_mass`).
Everything not swept keeps the value of `sim`. Where the geometry, a pose of
the reference or the initial state is swept, the reference's joint angles
(`PoseSetpoint.theta`, `JointStep.theta`, `CircleTrajectory.theta_start`) are
recomputed for each element (`rrr3jax.simulation.refresh_reference`), so a joint
controller still aims at the same pose, and a joint step starts from each
element's initial pose. Other derived values are not: the link inertias stay
those of `sim` when lengths or masses are swept, and a set point stays where
`sim` has it when the initial state is swept.

How it runs: the swept values are written into per-element NumPy copies of the
leaves of `rrr3jax.simulation.ELEMENT_FIELDS` of `sim` on the host, so one
compiled program, `jax.vmap` of `rollout` and `response_metrics` over every
one of those leaves (`rrr3jax.simulation.batch_axes`), serves any choice of
names. It is compiled once per tree structure, leaf shapes and chunk size and
reused by later sweeps of the same shapes (a few programs are kept). The batch
runs in chunks of that size (the last one padded by repeating its first
element), each chunk split over the devices of a 1-D mesh (`jax.shard_map`,
batch axis `"batch"`). With `jax.distributed` initialized the mesh spans every
process's devices: every process runs the same loop, places only its own
shards, and gets the metrics back replicated. Only
`rrr3jax.simulation.metrics.ResponseMetrics` (and optionally decimated trajectory fields)
are kept per element. `rrr3jax.sweeps.store` runs a sweep into a folder that an
interrupted run resumes.

Examples:
  >>> import numpy as np
  >>> from rrr3jax import robots
  >>> from rrr3jax.sweeps.batches import grid
  >>> from rrr3jax.simulation import Simulation
  >>> from rrr3jax.sweeps import SweepOptions, sweep
  >>> config = robots.load("canonical-1")
  >>> sim = Simulation.from_config(config).replace(num_steps=20)
  >>> result = sweep(sim, grid({"kp": [1.0, 2.0], "inertia.platform_mass": [0.3, 0.6]}))
  >>> result.leaves, result.on_grid("status").tolist()
  (('gains.kp', 'inertia.platform_mass'), [[0, 0], [0, 0]])
"""

from rrr3jax.sweeps import store as store
from rrr3jax.sweeps._sweep import MAX_AUTO_CHUNK_PER_DEVICE as MAX_AUTO_CHUNK_PER_DEVICE
from rrr3jax.sweeps._sweep import TRAJECTORY_FIELDS as TRAJECTORY_FIELDS
from rrr3jax.sweeps._sweep import WORKSPACE_FACTOR as WORKSPACE_FACTOR
from rrr3jax.sweeps._sweep import Chunk as Chunk
from rrr3jax.sweeps._sweep import Plan as Plan
from rrr3jax.sweeps._sweep import SweepOptions as SweepOptions
from rrr3jax.sweeps._sweep import SweepResult as SweepResult
from rrr3jax.sweeps._sweep import default_memory_limit as default_memory_limit
from rrr3jax.sweeps._sweep import element_bytes as element_bytes
from rrr3jax.sweeps._sweep import plan as plan
from rrr3jax.sweeps._sweep import sweep as sweep
from rrr3jax.sweeps.batches import Batch as Batch
from rrr3jax.sweeps.batches import grid as grid
from rrr3jax.sweeps.batches import samples as samples

__all__ = [
    "Batch",
    "Chunk",
    "MAX_AUTO_CHUNK_PER_DEVICE",
    "Plan",
    "SweepOptions",
    "SweepResult",
    "TRAJECTORY_FIELDS",
    "WORKSPACE_FACTOR",
    "default_memory_limit",
    "element_bytes",
    "grid",
    "plan",
    "samples",
    "sweep",
]
