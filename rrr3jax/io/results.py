"""IO layer: writing and reading simulation results (npz and CSV), never half-written.

Format version 2 saves absolute joint angles and poses for every model. Version 1
saved the paper model's `theta` and `pose` as deviations from its linearization
configuration, its energy relative to it, and read its `controller.target_joints`
as deviations; `load_npz` converts such a file to version 2 as it reads it.
"""

from __future__ import annotations

import copy
import csv
import json
import zipfile
from collections.abc import Sequence
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from rrr3jax.algebra.phase import Phase
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.io.files import atomic_write
from rrr3jax.robots.config import Config, ConfigError, config_from_dict
from rrr3jax.simulation import Trajectory

FORMAT = "rrr3jax-trajectory"
FORMAT_VERSION = 2
COLUMNS = {
    "theta": ("theta1", "theta2", "theta3"),
    "theta_rate": ("thetadot1", "thetadot2", "thetadot3"),
    "theta_accel": ("thetaddot1", "thetaddot2", "thetaddot3"),
    "pose": ("x", "y", "phi"),
    "pose_rate": ("xdot", "ydot", "phidot"),
    "tau": ("tau1", "tau2", "tau3"),
    "platform_wrench": ("tau_x_fx", "tau_x_fy", "tau_x_mz"),
    "working_modes": ("mode1", "mode2", "mode3"),
}
"""The CSV columns of every (3,)-valued field: one table of names for the trajectories
`save_csv` writes and the measurements `rrr3jax.identification` reads and writes."""


def trajectory_arrays(trajectory: Trajectory) -> dict[str, np.ndarray]:
    """The saved samples of a trajectory as NumPy arrays, by field name (final state left out)."""
    return {
        name: np.asarray(value)
        for name, value in trajectory._asdict().items()
        if name != "final_state"
    }


def save_npz(path: str | Path, trajectory: Trajectory, metadata: dict) -> None:
    """Writes `trajectory` and JSON `metadata` to an npz file atomically.

    The file holds one array per `Trajectory` field (its final state left out) and
    `metadata`, a JSON string with `format` and `format_version` added.
    """
    arrays = trajectory_arrays(trajectory)
    meta = dict(metadata, format=FORMAT, format_version=FORMAT_VERSION)
    path = Path(path)

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **arrays, metadata=np.array(json.dumps(meta)))

    atomic_write(path, write)


def load_npz(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """Reads an npz written by `save_npz`.

    Returns:
      `(arrays, metadata)`: the per-sample arrays by field name, and the metadata dict.

    Raises:
      ValueError: if the file is not one `save_npz` wrote (or lacks a field).
    """
    path = Path(path)
    arrays = _read_npz(path)
    if "metadata" not in arrays:
        raise ValueError(
            f"{path}: not an rrr3jax result (no metadata); make it with rrr3jax simulate"
        )
    try:
        meta = json.loads(str(arrays.pop("metadata")))
    except ValueError as error:
        raise ValueError(f"{path}: its metadata is not JSON ({error})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
        raise ValueError(f"{path}: not an rrr3jax trajectory (format {found!r})")
    missing = [n for n in Trajectory._fields if n != "final_state" and n not in arrays]
    if missing:
        raise ValueError(f"{path}: missing fields {', '.join(missing)}")
    version = meta.get("format_version", 1)
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ValueError(
            f"{path}: format version {version!r}; this rrr3jax reads versions 1 to "
            f"{FORMAT_VERSION}: upgrade rrr3jax"
        )
    if version == 1:
        arrays, meta = _from_version_1(arrays, meta, path)
    return arrays, meta


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of the npz file `path`, read now (a damaged member fails here).

    Raises:
      ValueError: the file cannot be read, is no npz file, or is damaged.
    """
    try:
        data = np.load(path, allow_pickle=False)
        if isinstance(data, np.lib.npyio.NpzFile):
            with data:
                return {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        raise ValueError(f"{path}: not a readable npz file ({reason})") from None
    raise ValueError(f"{path}: an .npy array, not an rrr3jax result (.npz)")


def config_of(metadata: dict, path: str | Path) -> Config:
    """The `Config` a result's metadata holds (an open-loop controller becomes `"none"`:
    its torque file need not exist any more, the torques are saved).

    Raises:
      ValueError: naming `path`, where the metadata has no config or an invalid one.
    """
    data = metadata.get("config")
    if not isinstance(data, dict):
        raise ValueError(f"{path}: no robot config in the metadata; make it with rrr3jax simulate")
    data = copy.deepcopy(data)
    if data.get("controller", {}).get("kind") == "open_loop":
        data["controller"] = {"kind": "none"}
    try:
        return config_from_dict(data)
    except ConfigError as error:
        raise ValueError(f"{path}: the config in the metadata is not valid: {error}") from None


def _from_version_1(arrays: dict, meta: dict, path) -> tuple[dict, dict]:
    """A version-1 result as version 2 holds it: the paper model's deviations from its
    linearization configuration `(theta0, X0)` made absolute, its energy given zero
    potential at y = 0, its `target_joints` absolute. Other models' files are the same."""
    meta = dict(meta, format_version=FORMAT_VERSION)
    if meta.get("config", {}).get("model", {}).get("kind") != "paper":
        return arrays, meta
    config = config_of(meta, path)
    model = PaperModel(jnp.asarray(config.model.linearization_pose), config.model.reading)
    zero = Phase(jnp.zeros(3), jnp.zeros(3))  # the linearization configuration at rest
    theta0, _, pose0, _ = (np.asarray(v, float) for v in model.observe(config.params, zero))
    arrays = dict(
        arrays,
        theta=arrays["theta"] + theta0,
        pose=arrays["pose"] + pose0,
        energy=arrays["energy"] + float(model.energy(config.params, zero)),  # v1: 0 at X0
    )
    controller = meta["config"].get("controller", {})
    if controller.get("target_joints") is not None:
        target = (np.asarray(controller["target_joints"], float) + theta0).tolist()
        config_data = dict(meta["config"], controller=dict(controller, target_joints=target))
        meta = dict(meta, config=config_data)
    return arrays, meta


def csv_table(arrays: dict[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    """Column names and a 2-D table (N, columns) of the per-sample arrays of one trajectory.

    (3,)-valued fields become three columns (`theta1..3`, `x, y, phi`, ...).
    """
    names, columns = [], []
    for name, value in arrays.items():
        value = np.asarray(value, dtype=float)
        if name in COLUMNS:
            names.extend(COLUMNS[name])
            columns.extend(value.T)
        else:
            names.append(name)
            columns.append(value)
    return names, np.stack(columns, 1)


def write_csv(path: str | Path, names: Sequence[str], table: np.ndarray) -> None:
    """Writes a CSV atomically, in the one dialect of rrr3jax's files.

    A header of `names` (quoted where one holds a comma, e.g. `geometry.base[2,1]`), then
    a line per row of `table` (N, len(names)), each number at 17 significant digits
    (read back exactly), lines ending in `\\n`.
    """
    rows = np.asarray(table, float)

    def write(tmp):
        with open(tmp, "w", newline="") as file:
            out = csv.writer(file, lineterminator="\n")
            out.writerow(names)
            out.writerows([[f"{x:.17g}" for x in row] for row in rows])

    atomic_write(path, write)


def save_csv(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Writes the per-sample arrays of one trajectory as CSV atomically (see `csv_table`)."""
    write_csv(path, *csv_table(arrays))
