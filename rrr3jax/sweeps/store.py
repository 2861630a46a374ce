"""Sweeps layer: a sweep stored in a folder, which an interrupted run resumes.

`run_stored(sim, batch, folder, options)` runs `rrr3jax.sweeps.sweep` and writes
each chunk as it finishes (`folder/chunks/chunk_00003.npz`), listed by the
manifest `folder/sweep.json`, which holds a hash of what decides the results;
then the whole sweep: `metrics.npz` (one row per element: the swept values and
every metric; the manifest as `metadata`), `metrics.csv`, and
`trajectories.npz` where fields are kept. With `resume=True` it continues the
sweep in `folder`, computing only the chunks not found there, and refuses a
folder of another sweep. A killed run's temporary files (`.chunk_00003.<random>.npz`)
are removed by the next run in the folder. `load_stored(folder)` reads a finished one
back.
`rrr3jax sweep` writes its folders through this module.

Format version 2 keeps absolute joint angles and poses for every model and records the
model in the manifest. In version 1 the paper model's joint targets and kept `theta`
and `pose` were deviations from its linearization configuration: such a folder is not
resumed (its chunks would mix two meanings), and `load_stored` reads it as stored.

Under `jax.distributed`, every process runs the same call and reads the folder
(which they share); only process 0 writes.

Examples:
  >>> import tempfile
  >>> from rrr3jax import robots
  >>> from rrr3jax.sweeps.batches import grid
  >>> from rrr3jax.simulation import Simulation
  >>> from rrr3jax.sweeps.store import load_stored, run_stored
  >>> sim = Simulation.from_config(robots.load("canonical-1")).replace(num_steps=20)
  >>> batch = grid({"kp": [1.0, 2.0], "inertia.platform_mass": [0.3, 0.6]})
  >>> with tempfile.TemporaryDirectory() as folder:
  ...     first = run_stored(sim, batch, folder)
  ...     again = run_stored(sim, batch, folder, resume=True)  # every chunk is there
  ...     loaded = load_stored(folder)
  >>> int(first.computed.sum()), int(again.computed.sum())
  (4, 0)
  >>> loaded.leaves, loaded.batch.shape, bool((loaded.metrics["iae"] == first.metrics["iae"]).all())
  (('gains.kp', 'inertia.platform_mass'), (2, 2), True)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np

from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.io.files import atomic_write, check_output_folder, remove_temporaries
from rrr3jax.io.results import write_csv
from rrr3jax.simulation import Simulation
from rrr3jax.sweeps._sweep import Chunk, Plan, SweepOptions, SweepResult, plan, sweep
from rrr3jax.sweeps.batches import Batch

FORMAT = "rrr3jax-sweep"
"""The `format` of `sweep.json`, which resuming checks."""
FORMAT_VERSION = 2
"""The version of that format."""
MANIFEST, METRICS, TABLE, TRAJECTORIES = (
    "sweep.json",
    "metrics.npz",
    "metrics.csv",
    "trajectories.npz",
)
"""The files of a sweep's folder (beside `chunks/`)."""
_FOLDER_MESSAGES = {
    "no_manifest": "{folder}: no sweep.json to resume; run with resume=False",
    "different_sweep": "{folder} holds a different sweep (simulation, batch or options "
    "differ: hash {found!s:.12} != {wanted!s:.12}); use another folder or resume the same sweep",
    "chunk_size": "chunk_size {wanted} differs from the resumed sweep's {found}; "
    "leave chunk_size None",
    "not_empty": "{folder} exists and is not empty; pass force=True to write into it",
    "old_format": "{folder} holds a paper-model sweep of format version {found}, whose "
    "joint targets were deviations; its chunks cannot be resumed by format {wanted}: start "
    "the sweep anew in another folder",
}


class FolderError(ValueError):
    """A folder that cannot take a sweep; `reason` says why, for a caller's own words.

    Attributes:
      folder: the folder.
      reason: "no_manifest" (nothing to resume), "different_sweep" (the folder holds
        another sweep, or a file that is not a sweep's manifest), "chunk_size" (a chunk
        size other than the folder's), "not_empty" (a new sweep into a folder in use),
        "old_format" (a paper-model sweep of format version 1, not resumable).
      found, wanted: the folder's hash, chunk size or format version and this sweep's,
        for the reasons that compare them (None for the others).
    """

    def __init__(self, folder: Path, reason: str, found: Any = None, wanted: Any = None):
        self.folder, self.reason, self.found, self.wanted = folder, reason, found, wanted
        super().__init__(_FOLDER_MESSAGES[reason].format(folder=folder, found=found, wanted=wanted))


class Identity(NamedTuple):
    """What a stored sweep comes from, as its manifest records it.

    Attributes:
      digest: SHA-256 (64 hex digits) of what decides the results (`sweep_hash`): a
        sweep resumes only a folder of the same digest.
      config: where the simulation came from (the manifest's `config`), or None.
      options: the options that change the results, as JSON (the manifest's `options`).
    """

    digest: str
    config: str | None
    options: dict


def sweep_hash(batch: Batch, inputs: Mapping[str, Any]) -> str:
    """SHA-256 (64 hex digits) of `inputs` (JSON: what decides the results besides the
    batch) and the batch's kind, names and values."""
    document = dict(
        inputs,
        kind=batch.kind,
        names=list(batch.names),
        values=[v.tolist() for v in batch.values],
    )
    text = json.dumps(document, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def simulation_hash(sim: Simulation) -> str:
    """SHA-256 (64 hex digits) of a simulation: its tree structure (types and static
    fields) and every leaf's dtype, shape and values."""
    leaves, treedef = jax.tree_util.tree_flatten(sim)
    digest = hashlib.sha256(str(treedef).encode())
    for leaf in leaves:
        array = np.ascontiguousarray(leaf)
        digest.update(f"{array.dtype.str}{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def identity_of(sim: Simulation, batch: Batch, options: SweepOptions) -> Identity:
    """The `Identity` of a sweep started from Python: the hash of `sim`, the batch and
    the kept fields; no config."""
    recorded = dict(keep=list(options.keep), keep_every=options.keep_every)
    inputs = dict(simulation=simulation_hash(sim), options=recorded)
    return Identity(sweep_hash(batch, inputs), None, recorded)


def chunk_path(folder: str | Path, index: int) -> Path:
    """Where chunk `index` of a sweep in `folder` is written."""
    return Path(folder) / "chunks" / f"chunk_{index:05d}.npz"


def _write_json(path: Path, data: dict) -> None:
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(data, indent=2) + "\n"))


def _write_npz(path: Path, arrays: dict) -> None:
    def write(tmp):
        with open(tmp, "wb") as file:
            np.savez(file, **arrays)

    atomic_write(path, write)


def _write_chunk(folder: Path, chunk: Chunk, digest: str) -> None:
    arrays = dict(start=chunk.start, stop=chunk.stop, hash=np.array(digest))
    arrays |= {f"metric.{k}": v for k, v in chunk.metrics.items()}
    arrays |= {f"trajectory.{k}": v for k, v in chunk.trajectories.items()}
    _write_npz(chunk_path(folder, chunk.index), arrays)


def _read_chunk(folder: Path, index: int, digest: str, start: int, stop: int) -> Chunk | None:
    """A finished chunk, or None if absent, unreadable or not this sweep's."""
    try:
        with np.load(chunk_path(folder, index), allow_pickle=False) as data:
            bounds = (int(data["start"]), int(data["stop"]))
            if str(data["hash"]) != digest or bounds != (start, stop):
                return None
            pick = lambda prefix: {  # noqa: E731
                k.removeprefix(prefix): data[k] for k in data.files if k.startswith(prefix)
            }
            return Chunk(index, start, stop, pick("metric."), pick("trajectory."), 0.0)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # damaged: redone
        return None


def _read_manifest(folder: Path) -> dict | None:
    """The manifest of `folder`, {} if it is not JSON, None if there is none."""
    path = folder / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return manifest if isinstance(manifest, dict) else {}


@dataclasses.dataclass(frozen=True)
class StoredSweep:
    """A sweep checked against its folder, ready to `run` (see `prepare`).

    Attributes:
      sim, batch, options: what runs; a resumed sweep's `options.chunk_size` is the
        folder's.
      folder: where it is stored. identity: what its manifest records.
      plan: how it runs (`rrr3jax.sweeps.plan`).
      finished: `{chunk index: Chunk}` read from the folder (empty unless resumed).
      resume: whether the folder's sweep is continued, or a new one started.
    """

    sim: Simulation
    batch: Batch
    options: SweepOptions
    folder: Path
    identity: Identity
    plan: Plan
    finished: dict[int, Chunk]
    resume: bool

    def manifest(self, status: str = "running") -> dict:
        """The content of `sweep.json` with `status` ("running" or "complete")."""
        return dict(
            format=FORMAT,
            format_version=FORMAT_VERSION,
            model=type(self.sim.model).__name__,
            hash=self.identity.digest,
            config=self.identity.config,
            names=list(self.batch.names),
            leaves=[leaf.name for leaf in self.plan.leaves],
            kind=self.batch.kind,
            shape=list(self.batch.shape),
            size=self.batch.size,
            chunk_size=self.plan.chunk_size,
            num_chunks=self.plan.num_chunks,
            options=self.identity.options,
            status=status,
        )

    def run(self, *, on_chunk: Callable[[Chunk], None] | None = None) -> SweepResult:
        """Runs the chunks not in `finished`, writing each, then the whole sweep.

        Args:
          on_chunk: called with each chunk computed (after it is written), as in `sweep`.

        Returns:
          The `SweepResult` of every element, the finished chunks' read from the folder
          (`computed` marks the elements this call simulated).
        """
        writer = jax.process_index() == 0
        if writer:
            self._start_folder()

        def stored(chunk: Chunk) -> None:
            if writer:
                _write_chunk(self.folder, chunk, self.identity.digest)
            if on_chunk is not None:
                on_chunk(chunk)

        options = dataclasses.replace(self.options, skip_chunks=tuple(self.finished))
        result = sweep(self.sim, self.batch, options, on_chunk=stored)
        result = result.with_chunks(self.finished.values())
        if writer:
            self._write_results(result)
        return result

    def _start_folder(self) -> None:
        """Creates the folder (clearing a new sweep's predecessor's chunks and outputs),
        removes the temporary files a killed run left, and writes the manifest of a
        running sweep."""
        chunks = self.folder / "chunks"
        if not self.resume:
            self.folder.mkdir(exist_ok=True)
            for old in [*chunks.glob("chunk_*.npz"), self.folder / TRAJECTORIES]:
                old.unlink(missing_ok=True)
        for name in (MANIFEST, METRICS, TABLE, TRAJECTORIES, "chunks/chunk_*.npz"):
            remove_temporaries(self.folder / name)
        chunks.mkdir(exist_ok=True)
        _write_json(self.folder / MANIFEST, self.manifest())

    def _write_results(self, result: SweepResult) -> None:
        complete = self.manifest("complete")
        columns = result.columns()
        metadata = np.array(json.dumps(complete))
        _write_npz(self.folder / METRICS, columns | dict(metadata=metadata))
        table = np.stack([np.asarray(v, float) for v in columns.values()], 1)
        write_csv(self.folder / TABLE, list(columns), table)
        if result.trajectories:
            _write_npz(self.folder / TRAJECTORIES, result.trajectories)
        _write_json(self.folder / MANIFEST, complete)


def _resumed_options(
    folder: Path, sim: Simulation, options: SweepOptions, identity: Identity
) -> SweepOptions:
    """`options` with the chunk size of the sweep in `folder`, checked to be this one."""
    manifest = _read_manifest(folder)
    if manifest is None:
        raise FolderError(folder, "no_manifest")
    if manifest.get("format") != FORMAT or manifest.get("hash") != identity.digest:
        raise FolderError(folder, "different_sweep", manifest.get("hash"), identity.digest)
    version = manifest.get("format_version", 1)
    if version == 1 and isinstance(sim.model, PaperModel):
        raise FolderError(folder, "old_format", version, FORMAT_VERSION)
    stored = manifest["chunk_size"]
    if options.chunk_size is not None and options.chunk_size != stored:
        raise FolderError(folder, "chunk_size", stored, options.chunk_size)
    return dataclasses.replace(options, chunk_size=stored)


def _check_new_folder(folder: Path, force: bool) -> None:
    if folder.is_dir() and any(folder.iterdir()) and not force:
        raise FolderError(folder, "not_empty")
    check_output_folder(folder, force=True)


def prepare(
    sim: Simulation,
    batch: Batch,
    folder: str | Path,
    options: SweepOptions = SweepOptions(),  # noqa: B008 (frozen, immutable)
    *,
    resume: bool = False,
    force: bool = False,
    identity: Identity | None = None,
) -> StoredSweep:
    """Checks a stored sweep and reads what its folder holds; writes nothing.

    Args:
      sim, batch, options: as for `rrr3jax.sweeps.sweep` (`options.skip_chunks` empty:
        the chunks found in the folder are skipped).
      folder: the sweep's folder; a new sweep creates it (its parent must exist).
      resume: continue the sweep in `folder` (same identity; `options.chunk_size`
        None or the folder's), else start a new one.
      force: start a new sweep in a folder that is not empty (its chunks are removed).
      identity: what identifies the sweep; None: `identity_of(sim, batch, options)`.

    Raises:
      FolderError: the folder has no sweep to resume, holds another sweep, another
        chunk size or a paper-model sweep of format version 1, or is not empty for a new
        sweep without `force`.
      ValueError: for bad options or a sweep that `rrr3jax.sweeps.plan` refuses.
    """
    folder = Path(folder)
    if options.skip_chunks:
        raise ValueError(
            "skip_chunks: a stored sweep skips the chunks its folder holds; leave it empty"
        )
    identity = identity_of(sim, batch, options) if identity is None else identity
    if resume:
        check_output_folder(folder, force=True)
        options = _resumed_options(folder, sim, options, identity)
    setup = plan(sim, batch, options)
    finished = {}
    if resume:
        for c in range(setup.num_chunks):
            if (chunk := _read_chunk(folder, c, identity.digest, *setup.bounds(c))) is not None:
                finished[c] = chunk
    elif jax.process_index() == 0:
        _check_new_folder(folder, force)
    return StoredSweep(sim, batch, options, folder, identity, setup, finished, resume)


def run_stored(
    sim: Simulation,
    batch: Batch,
    folder: str | Path,
    options: SweepOptions = SweepOptions(),  # noqa: B008 (frozen, immutable)
    *,
    resume: bool = False,
    force: bool = False,
    identity: Identity | None = None,
    on_chunk: Callable[[Chunk], None] | None = None,
) -> SweepResult:
    """Runs a sweep into `folder`, or resumes the one there: `prepare(...).run(...)`.

    Args:
      sim, batch, options: as for `rrr3jax.sweeps.sweep`.
      folder, resume, force, identity: as for `prepare`.
      on_chunk: called with each chunk computed, after it is written.

    Returns:
      The `SweepResult` of every element; `computed` marks those this call simulated.

    Raises:
      FolderError, ValueError: as `prepare`.
    """
    stored = prepare(sim, batch, folder, options, resume=resume, force=force, identity=identity)
    return stored.run(on_chunk=on_chunk)


def _leaf_rows(name: str, columns: dict[str, np.ndarray]) -> np.ndarray:
    """The (size, *shape) values of leaf `name`, taken out of `columns` (a scalar's
    column is `name`, a vector's `name[i]` or `name[i,j]`)."""
    if name in columns:
        return columns.pop(name)
    pattern = re.compile(re.escape(name) + r"\[([\d,]+)\]")
    parts = {
        tuple(int(i) for i in match.group(1).split(",")): key
        for key in columns
        if (match := pattern.fullmatch(key))
    }
    if not parts:
        raise ValueError(f"{METRICS} has no column of {name}; the file is not a sweep's")
    shape = tuple(np.max(list(parts), 0) + 1)
    stacked = [columns.pop(parts[index]) for index in np.ndindex(*shape)]
    return np.stack(stacked, 1).reshape(-1, *shape)


def _stored_batch(manifest: dict, columns: dict[str, np.ndarray]) -> Batch:
    """The `Batch` of a finished sweep, from its manifest and the columns of its table
    (the swept ones are taken out of `columns`)."""
    shape, values = tuple(manifest["shape"]), []
    for axis, name in enumerate(manifest["leaves"]):
        rows = _leaf_rows(name, columns)
        if manifest["kind"] == "grid":  # the axis: vary it, hold the others at 0
            rows = rows.reshape(*shape, *rows.shape[1:])
            rows = rows[tuple(slice(None) if k == axis else 0 for k in range(len(shape)))]
        values.append(rows)
    return Batch(tuple(manifest["names"]), tuple(values), manifest["kind"])


def load_stored(folder: str | Path) -> SweepResult:
    """The `SweepResult` of a finished sweep in `folder` (of `run_stored` or `rrr3jax sweep`).

    How it ran is not stored: `computed` is all False, and `num_devices`, the times,
    `traces` and `steps_per_element` are 0.

    Raises:
      ValueError: `folder` holds no sweep, or one that has not finished.
    """
    folder = Path(folder)
    manifest = _read_manifest(folder)
    if not manifest or manifest.get("format") != FORMAT:
        raise ValueError(f"{folder}: no sweep.json of a sweep; give a folder a sweep wrote")
    if manifest.get("status") != "complete":
        raise ValueError(
            f"{folder}: the sweep has not finished (status {manifest.get('status')!r}); "
            "resume it first"
        )
    with np.load(folder / METRICS, allow_pickle=False) as data:
        columns = {k: data[k] for k in data.files if k != "metadata"}
    batch = _stored_batch(manifest, columns)  # the swept columns out: the metrics remain
    trajectories = {}
    if (folder / TRAJECTORIES).is_file():
        with np.load(folder / TRAJECTORIES, allow_pickle=False) as data:
            trajectories = {k: data[k] for k in data.files}
    return SweepResult(
        batch=batch,
        leaves=tuple(manifest["leaves"]),
        metrics=columns,
        trajectories=trajectories,
        computed=np.zeros(batch.size, bool),
        chunk_size=manifest["chunk_size"],
        num_chunks=manifest["num_chunks"],
        num_devices=0,
        compile_seconds=0.0,
        run_seconds=0.0,
        traces=0,
        steps_per_element=0,
    )
