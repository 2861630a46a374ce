"""Simulation layer: a `Simulation`'s leaves addressed by dotted names.

A name is a leaf's path in the tree (`jax.tree_util` key paths) written with dots:
`gains.kp`, `geometry.base` (the `params.` prefix may be left out), `inertia.platform_mass`,
`reference.pose_target`, `initial.pose`, `actuation.torque_limit`. It may end in an index,
`gains.kp[0]` or `geometry.base[2,1]`, to address one element, and a unique last part is
enough (`kp`, `platform_mass`). The names come from the tree itself: a controller's or
reference's new field is addressable as soon as it exists.

Examples:
  >>> from rrr3jax import robots
  >>> from rrr3jax.simulation import Simulation, resolve, with_values
  >>> sim = Simulation.from_config(robots.load("canonical-1"))
  >>> resolve(sim, "kp[0]").name, resolve(sim, "platform_mass").name
  ('gains.kp[0]', 'inertia.platform_mass')
  >>> with_values(sim, {"gains.kp": 5.0}).gains.kp.tolist()
  [5.0, 5.0, 5.0]
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jax.tree_util import KeyPath, keystr, tree_flatten_with_path, tree_map_with_path

from rrr3jax.controllers.references import CircleTrajectory, JointStep, PoseSetpoint
from rrr3jax.simulation._config import joint_angles
from rrr3jax.simulation._simulation import Simulation

ELEMENT_FIELDS = ("params", "gains", "reference", "initial", "actuation")
"""The fields of a `Simulation` that may differ between the elements of a batch; the
model, the controller and `dt` are shared."""
LEGACY_NAMES = {"initial_pose": "initial.pose", "initial_pose_rate": "initial.pose_rate"}
"""Names of earlier releases, still accepted (in sweep files and `--grid` options)."""
JOINT_LEAVES = {"reference.theta", "reference.theta_start"}
"""The reference's joint angles, which `with_values` recomputes unless it sets them."""
_NAME = re.compile(r"^\s*([A-Za-z_][\w.]*?)\s*(?:\[\s*([\d\s,]+)\])?\s*$")


class Leaf(NamedTuple):
    """Where a dotted name points in a `Simulation`.

    Attributes:
      name: the full name, indexed where given (`gains.kp[0]`).
      path: the leaf's `jax.tree_util` key path from the `Simulation`.
      index: index into the leaf, () for all of it.
      shape: shape of the indexed part (what one value must have).
      dtype: the leaf's dtype.
    """

    name: str
    path: KeyPath
    index: tuple[int, ...]
    shape: tuple[int, ...]
    dtype: Any


def _dotted(path: KeyPath) -> str:
    return keystr(path, simple=True, separator=".").removeprefix("params.")


def _catalog(sim: Simulation) -> dict[str, tuple[KeyPath, Any]]:
    """Every addressable leaf, in tree order: dotted name -> (key path, value)."""
    leaves, _ = tree_flatten_with_path(sim)
    return {
        _dotted(path): (path, leaf)
        for path, leaf in leaves
        if path[0].name in ELEMENT_FIELDS and jnp.issubdtype(jnp.result_type(leaf), jnp.floating)
    }


def leaf_names(sim: Simulation) -> tuple[str, ...]:
    """The dotted names of `sim`'s addressable leaves (each may be indexed)."""
    return tuple(_catalog(sim))


def resolve(sim: Simulation, name: str) -> Leaf:
    """Where a dotted name points in `sim`.

    Args:
      sim: the simulation whose leaves are addressed.
      name: a dotted name, optionally indexed (`gains.kp[0]`); a unique last part
        (`kp`) or a `params.` prefix is accepted too.

    Raises:
      ValueError: for an unknown name (listing the valid ones) or an index out of range.
    """
    catalog = _catalog(sim)
    match = _NAME.match(name)
    base = match.group(1) if match else name
    base = LEGACY_NAMES.get(base, base).removeprefix("params.")
    if base not in catalog:
        ends = [full for full in catalog if full.rsplit(".", 1)[-1] == base]
        if len(ends) != 1:
            close = difflib.get_close_matches(base, list(catalog), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"unknown leaf {name!r}{hint}; valid names are {', '.join(catalog)} "
                "(optionally indexed, e.g. gains.kp[0])"
            )
        base = ends[0]
    path, value = catalog[base]
    shape = np.shape(value)
    index = tuple(int(i) for i in match.group(2).split(",")) if match and match.group(2) else ()
    if len(index) > len(shape) or any(
        not 0 <= i < n for i, n in zip(index, shape[: len(index)], strict=True)
    ):
        raise ValueError(f"{name}: index {list(index)} out of range for {base} of shape {shape}")
    full = base + (f"[{','.join(map(str, index))}]" if index else "")
    return Leaf(full, path, index, shape[len(index) :], jnp.result_type(value))


def needs_reference_refresh(names: Iterable[str]) -> bool:
    """Whether setting these resolved names moves the reference's joint angles: a
    geometry, reference or initial-state leaf is set and the joint angles themselves
    are not."""
    bases = {name.split("[")[0] for name in names}
    return not JOINT_LEAVES & bases and any(
        base.startswith(("geometry.", "reference.", "initial.")) for base in bases
    )


def with_values(sim: Simulation, values: Mapping[str, Any]) -> Simulation:
    """`sim` with the named leaves set, for use inside `jax.jit` and `jax.vmap` too.

    A number given for a vector leaf (or part) broadcasts: `{"gains.kp": 5.0}` sets all
    three joints. Where a geometry, reference or initial-state leaf is set, the
    reference's joint angles are recomputed (`refresh_reference`), so a joint controller
    still aims at the same pose (or steps from the new initial pose), unless the joint
    angles are set too.

    Args:
      sim: the simulation.
      values: `{dotted name: value}`, each value of the addressed part's shape or a number.

    Raises:
      ValueError: for an unknown name, a leaf set twice, or a value of the wrong shape.
    """
    leaves = [resolve(sim, name) for name in values]
    names = [leaf.name for leaf in leaves]
    if len(set(names)) < len(names):
        raise ValueError(f"a leaf is set twice ({', '.join(names)}); give each name once")
    updates: dict[KeyPath, list] = {}
    for leaf, value in zip(leaves, values.values(), strict=True):
        value = jnp.asarray(value, leaf.dtype)
        if value.shape not in ((), leaf.shape):
            raise ValueError(
                f"{leaf.name}: the value must be a number or of shape {leaf.shape}, got "
                f"shape {value.shape}"
            )
        updates.setdefault(leaf.path, []).append((leaf.index, jnp.broadcast_to(value, leaf.shape)))

    def update(path, x):
        for index, value in updates.get(path, ()):
            x = jnp.asarray(x).at[index].set(value) if index else value
        return x

    sim = tree_map_with_path(update, sim)
    if needs_reference_refresh(names):
        sim = sim.replace(reference=refresh_reference(sim))
    return sim


def batch_axes(sim: Simulation, names: Iterable[str] | None = None) -> Simulation:
    """A `jax.vmap` `in_axes` tree for `sim`: 0 at the named leaves, None elsewhere.

    Args:
      sim: the simulation whose batched copy will be mapped over.
      names: dotted names (unindexed) of the leaves that carry a leading batch axis;
        None for every leaf of `ELEMENT_FIELDS` (a batch of whole robots and references).

    Examples:
      >>> import jax
      >>> from rrr3jax import robots
      >>> from rrr3jax.simulation import Simulation, batch_axes, rollout
      >>> sim = Simulation.from_config(robots.load("canonical-1")).replace(num_steps=10)
      >>> axes = batch_axes(sim, ["gains.kp"])
      >>> sims = sim.replace(gains=sim.gains._replace(kp=jax.numpy.ones((4, 3))))
      >>> jax.vmap(rollout, in_axes=(axes,))(sims).theta.shape
      (4, 11, 3)
    """
    if names is None:
        batched = lambda path: path[0].name in ELEMENT_FIELDS  # noqa: E731
    else:
        paths = {resolve(sim, name).path for name in names}
        batched = lambda path: path in paths  # noqa: E731
    return tree_map_with_path(lambda path, _: 0 if batched(path) else None, sim)


def refresh_reference(sim: Simulation):
    """`sim.reference` with its joint angles recomputed for `sim.params`, as
    `Simulation.from_config` makes them: from a pose set point's pose, a trajectory's
    start, or a joint step's initial pose (`sim.initial.pose`)."""
    reference, model, params = sim.reference, sim.model, sim.params
    if isinstance(reference, PoseSetpoint):
        return reference._replace(theta=joint_angles(model, params, reference.pose_target))
    if isinstance(reference, JointStep):
        initial = joint_angles(model, params, sim.initial.pose)
        return reference._replace(theta=initial + reference.step)
    if isinstance(reference, CircleTrajectory):
        c = reference.center
        start = jnp.stack([c[0] + reference.radius, c[1], reference.orientation])
        return reference._replace(theta_start=joint_angles(model, params, start))
    return reference
