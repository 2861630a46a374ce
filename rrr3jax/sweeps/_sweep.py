"""Sweeps layer: `sweep`, its options and its results (see `rrr3jax.sweeps`)."""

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
from jax.tree_util import KeyPath

from rrr3jax.simulation import (
    COMPILER_OPTIONS,
    DEFAULT_CHUNK,
    Leaf,
    Simulation,
    Trajectory,
    batch_axes,
    refresh_reference,
    resolve,
    rollout,
)
from rrr3jax.simulation._leaves import needs_reference_refresh
from rrr3jax.simulation.metrics import METRIC_NAMES, response_metrics
from rrr3jax.sweeps.batches import Batch
from rrr3jax.sweeps.checks import check_assembly, check_bounds

WORKSPACE_FACTOR = 4
"""Peak memory of one element over the size of its saved trajectory: the scan's
stacked states and the per-sample diagnostics are a few times the samples."""
MAX_AUTO_CHUNK_PER_DEVICE = DEFAULT_CHUNK
"""Largest automatic chunk per device: a larger one falls out of cache and runs slower
(see `rrr3jax.simulation.DEFAULT_CHUNK`), and smaller chunks report progress more often."""
TRAJECTORY_FIELDS = tuple(f for f in Trajectory._fields if f != "final_state")
"""The `Trajectory` fields a sweep can keep (`SweepOptions.keep`)."""
_MAX_COMPILED = 8
"""Compiled chunk programs kept for later sweeps, the most recently used."""
_COMPILED: dict = {}  # by tree structure, leaf shapes and chunking, most recent last


@dataclasses.dataclass(frozen=True)
class SweepOptions:
    """How `sweep` runs and what it keeps.

    Attributes:
      chunk_size: elements per compiled call (all devices together); None: as many as
        `memory_limit` allows, at most `MAX_AUTO_CHUNK_PER_DEVICE` per device.
      memory_limit: bytes per device; None: `default_memory_limit`.
      keep: `Trajectory` fields to keep per element (e.g. `("theta", "tau")`).
      keep_every: keep every n-th saved sample of them.
      devices: the devices of the mesh; None: `jax.devices()`, every process's.
      skip_chunks: chunk indices not to compute (already done elsewhere).

    Raises:
      ValueError: for a chunk size, memory limit or `keep_every` below 1, an unknown
        `keep` field, or a negative chunk index.
    """

    chunk_size: int | None = None
    memory_limit: int | None = None
    keep: tuple[str, ...] = ()
    keep_every: int = 1
    devices: tuple[Any, ...] | None = None
    skip_chunks: tuple[int, ...] = ()

    def __post_init__(self):
        if isinstance(self.keep, str):
            raise ValueError(f"keep must be a sequence of field names, e.g. ({self.keep!r},)")
        set_field = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_field("keep", tuple(self.keep))
        set_field("skip_chunks", tuple(sorted({int(c) for c in self.skip_chunks})))
        if self.devices is not None:
            set_field("devices", tuple(self.devices))
        if unknown := [f for f in self.keep if f not in TRAJECTORY_FIELDS]:
            raise ValueError(
                f"keep: unknown fields {unknown}; choose from {', '.join(TRAJECTORY_FIELDS)}"
            )
        if self.keep_every < 1:
            raise ValueError(f"keep_every must be >= 1, got {self.keep_every}")
        if self.chunk_size is not None and self.chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1, got {self.chunk_size}")
        if self.memory_limit is not None and self.memory_limit < 1:
            raise ValueError(
                f"memory_limit must be a positive number of bytes, got {self.memory_limit}"
            )
        if self.skip_chunks and self.skip_chunks[0] < 0:
            raise ValueError(f"skip_chunks: chunk indices start at 0, got {self.skip_chunks[0]}")
        if self.devices == ():
            raise ValueError("devices: give at least one device, or None for all of them")


def element_bytes(sim: Simulation, keep: Sequence[str] = (), keep_every: int = 1) -> int:
    """Estimated peak memory [bytes] of one element: `WORKSPACE_FACTOR` times its saved
    trajectory (at most 3 numbers per field and sample), plus the kept samples."""
    itemsize = np.dtype(jnp.result_type(sim.initial.pose)).itemsize
    saved = sim.num_saved
    fields = len(TRAJECTORY_FIELDS)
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
      computed: (size,) bool, the elements simulated by this call (not those of
        skipped chunks, nor those read from a folder).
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

    def with_chunks(self, chunks: Iterable[Chunk]) -> SweepResult:
        """This result with the metrics and kept fields of other chunks written in (of an
        earlier run of the same sweep); `computed` stays this call's."""
        metrics = {k: v.copy() for k, v in self.metrics.items()}
        trajectories = {k: v.copy() for k, v in self.trajectories.items()}
        for chunk in chunks:
            _fill_chunk(metrics, trajectories, self.batch.size, chunk)
        return dataclasses.replace(self, metrics=metrics, trajectories=trajectories)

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


class Plan(NamedTuple):
    """How a sweep will run: the resolved leaves and the chunking.

    Attributes:
      leaves: one resolved leaf per batch name. devices: the mesh's devices.
      chunk_size: elements a chunk (the last may hold fewer). padded: elements a
        compiled call (chunk_size rounded up to a multiple of the device count).
      num_chunks: chunks in the batch. refresh: whether reference joints are recomputed.
      size: elements in the batch.
    """

    leaves: tuple[Leaf, ...]
    devices: tuple[Any, ...]
    chunk_size: int
    padded: int
    num_chunks: int
    refresh: bool
    size: int

    def bounds(self, chunk: int) -> tuple[int, int]:
        """`(start, stop)`: chunk `chunk` holds the elements `start:stop` of the batch."""
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.size)


def _resolved(sim: Simulation, batch: Batch) -> tuple[Leaf, ...]:
    leaves = tuple(resolve(sim, name) for name in batch.names)
    seen = [leaf.name for leaf in leaves]
    if len(set(seen)) < len(seen):
        raise ValueError(f"a leaf is swept twice ({', '.join(seen)}); give each name once")
    for leaf, values in zip(leaves, batch.values, strict=True):
        if values.shape[1:] not in ((), leaf.shape):
            raise ValueError(
                f"{leaf.name}: each value must be a number or of shape {leaf.shape}, got "
                f"shape {values.shape[1:]}"
            )
    return leaves


def plan(sim: Simulation, batch: Batch, options: SweepOptions = SweepOptions()) -> Plan:
    """Checks a sweep before anything runs (arguments as in `sweep`) and returns how it
    will run: the resolved leaves, the devices and the chunk size.

    Raises:
      ValueError: an unknown leaf, a value of the wrong shape or out of its config key's
        range, a robot that cannot be assembled at an element's initial pose or pose
        set point (`rrr3jax.sweeps.checks`), or an element (or the results) too large
        for the memory limit.
    """
    leaves = _resolved(sim, batch)
    check_bounds(leaves, batch)
    check_assembly(sim, leaves, batch)
    devices = tuple(jax.devices() if options.devices is None else options.devices)
    count = len(devices)
    limit = default_memory_limit(devices) if options.memory_limit is None else options.memory_limit
    limit = int(limit)
    per_element = element_bytes(sim, options.keep, options.keep_every)
    fits = limit // per_element
    if fits < 1:
        raise ValueError(
            f"one element needs about {per_element / 2**20:.2f} MiB, more than the memory "
            f"limit of {limit / 2**20:.2f} MiB per device even at chunk size 1; shorten the "
            "duration, raise save_every, keep fewer trajectory fields or raise memory_limit"
        )
    kept = per_element - element_bytes(sim)
    held = batch.size * (8 * len(METRIC_NAMES) + kept)
    if held > 4 * limit * count:
        raise ValueError(
            f"the results of {batch.size} elements need about {held / 2**30:.1f} GiB; keep "
            "fewer trajectory fields, raise keep_every or split the sweep"
        )
    chunk_size = options.chunk_size
    if chunk_size is None:
        chunk_size = min(batch.size, count * min(fits, MAX_AUTO_CHUNK_PER_DEVICE))
    elif -(-chunk_size // count) > fits:
        raise ValueError(
            f"chunk_size {chunk_size} needs about {per_element * chunk_size / count / 2**20:.0f}"
            f" MiB per device, more than the limit of {limit / 2**20:.0f} MiB; use "
            f"chunk_size <= {fits * count}"
        )
    chunk_size = min(chunk_size, batch.size)
    return Plan(
        leaves=leaves,
        devices=devices,
        chunk_size=chunk_size,
        padded=-(-chunk_size // count) * count,
        num_chunks=-(-batch.size // chunk_size),
        refresh=needs_reference_refresh(leaf.name for leaf in leaves),
        size=batch.size,
    )


def _place(tree, shardings):
    """Global arrays from host arrays that every process holds whole: one transfer in
    a single process, each process's own shards under `jax.distributed`."""
    if jax.process_count() == 1:
        return jax.device_put(tree, shardings)

    def place(array, sharding):
        array = np.asarray(array)
        return jax.make_array_from_callback(array.shape, sharding, lambda index: array[index])

    return jax.tree_util.tree_map(place, tree, shardings)


def _per_axis(axes: Simulation, batched, shared):
    """`axes` (0 or None a leaf, see `batch_axes`) with `batched` for 0, `shared` for None."""
    return jax.tree_util.tree_map(
        lambda axis: shared if axis is None else batched, axes, is_leaf=lambda x: x is None
    )


def _element_program(axes: Simulation, keep: tuple[str, ...], keep_every: int, counter: list):
    """`(sims, refresh) -> (metrics, kept)`, vmapped over the leaves of `sims` that `axes`
    batches; `refresh` () bool recomputes the reference's joint angles."""

    def element(sim: Simulation, refresh):
        counter[0] += 1
        fresh = refresh_reference(sim)
        reference = jax.tree_util.tree_map(
            lambda a, b: jnp.where(refresh, a, b), fresh, sim.reference
        )
        sim = sim.replace(reference=reference)
        trajectory = rollout(sim)
        target = jax.vmap(lambda t: reference.joints(sim.params, t).value)(trajectory.t)
        metrics = response_metrics(trajectory, target)._asdict()
        kept = {field: getattr(trajectory, field)[::keep_every] for field in keep}
        return metrics, kept

    return jax.vmap(element, in_axes=(axes, None))


def _host_copies(nominal: Simulation, axes: Simulation, padded: int, leaves, rows) -> Simulation:
    """`nominal` (NumPy leaves) with a leading axis `padded` on every batched leaf and the
    swept rows (n <= padded each, padded by repeating the first) written at their paths."""
    updates: dict[KeyPath, list] = {}
    for leaf, row in zip(leaves, rows, strict=True):
        row = np.concatenate([row, np.repeat(row[:1], padded - len(row), 0)]).astype(leaf.dtype)
        updates.setdefault(leaf.path, []).append((leaf.index, row))

    def copy(path, value, axis):
        if axis is None:
            return value
        batched = np.broadcast_to(value, (padded, *value.shape))
        if path not in updates:
            return batched
        batched = batched.copy()
        for index, row in updates[path]:
            part_ndim = batched.ndim - 1 - len(index)  # a scalar row broadcasts over the part
            batched[(slice(None), *index)] = row.reshape(
                len(row), *(1,) * (part_ndim + 1 - row.ndim), *row.shape[1:]
            )
        return batched

    return jax.tree_util.tree_map_with_path(copy, nominal, axes)


def _compiled(key, build):
    """The compiled program of `key`, built by `build()` unless one is kept."""
    compiled = _COMPILED.pop(key, None)
    if compiled is None:
        compiled = build()
    _COMPILED[key] = compiled
    while len(_COMPILED) > _MAX_COMPILED:
        _COMPILED.pop(next(iter(_COMPILED)))
    return compiled


def sweep(
    sim: Simulation,
    batch: Batch,
    options: SweepOptions = SweepOptions(),
    *,
    on_chunk: Callable[[Chunk], None] | None = None,
) -> SweepResult:
    """Simulates every element of `batch` and returns its response metrics.

    Args:
      sim: the nominal simulation; its unswept leaves are shared by all elements.
      batch: from `grid` or `samples`; names as in the module docstring.
      options: chunking, memory, devices and what to keep (`SweepOptions`).
      on_chunk: called on the host with each finished `Chunk`, in order (to save it, or
        to show progress); None for none. `sweep` prints nothing itself.

    Raises:
      ValueError: unknown names, values of the wrong shape, or an element too large for
        the memory limit (see `plan`).
    """
    setup = plan(sim, batch, options)
    keep, keep_every, padded = options.keep, options.keep_every, setup.padded
    todo = sorted(set(range(setup.num_chunks)) - set(options.skip_chunks))
    mesh = Mesh(np.asarray(setup.devices), ("batch",))
    split = NamedSharding(mesh, PartitionSpec("batch"))
    replicated = NamedSharding(mesh, PartitionSpec())
    nominal = jax.tree_util.tree_map(lambda x: np.asarray(jnp.asarray(x)), sim)
    axes = batch_axes(sim)
    shardings = _per_axis(axes, split, replicated)

    def chunk_sims(c):
        start, stop = setup.bounds(c)
        copies = _host_copies(nominal, axes, padded, setup.leaves, batch.rows(start, stop))
        return start, stop, _place(copies, shardings)

    key = (
        jax.tree_util.tree_structure(nominal),
        tuple((x.shape, x.dtype.str) for x in jax.tree_util.tree_leaves(nominal)),
        keep,
        keep_every,
        padded,
        tuple(d.id for d in setup.devices),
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
        flag = _place(np.asarray(setup.refresh), replicated)

        def build():
            batched = PartitionSpec("batch")
            per_device = jax.shard_map(  # each device runs its share, as in simulate_batch
                _element_program(axes, keep, keep_every, counter),
                mesh=mesh,
                in_specs=(_per_axis(axes, batched, PartitionSpec()), PartitionSpec()),
                out_specs=batched,
                check_vma=False,  # elements are independent; scan carries start unvarying
            )
            program = jax.jit(
                per_device,
                in_shardings=(shardings, replicated),
                out_shardings=replicated if jax.process_count() > 1 else split,
                compiler_options=COMPILER_OPTIONS,
            )
            return program.lower(chunk_sims(todo[0])[2], flag).compile()

        begin = time.perf_counter()
        compiled = _compiled(key, build)
        compile_seconds = time.perf_counter() - begin

        def finish(c, start, stop, result, began):
            values, kept = jax.tree_util.tree_map(
                lambda x: x[: stop - start], jax.device_get(result)
            )
            chunk = Chunk(c, start, stop, values, kept, time.perf_counter() - began)
            _fill_chunk(metrics, trajectories, size, chunk)
            computed[start:stop] = True
            if on_chunk is not None:
                on_chunk(chunk)

        begin = time.perf_counter()
        pending = None
        for c in todo:  # dispatch the next chunk before reading back the last one
            began = time.perf_counter()
            start, stop, sims = chunk_sims(c)
            result = compiled(sims, flag)
            if pending is not None:
                finish(*pending)
            pending = (c, start, stop, result, began)
        finish(*pending)
        run_seconds = time.perf_counter() - begin
    return SweepResult(
        batch=batch,
        leaves=tuple(leaf.name for leaf in setup.leaves),
        metrics=metrics,
        trajectories=trajectories,
        computed=computed,
        chunk_size=setup.chunk_size,
        num_chunks=setup.num_chunks,
        num_devices=len(setup.devices),
        compile_seconds=compile_seconds,
        run_seconds=run_seconds,
        traces=counter[0],
        steps_per_element=sim.num_steps,
    )


def _fill_chunk(metrics: dict, trajectories: dict, size: int, chunk: Chunk) -> None:
    """Writes a chunk's results into the (size, ...) arrays of a result, in place; a kept
    field seen first is made, NaN (or -1 for integers) where no chunk has written."""
    for name, value in chunk.metrics.items():
        metrics[name][chunk.start : chunk.stop] = value
    for name, value in chunk.trajectories.items():
        if name not in trajectories:
            fill = np.nan if np.issubdtype(value.dtype, np.floating) else -1
            trajectories[name] = np.full((size, *value.shape[1:]), fill, value.dtype)
        trajectories[name][chunk.start : chunk.stop] = value
