"""Batched sweeps over robot parameters, gains, initial states and references.

A sweep takes one `Problem` (see `rrr3jax.problem`) and a `Batch` of values
(`rrr3jax.batches.grid` or `samples`) for some of its leaves, addressed by dotted
names (`rrr3jax.leaves`):

- robot parameters: `geometry.<field>`, `inertia.<field>`, `gravity`
  (a `params.` prefix is accepted);
- gains: `gains.kp`, `gains.kd`; initial state: `initial_pose`, `initial_pose_rate`;
- the reference's leaves: `reference.<field>` (e.g. `reference.pose_target`);
- actuation: `actuation.torque_limit`, `actuation.noise_std`.

A name may end in an index, `gains.kp[0]` or `geometry.base[2,1]`, to set one
element; a scalar value given for a vector leaf broadcasts (`gains.kp` = 5 sets
all three joints). A unique last component is enough (`kp`, `platform_mass`).
Everything not swept keeps the problem's value. Where the geometry or a pose of
the reference is swept, the reference's joint angles (`PoseSetpoint.theta`,
`CircleTrajectory.theta_start`) are recomputed for each element, so a joint
controller still aims at the same pose. Other derived values are not: the link
inertias stay those of the problem when lengths or masses are swept, and a
swept initial state leaves the reference where the problem put it.

For the paper model, `reference.pose_target` and the joint angles are
deviations from its linearization pose, as `build_problem` makes them.

How it runs: the swept values are written into per-element copies of the
problem's arguments on the host, so one compiled program, `vmap` of
`rollout` and `response_metrics` over every argument leaf, serves any choice
of names; it is compiled once per problem structure and chunk size and reused
by later sweeps of the same shapes. The batch runs in chunks of that size (the
last one padded by repeating its first element), each chunk split over all
devices of a 1-D mesh (`jax.sharding.NamedSharding`, batch axis `"batch"`).
With `jax.distributed` initialized the mesh spans every process's devices:
every process runs the same loop, places only its own shards, and gets the
metrics back replicated. Only `rrr3jax.metrics.ResponseMetrics` (and
optionally decimated trajectory fields) are kept per element.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from rrr3jax.batches import Batch
from rrr3jax.leaves import JOINT_LEAVES, Leaf, refresh_reference, resolve, set_leaf
from rrr3jax.metrics import METRIC_NAMES, response_metrics
from rrr3jax.problem import Problem
from rrr3jax.simulate import COMPILER_OPTIONS, DEFAULT_CHUNK, Trajectory, rollout

WORKSPACE_FACTOR = 4
"""Peak memory of one element over the size of its saved trajectory: the scan's
stacked states and the per-sample diagnostics are a few times the samples."""
MAX_AUTO_CHUNK_PER_DEVICE = DEFAULT_CHUNK
"""Largest automatic chunk per device: a larger one falls out of cache and runs slower
(see `rrr3jax.simulate.DEFAULT_CHUNK`), and smaller chunks report progress more often."""


def element_bytes(problem: Problem, keep: Sequence[str] = (), keep_every: int = 1) -> int:
    """Estimated peak memory [bytes] of one element: `WORKSPACE_FACTOR` times its saved
    trajectory (at most 3 numbers per field and sample), plus the kept samples."""
    itemsize = np.asarray(problem.initial_pose).dtype.itemsize
    saved = problem.num_steps // problem.save_every + 1
    fields = len(Trajectory._fields) - 1
    kept = len(keep) * 3 * (-(-saved // keep_every))
    return int((WORKSPACE_FACTOR * saved * fields * 3 + kept) * itemsize)


def default_memory_limit(devices) -> int:
    """Memory a sweep may use per device [bytes]: half the accelerator memory where
    JAX reports it, else a quarter of the host memory shared by the local devices."""
    try:
        stats = devices[0].memory_stats() or {}
    except Exception:  # not every backend implements memory_stats
        stats = {}
    if "bytes_limit" in stats:
        return int(0.5 * stats["bytes_limit"])
    host = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    local = sum(d.process_index == jax.process_index() for d in devices) or 1
    return int(0.25 * host / local)


class Chunk(NamedTuple):
    """A finished chunk, as `sweep` hands it to `on_chunk`.

    Attributes:
      index: the chunk's number, from 0. start, stop: its elements `start:stop` of the batch.
      metrics: `{name: (stop - start,)}` for every field of `ResponseMetrics`.
      trajectories: `{field: (stop - start, samples, ...)}` the kept fields.
      seconds: wall time from its dispatch to its results on the host [s].
    """

    index: int
    start: int
    stop: int
    metrics: dict[str, np.ndarray]
    trajectories: dict[str, np.ndarray]
    seconds: float


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """The outcome of `sweep`.

    Attributes:
      batch: the `Batch` swept; `leaves`: the resolved names, in batch order.
      metrics: `{name: (size,)}` for every field of `ResponseMetrics`; NaN (status -1)
        for elements of skipped chunks.
      trajectories: `{field: (size, samples, ...)}` kept fields, every `keep_every`-th sample.
      computed: (size,) bool, the elements computed by this call.
      chunk_size, num_chunks, num_devices: how it ran. compile_seconds, run_seconds: times.
      traces: how often the chunk program was traced in this call: 1, or 0 where a
        program compiled for the same structure and shapes was reused.
      steps_per_element: integrator steps of one element.
    """

    batch: Batch
    leaves: tuple[str, ...]
    metrics: dict[str, np.ndarray]
    trajectories: dict[str, np.ndarray]
    computed: np.ndarray
    chunk_size: int
    num_chunks: int
    num_devices: int
    compile_seconds: float
    run_seconds: float
    traces: int
    steps_per_element: int

    def on_grid(self, name: str) -> np.ndarray:
        """Metric `name` reshaped to the batch's shape."""
        return self.metrics[name].reshape(self.batch.shape)

    def best(self, name: str, maximize: bool = False) -> int | None:
        """Index of the best OK element by metric `name` (None if no OK finite one)."""
        values = self.metrics[name].astype(float)
        ok = (self.metrics["status"] == 0) & np.isfinite(values)
        if not ok.any():
            return None
        scores = np.where(ok, -values if maximize else values, np.inf)
        return int(np.argmin(scores))

    def columns(self) -> dict[str, np.ndarray]:
        """A table: one (size,) column per swept scalar (`name[i]` for vector values),
        then the metrics."""
        table = {}
        values = self.batch.rows(0, self.batch.size)
        for name, value in zip(self.leaves, values, strict=True):
            flat = value.reshape(len(value), -1)
            if flat.shape[1] == 1:
                table[name] = flat[:, 0]
            else:
                shape = value.shape[1:]
                for k, index in enumerate(np.ndindex(*shape)):
                    table[f"{name}[{','.join(map(str, index))}]"] = flat[:, k]
        return table | self.metrics


class _Root(NamedTuple):
    """A holder, so a bare array (an initial state) is set like a field."""

    value: Any


def _place(tree, sharding: NamedSharding):
    """Global arrays from host arrays that every process holds whole: one transfer in
    a single process, each process's own shards under `jax.distributed`."""
    if jax.process_count() == 1:
        return jax.device_put(tree, sharding)

    def place(array):
        array = np.asarray(array)
        return jax.make_array_from_callback(array.shape, sharding, lambda index: array[index])

    return jax.tree_util.tree_map(place, tree)


_BATCHED = (False, False, True, True, True, True, True, True, False)
_COMPILED: dict = {}  # compiled chunk programs by structure, most recent last
_MAX_COMPILED = 8


def _chunk_program(options: dict, keep: tuple[str, ...], keep_every: int, counter: list):
    """`(arguments, refresh) -> (metrics, kept)` over a leading batch axis of the
    batched arguments (`_BATCHED`); `refresh` () bool recomputes reference joints."""

    def element(arguments, refresh):
        counter[0] += 1
        model, params, reference = arguments[0], arguments[2], arguments[4]
        fresh = refresh_reference(model, params, reference)
        reference = jax.tree_util.tree_map(lambda a, b: jnp.where(refresh, a, b), fresh, reference)
        arguments = (*arguments[:4], reference, *arguments[5:])
        trajectory = rollout(*arguments, **options)
        target = jax.vmap(lambda t: reference.joints(params, t).value)(trajectory.t)
        metrics = response_metrics(trajectory, target)._asdict()
        kept = {field: getattr(trajectory, field)[::keep_every] for field in keep}
        return metrics, kept

    axes = tuple(0 if batched else None for batched in _BATCHED)
    return jax.vmap(element, in_axes=(axes, None))


class Plan(NamedTuple):
    """How a sweep will run: the resolved leaves and the chunking.

    Attributes:
      leaves: one resolved leaf per batch name. devices: the mesh's devices.
      chunk_size: elements a chunk (the last may hold fewer). padded: elements a
        compiled call (chunk_size rounded up to a multiple of the device count).
      num_chunks: chunks in the batch. refresh: whether reference joints are recomputed.
    """

    leaves: tuple[Leaf, ...]
    devices: tuple[Any, ...]
    chunk_size: int
    padded: int
    num_chunks: int
    refresh: bool


def plan(
    problem: Problem,
    batch: Batch,
    *,
    chunk_size: int | None = None,
    memory_limit: int | None = None,
    keep: Sequence[str] = (),
    keep_every: int = 1,
    devices: Sequence[Any] | None = None,
) -> Plan:
    """Checks a sweep before anything runs (arguments as in `sweep`) and returns how it
    will run: the resolved leaves, the devices and the chunk size.

    Raises:
      ValueError: an unknown leaf, a value of the wrong shape, or an element too large
        for `memory_limit`.
    """
    leaves = tuple(resolve(problem, name) for name in batch.names)
    seen = [leaf.name for leaf in leaves]
    if len(set(seen)) < len(seen):
        raise ValueError(f"a leaf is swept twice ({', '.join(seen)}); give each name once")
    for leaf, values in zip(leaves, batch.values, strict=True):
        if values.shape[1:] not in ((), leaf.shape):
            raise ValueError(
                f"{leaf.name}: each value must be a number or of shape {leaf.shape}, got "
                f"shape {values.shape[1:]}"
            )
    fields = [f for f in Trajectory._fields if f != "final_state"]
    if unknown := [f for f in keep if f not in fields]:
        raise ValueError(f"keep: unknown fields {unknown}; choose from {', '.join(fields)}")
    if keep_every < 1:
        raise ValueError(f"keep_every must be >= 1, got {keep_every}")

    devices = tuple(jax.devices() if devices is None else devices)
    count = len(devices)
    limit = default_memory_limit(devices) if memory_limit is None else int(memory_limit)
    per_element = element_bytes(problem, keep, keep_every)
    fits = limit // per_element
    if fits < 1:
        raise ValueError(
            f"one element needs about {per_element / 2**20:.2f} MiB, more than the memory "
            f"limit of {limit / 2**20:.2f} MiB per device even at chunk size 1; shorten the "
            "duration, raise save_every, keep fewer trajectory fields or raise memory_limit"
        )
    kept = element_bytes(problem, keep, keep_every) - element_bytes(problem)
    held = batch.size * (8 * len(METRIC_NAMES) + kept)
    if held > 4 * limit * count:
        raise ValueError(
            f"the results of {batch.size} elements need about {held / 2**30:.1f} GiB; keep "
            "fewer trajectory fields, raise keep_every or split the sweep"
        )
    if chunk_size is None:
        chunk_size = min(batch.size, count * min(fits, MAX_AUTO_CHUNK_PER_DEVICE))
    elif chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    elif -(-chunk_size // count) > fits:
        raise ValueError(
            f"chunk_size {chunk_size} needs about {per_element * chunk_size / count / 2**20:.0f}"
            f" MiB per device, more than the limit of {limit / 2**20:.0f} MiB; use "
            f"chunk_size <= {fits * count}"
        )
    chunk_size = min(chunk_size, batch.size)
    names = [leaf.name.split("[")[0] for leaf in leaves]
    refresh = not JOINT_LEAVES & set(names) and any(
        name.startswith(("geometry.", "reference.")) for name in names
    )
    return Plan(
        leaves=leaves,
        devices=devices,
        chunk_size=chunk_size,
        padded=-(-chunk_size // count) * count,
        num_chunks=-(-batch.size // chunk_size),
        refresh=refresh,
    )


def sweep(
    problem: Problem,
    batch: Batch,
    *,
    chunk_size: int | None = None,
    memory_limit: int | None = None,
    keep: Sequence[str] = (),
    keep_every: int = 1,
    devices: Sequence[Any] | None = None,
    skip_chunks: Iterable[int] = (),
    on_chunk: Callable[[Chunk], None] | None = None,
) -> SweepResult:
    """Simulates every element of `batch` and returns its response metrics.

    Args:
      problem: the nominal problem; its unswept leaves are shared by all elements.
      batch: from `grid` or `samples`; names as in the module docstring.
      chunk_size: elements per compiled call (all devices together); default: as
        many as `memory_limit` allows, at most `MAX_AUTO_CHUNK_PER_DEVICE` per device.
      memory_limit: bytes per device (default `default_memory_limit`).
      keep: `Trajectory` fields to keep per element (e.g. `("theta", "tau")`).
      keep_every: keep every n-th saved sample of them.
      devices: the devices of the mesh (default: `jax.devices()`, every process's).
      skip_chunks: chunk indices not to compute (already done, for resuming).
      on_chunk: called on the host with each finished `Chunk`, in order (to save it, or
        to show progress); None for none. `sweep` prints nothing itself.

    Raises:
      ValueError: unknown names, values of the wrong shape, bad options, or an
        element too large for `memory_limit` (see `plan`).
    """
    setup = plan(
        problem,
        batch,
        chunk_size=chunk_size,
        memory_limit=memory_limit,
        keep=keep,
        keep_every=keep_every,
        devices=devices,
    )
    leaves, devices, chunk_size, padded = (
        setup.leaves,
        setup.devices,
        setup.chunk_size,
        setup.padded,
    )
    num_chunks, refresh = setup.num_chunks, setup.refresh
    skip = set(skip_chunks)
    todo = [c for c in range(num_chunks) if c not in skip]
    mesh = Mesh(np.asarray(devices), ("batch",))
    split = NamedSharding(mesh, PartitionSpec("batch"))
    replicated = NamedSharding(mesh, PartitionSpec())
    nominal = jax.tree_util.tree_map(lambda x: np.asarray(jnp.asarray(x)), problem.arguments())

    def chunk_arguments(c):
        start, stop = c * chunk_size, min((c + 1) * chunk_size, batch.size)
        fill = padded - (stop - start)  # repeat the first row: valid values, same shape
        groups = [
            jax.tree_util.tree_map(lambda x: np.broadcast_to(x, (padded, *x.shape)), group)
            if batched
            else group
            for group, batched in zip(nominal, _BATCHED, strict=True)
        ]
        rows = batch.rows(start, stop)
        for leaf, row in zip(leaves, rows, strict=True):
            row = np.concatenate([row, np.repeat(row[:1], fill, 0)]).astype(leaf.dtype)
            root = _Root(groups[leaf.argument])
            groups[leaf.argument] = set_leaf(root, ("value", *leaf.path), leaf, row).value
        placed = tuple(
            _place(group, split if b else replicated)
            for group, b in zip(groups, _BATCHED, strict=True)
        )
        return start, stop, placed

    options = problem.options()
    key = (
        jax.tree_util.tree_structure(nominal),
        tuple((x.shape, x.dtype.str) for x in jax.tree_util.tree_leaves(nominal)),
        tuple(sorted(options.items())),
        tuple(keep),
        keep_every,
        padded,
        tuple(d.id for d in devices),
        jax.process_count(),
    )
    size = batch.size
    metrics = {n: np.full(size, np.nan) for n in METRIC_NAMES}
    metrics["status"] = np.full(size, -1, np.int32)
    trajectories: dict[str, np.ndarray] = {}
    computed = np.zeros(size, bool)
    compile_seconds = run_seconds = 0.0
    counter = [0]
    if todo:
        flag = _place(np.asarray(refresh), replicated)
        first = chunk_arguments(todo[0])[2]
        begin = time.perf_counter()
        if (compiled := _COMPILED.pop(key, None)) is None:
            batched = PartitionSpec("batch")
            per_device = jax.shard_map(  # each device runs its share, as in simulate_batch
                _chunk_program(options, tuple(keep), keep_every, counter),
                mesh=mesh,
                in_specs=(
                    tuple(batched if b else PartitionSpec() for b in _BATCHED),
                    PartitionSpec(),
                ),
                out_specs=batched,
                check_vma=False,  # elements are independent; scan carries start unvarying
            )
            program = jax.jit(
                per_device,
                in_shardings=(tuple(split if b else replicated for b in _BATCHED), replicated),
                out_shardings=replicated if jax.process_count() > 1 else split,
                compiler_options=COMPILER_OPTIONS,
            )
            compiled = program.lower(first, flag).compile()
        _COMPILED[key] = compiled
        while len(_COMPILED) > _MAX_COMPILED:
            _COMPILED.pop(next(iter(_COMPILED)))
        compile_seconds = time.perf_counter() - begin

        def finish(c, start, stop, result, began):
            values, kept = jax.tree_util.tree_map(
                lambda x: x[: stop - start], jax.device_get(result)
            )
            for name, value in values.items():
                metrics[name][start:stop] = value
            for name, value in kept.items():
                if name not in trajectories:
                    fill = np.nan if np.issubdtype(value.dtype, np.floating) else -1
                    trajectories[name] = np.full((size, *value.shape[1:]), fill, value.dtype)
                trajectories[name][start:stop] = value
            computed[start:stop] = True
            if on_chunk is not None:
                on_chunk(Chunk(c, start, stop, values, kept, time.perf_counter() - began))

        begin = time.perf_counter()
        pending = None
        for c in todo:  # dispatch the next chunk before reading back the last one
            began = time.perf_counter()
            start, stop, arguments = chunk_arguments(c)
            result = compiled(arguments, flag)
            if pending is not None:
                finish(*pending)
            pending = (c, start, stop, result, began)
        finish(*pending)
        run_seconds = time.perf_counter() - begin
    return SweepResult(
        batch=batch,
        leaves=tuple(leaf.name for leaf in leaves),
        metrics=metrics,
        trajectories=trajectories,
        computed=computed,
        chunk_size=chunk_size,
        num_chunks=num_chunks,
        num_devices=len(devices),
        compile_seconds=compile_seconds,
        run_seconds=run_seconds,
        traces=counter[0],
        steps_per_element=problem.num_steps,
    )
