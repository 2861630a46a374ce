"""A problem's leaves addressed by dotted names (`gains.kp[0]`, `inertia.platform_mass`).

Where a name points in `Problem.arguments()`, how to set it in a batch of copies,
and the reference's joint angles recomputed after a swept geometry or pose.
"""

from __future__ import annotations

import difflib
import re
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

from rrr3jax.controllers.references import CircleTrajectory, PoseSetpoint
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.problem import Problem

# Positions in `Problem.arguments()` of the initial state (the groups: see `_catalog`).
_STATES = {"initial_pose": 5, "initial_pose_rate": 6}
JOINT_LEAVES = {"reference.theta", "reference.theta_start"}
"""The reference's joint angles, which a sweep recomputes unless it sets them itself."""
_NAME = re.compile(r"^\s*([A-Za-z_][\w.]*?)\s*(?:\[\s*([\d\s,]+)\])?\s*$")


class Leaf(NamedTuple):
    """Where a dotted name points in `Problem.arguments()`.

    Attributes:
      name: the full name, indexed where given (`gains.kp[0]`).
      argument: position in `Problem.arguments()`.
      path: field names from that argument down to the leaf.
      index: index into the leaf, () for all of it.
      shape: shape of the indexed part (what one value must have).
      dtype: the leaf's dtype.
    """

    name: str
    argument: int
    path: tuple[str, ...]
    index: tuple[int, ...]
    shape: tuple[int, ...]
    dtype: Any


def _catalog(problem: Problem) -> dict[str, tuple[int, tuple[str, ...]]]:
    """Every addressable leaf: dotted name -> (argument position, field path)."""
    params = problem.params
    names = {f"geometry.{f}": (2, ("geometry", f)) for f in params.geometry._fields}
    names |= {f"inertia.{f}": (2, ("inertia", f)) for f in params.inertia._fields}
    names["gravity"] = (2, ("gravity",))
    names |= {f"gains.{f}": (3, (f,)) for f in problem.gains._fields}
    names |= {f"reference.{f}": (4, (f,)) for f in getattr(problem.reference, "_fields", ())}
    names |= {state: (position, ()) for state, position in _STATES.items()}
    names |= {f"actuation.{f}": (7, (f,)) for f in ("torque_limit", "noise_std")}
    return names


def leaf_names(problem: Problem) -> tuple[str, ...]:
    """The dotted names `rrr3jax.sweep` accepts for this problem (each may be indexed)."""
    return tuple(_catalog(problem))


def resolve(problem: Problem, name: str) -> Leaf:
    """Where a dotted name points in `problem`.

    Args:
      problem: the problem whose leaves are addressed.
      name: a dotted name, optionally indexed (`gains.kp[0]`); a unique last part
        (`kp`) or a `params.` prefix is accepted too.

    Returns:
      The `Leaf`.

    Raises:
      ValueError: for an unknown name (listing the valid ones) or an index out of range.
    """
    catalog = _catalog(problem)
    match = _NAME.match(name)
    base = match.group(1) if match else name
    base = base.removeprefix("params.")
    if base not in catalog:
        ends = [full for full in catalog if full.rsplit(".", 1)[-1] == base]
        if len(ends) != 1:
            close = difflib.get_close_matches(base, list(catalog), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"unknown sweep leaf {name!r}{hint}; valid names are {', '.join(catalog)} "
                "(optionally indexed, e.g. gains.kp[0])"
            )
        base = ends[0]
    argument, path = catalog[base]
    leaf = problem.arguments()[argument]
    for field in path:
        leaf = getattr(leaf, field)
    leaf = np.asarray(leaf)
    index = tuple(int(i) for i in match.group(2).split(",")) if match and match.group(2) else ()
    if len(index) > leaf.ndim or any(
        not 0 <= i < n for i, n in zip(index, leaf.shape[: len(index)], strict=True)
    ):
        raise ValueError(
            f"{name}: index {list(index)} out of range for {base} of shape {leaf.shape}"
        )
    full = base + (f"[{','.join(map(str, index))}]" if index else "")
    return Leaf(full, argument, path, index, leaf[index].shape, leaf.dtype)


def set_leaf(node, path: tuple[str, ...], leaf: Leaf, value: np.ndarray):
    """A copy of `node` with the batched leaf (n, ...) at `path` set to `value` (n, ...).

    Args:
      node: a pytree of NamedTuples whose leaves carry a leading batch axis n.
      path: field names down to the leaf.
      leaf: the `Leaf` (its `index` picks the part set).
      value: (n, *leaf.shape) one value per element of the batch.
    """
    if path:
        return node._replace(**{path[0]: set_leaf(getattr(node, path[0]), path[1:], leaf, value)})
    node = np.array(node)  # a writable copy
    value = value.reshape(
        len(value), *((1,) * (len(leaf.shape) - value.ndim + 1)), *value.shape[1:]
    )
    node[(slice(None), *leaf.index)] = value
    return node


def _joint_angles(model, params, pose):
    state = model.initial_state(params, pose, jnp.zeros_like(pose))
    return model.observe(params, state).theta


def refresh_reference(model, params, reference):
    """`reference` with its joint angles recomputed from its pose for `params`.

    As in `rrr3jax.problem.build_reference`: the paper model's pose set points are
    deviations from its linearization pose, its joint angles deviations too.
    """
    if isinstance(reference, PoseSetpoint):
        origin = model.linearization_pose if isinstance(model, PaperModel) else 0.0
        pose = reference.pose_target + origin
        return reference._replace(theta=_joint_angles(model, params, pose))
    if isinstance(reference, CircleTrajectory):
        c = reference.center
        start = jnp.stack([c[0] + reference.radius, c[1], reference.orientation])
        return reference._replace(theta_start=_joint_angles(model, params, start))
    return reference
