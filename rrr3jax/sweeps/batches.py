"""Sweeps layer: the values a sweep sets, a `Batch` of elements made by `grid` or `samples`.

`grid` takes the product of axes, `samples` explicit rows, for leaves of a
`Simulation` addressed by dotted names (`rrr3jax.simulation.resolve`).

Examples:
  >>> from rrr3jax.sweeps.batches import grid
  >>> batch = grid({"gains.kp[0]": [0.01, 0.02, 0.04], "inertia.platform_mass": [0.3, 0.6]})
  >>> batch.shape, batch.size
  ((3, 2), 6)
  >>> [v.tolist() for v in batch.rows(0, 3)]
  [[0.01, 0.01, 0.02], [0.3, 0.6, 0.3]]
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class Batch:
    """Values of the swept leaves for every element, computed chunk by chunk.

    Attributes:
      names: the dotted names, as given.
      values: per name, (count, *value_shape): a grid axis, or one value per sample.
      kind: `"grid"` (the product of the axes, the first name varying slowest)
        or `"samples"` (row i of every name is element i).
    """

    names: tuple[str, ...]
    values: tuple[np.ndarray, ...]
    kind: str

    @property
    def shape(self) -> tuple[int, ...]:
        """The grid's shape (one axis per name), or `(size,)` for samples."""
        counts = tuple(len(v) for v in self.values)
        return counts if self.kind == "grid" else counts[:1]

    @property
    def size(self) -> int:
        """Number of elements."""
        return math.prod(self.shape)

    def rows(self, start: int, stop: int) -> tuple[np.ndarray, ...]:
        """The values of elements `start:stop`, one (stop - start, *value_shape) per name."""
        if self.kind == "samples":
            return tuple(v[start:stop] for v in self.values)
        index = np.unravel_index(np.arange(start, stop), self.shape)
        return tuple(v[i] for v, i in zip(self.values, index, strict=True))


def _checked_values(name: str, values, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 0:
        array = array[None]
    if array.shape[0] == 0:
        raise ValueError(f"{name}: empty {what}; give at least one value")
    if not np.all(np.isfinite(array)):
        bad = np.flatnonzero(~np.isfinite(array.reshape(len(array), -1)).all(-1))[0]
        raise ValueError(
            f"{name}: {what} value {bad} is not finite ({array[bad]}); give finite numbers"
        )
    return array


def grid(axes: Mapping[str, Any]) -> Batch:
    """The product of grid axes, the first name varying slowest.

    Args:
      axes: `{dotted name: values (count,) or (count, *leaf_shape)}`.

    Raises:
      ValueError: for no axes, an empty axis or a value that is not finite.
    """
    if not axes:
        raise ValueError("an empty grid: give at least one name and its values")
    names = tuple(axes)
    return Batch(names, tuple(_checked_values(n, axes[n], "grid axis") for n in names), "grid")


def samples(columns: Mapping[str, Any]) -> Batch:
    """Explicit samples: element i takes row i of every name.

    Args:
      columns: `{dotted name: values (size,) or (size, *leaf_shape)}`, of one size.

    Raises:
      ValueError: for no names, an empty or non-finite column, or unequal sizes.
    """
    if not columns:
        raise ValueError("no samples: give at least one name and its values")
    names = tuple(columns)
    values = tuple(_checked_values(n, columns[n], "sample") for n in names)
    if len({len(v) for v in values}) > 1:
        counts = ", ".join(f"{n}: {len(v)}" for n, v in zip(names, values, strict=True))
        raise ValueError(f"samples of unequal length ({counts}); give one value per sample")
    return Batch(names, values, "samples")
