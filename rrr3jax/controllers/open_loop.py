"""Controllers layer: open-loop torque from a time series, linearly interpolated."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

TORQUE_COLUMNS = ("t", "tau1", "tau2", "tau3")


class OpenLoop(NamedTuple):
    """Torques sampled at increasing times; both are leaves (the samples can be optimized).

    Attributes:
      times: (K,) increasing sample times [s].
      torques: (K, 3) torques at those times [N m]; held at the ends.
    """

    times: Array
    torques: Array

    def torque(self, gains, params, observation, reference, t) -> Array:
        """Torques (3,) [N m] at time `t` () [s], interpolated linearly (other arguments unused)."""
        return jax.vmap(lambda column: jnp.interp(t, self.times, column), in_axes=1)(self.torques)


def read_torque_csv(
    path: str | Path, duration: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Reads a CSV with header `t,tau1,tau2,tau3` into `(times (K,), torques (K, 3))`.

    Raises:
      ValueError: naming the file, row and column, for a missing column, a value
        that is not a finite number, times that do not increase, or a series
        shorter than `duration` [s].
    """
    path = Path(path)
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        header = [name.strip() for name in (reader.fieldnames or [])]
        reader.fieldnames = header  # rows keyed by the stripped names, as checked below
        missing = [c for c in TORQUE_COLUMNS if c not in header]
        if missing:
            raise ValueError(
                f"{path}: missing column(s) {', '.join(missing)}; the header must be "
                f"{','.join(TORQUE_COLUMNS)}"
            )
        rows = []
        for line, row in enumerate(reader, start=2):
            values = []
            for column in TORQUE_COLUMNS:
                text = (row.get(column) or "").strip()
                try:
                    value = float(text)
                except ValueError:
                    value = float("nan")
                if not np.isfinite(value):
                    raise ValueError(
                        f"{path}: row {line}, column {column}: {text!r} is not a finite number"
                    )
                values.append(value)
            rows.append(values)
    if len(rows) < 2:
        raise ValueError(f"{path}: needs at least 2 rows of samples, got {len(rows)}")
    data = np.asarray(rows)
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0):
        line = int(np.argmax(steps <= 0)) + 3
        raise ValueError(f"{path}: row {line}, column t: times must increase strictly")
    if duration is not None and data[-1, 0] < duration - 1e-12:
        raise ValueError(
            f"{path}: the series ends at t = {data[-1, 0]:g} s, before the simulation's "
            f"duration {duration:g} s; extend it or shorten simulation.duration"
        )
    return data[:, 0], data[:, 1:]
