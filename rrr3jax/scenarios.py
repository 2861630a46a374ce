"""Scenarios: the batch of situations a tuning loss is averaged over.

References, robot parameters and initial states, every leaf with a leading axis B.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from rrr3jax.params import RobotParams
from rrr3jax.problem import Problem


class Scenarios(NamedTuple):
    """A batch of B situations the loss is averaged over (leading axis B on every leaf).

    Attributes:
      reference: the references (one pytree structure, leaves (B, ...)).
      params: `RobotParams` with leaves (B, ...).
      initial_pose, initial_pose_rate: (B, 3) [m, m, rad] and [m/s, m/s, rad/s].
      weight: (B,) weights of the scenarios in the mean (`objective` divides by their sum).
    """

    reference: Any
    params: RobotParams
    initial_pose: jax.Array
    initial_pose_rate: jax.Array
    weight: jax.Array


def _stack(items: Sequence) -> Any:
    """Stacks pytrees of one structure; strongly typed, so batches built from Python
    numbers and from arrays compile alike."""

    def stack(*leaves):
        stacked = jnp.stack(leaves)
        return stacked.astype(stacked.dtype)

    return jax.tree_util.tree_map(stack, *items)


def make_scenarios(
    problem: Problem,
    references: Sequence | None = None,
    params: Sequence[RobotParams] | None = None,
    initial_states: Sequence[tuple[jax.Array, jax.Array]] | None = None,
) -> Scenarios:
    """Every combination of references x robot parameters x initial states, equally weighted.

    Each list defaults to the problem's own; an initial state is `(pose (3,), twist (3,))`.

    The references' joint angles are not recomputed for other parameters: vary
    inertias, masses and gravity, or give one reference per geometry.

    Raises:
      ValueError: for an empty list or references of different kinds.
    """
    references = [problem.reference] if references is None else list(references)
    params = [problem.params] if params is None else list(params)
    if initial_states is None:
        initial_states = [(problem.initial_pose, problem.initial_pose_rate)]
    for name, items in (("references", references), ("params", params)):
        if not items:
            raise ValueError(f"make_scenarios: {name} is empty; give at least one or None")
    if not initial_states:
        raise ValueError("make_scenarios: initial_states is empty; give at least one or None")
    kinds = {type(r).__name__ for r in references}
    if len(kinds) > 1:
        raise ValueError(
            f"make_scenarios: references of different kinds ({', '.join(sorted(kinds))}) "
            "cannot share one batch; tune with one kind of reference"
        )
    combos = list(itertools.product(references, params, initial_states))
    dtype = problem.initial_pose.dtype
    return Scenarios(
        reference=_stack([c[0] for c in combos]),
        params=_stack([c[1] for c in combos]),
        initial_pose=jnp.stack([jnp.asarray(c[2][0], dtype) for c in combos]),
        initial_pose_rate=jnp.stack([jnp.asarray(c[2][1], dtype) for c in combos]),
        weight=jnp.full(len(combos), 1.0 / len(combos), dtype),
    )
