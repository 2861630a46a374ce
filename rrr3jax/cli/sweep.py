"""CLI layer: `rrr3jax sweep CONFIG --grid kp=0.1:100:64:log --grid kd=0.01:10:64:log --out DIR`.

Simulates a grid (or `--samples FILE.csv`) of variations of a config and writes
per element only its response metrics: `DIR/metrics.npz` and `DIR/metrics.csv`,
heatmaps `DIR/heatmap_<metric>.png` for two-dimensional grids, and a summary
with the best element. Chunks are written as they finish
(`DIR/chunks/chunk_00003.npz`, listed by the manifest `DIR/sweep.json`, which
holds a hash of the config and the grid), so `--resume` continues an
interrupted sweep; a folder of another sweep is refused. The folder is written
by `rrr3jax.sweeps.store` (`load_stored` reads it back).

Grid axes: `NAME=START:STOP:COUNT[:lin|log]` or `NAME=V1,V2,...`; names are
those of `rrr3jax.sweeps` (`kp`, `gains.kd[0]`, `inertia.platform_mass`, ...).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from rrr3jax.cli.common import add_config_argument, dtype_of, load, number
from rrr3jax.cli.progress import add_quiet_argument

MAX_AXIS = 10**7
"""The most values one `--grid` axis may have (80 MB of float64)."""
_MAXIMIZED = ("min_type_i_margin", "min_type_ii_margin")
_FOLDER_MESSAGES = {  # for each `rrr3jax.sweeps.store.FolderError.reason`
    "no_manifest": "{folder}: no sweep.json to resume; run without --resume",
    "different_sweep": "{folder} holds a different sweep (config, grid or options differ: hash "
    "{found!s:.12} != {wanted!s:.12}); use another --out or run the same command as before",
    "chunk_size": "--chunk-size {wanted} differs from the resumed sweep's {found}; "
    "drop --chunk-size",
    "not_empty": "{folder} exists and is not empty; pass --force to write into it",
    "old_format": "{folder} holds a paper-model sweep of format version {found}, whose joint "
    "targets were deviations; it cannot be resumed: use another --out (or --force to start "
    "it anew there)",
}


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax sweep` to its `argparse.ArgumentParser`."""
    from rrr3jax.simulation.metrics import METRIC_NAMES

    add_config_argument(parser)
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="a grid axis, NAME=START:STOP:COUNT[:lin|log] or NAME=V1,V2,... (repeat for more)",
    )
    parser.add_argument(
        "--samples",
        type=Path,
        metavar="FILE.csv",
        help="explicit samples instead of --grid: a header of names, one row per element",
    )
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--best",
        default="settling_time",
        choices=[m for m in METRIC_NAMES if m != "status"],
        help="metric of the best element (failed elements ignored; default settling_time)",
    )
    parser.add_argument(
        "--chunk-size",
        type=number(1, integer=True),
        help="elements per compiled call (default: as many as --memory-limit allows)",
    )
    parser.add_argument(
        "--memory-limit",
        type=number(0, strict=True),
        metavar="MIB",
        help="memory a chunk may use per device [MiB] (default: half the accelerator's, "
        "or a quarter of the host's)",
    )
    parser.add_argument(
        "--keep", default="", metavar="FIELDS", help="trajectory fields to keep, e.g. theta,tau"
    )
    parser.add_argument(
        "--keep-every",
        type=number(1, integer=True),
        default=1,
        help="keep every n-th sample of --keep (default 1)",
    )
    parser.add_argument("--resume", action="store_true", help="continue the sweep in DIR")
    parser.add_argument("--force", action="store_true", help="write into a non-empty DIR")
    parser.add_argument("--coordinator", metavar="HOST:PORT", help="jax.distributed coordinator")
    parser.add_argument(
        "--num-processes", type=number(1, integer=True), help="processes of a distributed sweep"
    )
    parser.add_argument("--process-id", type=number(0, integer=True), help="this process's index")
    add_quiet_argument(parser)


def parse_axis(text: str) -> tuple[str, np.ndarray]:
    """`NAME=START:STOP:COUNT[:lin|log]` or `NAME=V1,V2,...` -> (name, values (COUNT,)).

    Raises:
      ValueError: the text does not follow either form (the message says how).
    """
    usage = "expected NAME=START:STOP:COUNT[:lin|log] or NAME=V1,V2,..."
    name, sep, spec = text.partition("=")
    if not sep or not name.strip() or not spec.strip():
        raise ValueError(f"--grid {text!r}: {usage}")
    name = name.strip()
    try:
        if ":" not in spec:
            return name, np.array([float(v) for v in spec.split(",")])
        parts = spec.split(":")
        if len(parts) not in (3, 4):
            raise ValueError
        start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        scale = parts[3].strip() if len(parts) == 4 else "lin"
    except ValueError:
        raise ValueError(f"--grid {text!r}: {usage}") from None
    if count < 1:
        raise ValueError(f"--grid {text!r}: empty grid (count {count}); give a count >= 1")
    if count > MAX_AXIS:
        raise ValueError(
            f"--grid {text!r}: {count} values on one axis, more than {MAX_AXIS:,}; "
            "give fewer, or split the sweep"
        )
    if not (np.isfinite(start) and np.isfinite(stop)):
        raise ValueError(f"--grid {text!r}: start and stop must be finite numbers")
    if scale == "lin":
        return name, np.linspace(start, stop, count)
    if scale != "log":
        raise ValueError(f"--grid {text!r}: scale {scale!r} is not lin or log")
    if start <= 0 or stop <= 0:
        raise ValueError(f"--grid {text!r}: a log axis needs start and stop > 0")
    return name, np.geomspace(start, stop, count)


def read_samples(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV of samples: a header of names, one row of numbers per element.

    Returns:
      name -> (B,) values, B the number of rows after the header.

    Raises:
      ValueError: the file cannot be read, or is not a header and rows of numbers.
    """
    try:
        with open(path, newline="") as file:
            rows = [row for row in csv.reader(file) if row and any(c.strip() for c in row)]
    except OSError as error:
        raise ValueError(f"{path}: cannot read the samples ({error.strerror})") from None
    if len(rows) < 2:
        raise ValueError(f"{path}: expected a header of names and at least one row of samples")
    names = [n.strip() for n in rows[0]]
    try:
        table = np.array([[float(v) for v in row] for row in rows[1:]])
    except ValueError:
        raise ValueError(f"{path}: every sample must be a row of numbers, one per name") from None
    if table.shape[1] != len(names):
        raise ValueError(f"{path}: {len(names)} names in the header, but rows of {table.shape[1]}")
    return {name: table[:, k] for k, name in enumerate(names)}


def _identity(config, batch, recorded: dict):
    """The `rrr3jax.sweeps.store.Identity` of a sweep of `config`: a hash of the config,
    the batch and `recorded` (`--keep`, `--keep-every`, the dtype), and the config's source."""
    from rrr3jax.robots.config import config_to_dict
    from rrr3jax.sweeps.store import Identity, sweep_hash

    digest = sweep_hash(batch, dict(config=config_to_dict(config), options=recorded))
    return Identity(digest, str(config.source), recorded)


def _batch_of(args):
    from rrr3jax.sweeps.batches import grid, samples

    if bool(args.grid) == (args.samples is not None):
        raise ValueError("give either --grid NAME=SPEC (one or more) or --samples FILE.csv")
    if args.samples is not None:
        return samples(read_samples(args.samples))
    axes = dict(parse_axis(text) for text in args.grid)
    if len(axes) < len(args.grid):
        raise ValueError("a --grid name is given twice; give each axis once")
    return grid(axes)


def _summary(result, best: str, status_names) -> list[str]:
    metrics = result.metrics
    size = result.batch.size
    elements_steps = size * result.steps_per_element
    lines = [
        f"swept {size} elements ({' x '.join(map(str, result.batch.shape))}: "
        f"{', '.join(result.leaves)}) in {result.num_chunks} chunks of {result.chunk_size} on "
        f"{result.num_devices} device(s)",
    ]
    if result.run_seconds > 0:
        rate = result.computed.sum() * result.steps_per_element / result.run_seconds
        lines.append(
            f"compile {result.compile_seconds:.2f} s, run {result.run_seconds:.2f} s "
            f"({rate:.3g} robot-steps/s; {elements_steps} steps in all)"
        )
    codes, counts = np.unique(metrics["status"], return_counts=True)
    lines.append(
        "status: "
        + ", ".join(
            f"{status_names.get(int(c), str(int(c)))} {n}"
            for c, n in zip(codes, counts, strict=True)
        )
    )
    index = result.best(best, maximize=best in _MAXIMIZED)
    if index is None:
        lines.append(f"best {best}: no element with status ok and a finite {best}")
        return lines
    columns = result.columns()
    at = ", ".join(f"{n} = {columns[n][index]:.6g}" for n in columns if n not in metrics)
    lines.append(f"best {best} = {metrics[best][index]:.6g} at element {index} ({at})")
    lines.append(
        "  "
        + ", ".join(f"{m} = {metrics[m][index]:.4g}" for m in metrics if m not in (best, "status"))
    )
    return lines


def _prepared(args):
    """The `rrr3jax.sweeps.store.StoredSweep` of `args`, checked against `--out`."""
    from rrr3jax.simulation import Simulation
    from rrr3jax.sweeps import SweepOptions
    from rrr3jax.sweeps import store as sweep_store

    batch = _batch_of(args)
    keep = tuple(k.strip() for k in args.keep.split(",") if k.strip())
    config = load(args)
    sim = Simulation.from_config(config, dtype_of(args))
    recorded = dict(keep=keep, keep_every=args.keep_every, float32=bool(args.float32))
    limit = None if args.memory_limit is None else int(args.memory_limit * 2**20)
    options = SweepOptions(
        chunk_size=args.chunk_size, memory_limit=limit, keep=keep, keep_every=args.keep_every
    )
    try:
        return sweep_store.prepare(
            sim,
            batch,
            args.out,
            options,
            resume=args.resume,
            force=args.force,
            identity=_identity(config, batch, recorded),
        )
    except sweep_store.FolderError as error:
        words = _FOLDER_MESSAGES[error.reason]
        raise ValueError(
            words.format(folder=error.folder, found=error.found, wanted=error.wanted)
        ) from None


def run(args) -> int:
    """Runs `rrr3jax sweep` on the parsed `args`; returns the exit status (0)."""
    import jax

    if args.coordinator is not None:
        jax.distributed.initialize(
            coordinator_address=args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
        )
    from rrr3jax.cli.progress import note, progress_bar
    from rrr3jax.dynamics.base import STATUS_NAMES
    from rrr3jax.sweeps import store as sweep_store
    from rrr3jax.viz.studies import save_heatmaps

    writer = jax.process_index() == 0
    stored = _prepared(args)
    setup, done = stored.plan, len(stored.finished)
    total = setup.num_chunks
    quiet = args.quiet or not writer
    if done:
        note(f"resuming: {done} of {total} chunks already done", quiet)
    if done < total:
        note(
            f"compiling one program for chunks of {setup.chunk_size} on {len(setup.devices)} "
            "device(s)",
            quiet,
        )
    with progress_bar(total, "sweep", "chunk", quiet, initial=done) as bar:
        result = stored.run(on_chunk=lambda chunk: bar.update(1))
    if not writer:
        return 0
    folder = stored.folder
    written = [folder / sweep_store.METRICS, folder / sweep_store.TABLE]
    if result.trajectories:
        written.append(folder / sweep_store.TRAJECTORIES)
    written += save_heatmaps(folder, result)
    for line in _summary(result, args.best, STATUS_NAMES):
        print(line)
    print(f"wrote {', '.join(str(p) for p in written)}")
    return 0
