"""Tuning layer: the batch of situations a tuning loss is averaged over.

A scenario is a `Simulation` with its own reference, robot parameters and initial
state; the model, controller, gains, actuation and `dt` are shared by all of them.
`Scenarios` holds the varied fields with a leading axis B, and `batched` puts them
into a `Simulation` that `jax.vmap(rollout, in_axes=(scenario_axes(sim),))` runs.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.tree_util import tree_map_with_path

from rrr3jax.robots.params import RobotParams
from rrr3jax.simulation import InitialState, Simulation

SCENARIO_FIELDS = ("reference", "params", "initial")
"""The fields of a `Simulation` that differ between scenarios."""


class Scenarios(NamedTuple):
    """A batch of B situations the loss is averaged over (leading axis B on every leaf).

    Attributes:
      reference: the references (one pytree structure, leaves (B, ...)).
      params: `RobotParams` with leaves (B, ...).
      initial: the `InitialState`s: `pose` (B, 3) [m, m, rad] and `pose_rate`
        (B, 3) [m/s, m/s, rad/s].
      weight: (B,) weights of the scenarios in the mean (`objective` divides by their sum).
    """

    reference: Any
    params: RobotParams
    initial: InitialState
    weight: jax.Array

    def batched(self, sim: Simulation) -> Simulation:
        """`sim` with the scenarios' reference, params and initial state (leaves (B, ...))."""
        return sim.replace(reference=self.reference, params=self.params, initial=self.initial)


def scenario_axes(sim: Simulation) -> Simulation:
    """The `jax.vmap` `in_axes` of `Scenarios.batched(sim)`: 0 on the leaves of
    `SCENARIO_FIELDS`, None on the shared ones."""
    return tree_map_with_path(lambda path, _: 0 if path[0].name in SCENARIO_FIELDS else None, sim)


def _stack(items: Sequence) -> Any:
    """Stacks pytrees of one structure; strongly typed, so batches built from Python
    numbers and from arrays compile alike."""

    def stack(*leaves):
        stacked = jnp.stack(leaves)
        return stacked.astype(stacked.dtype)

    return jax.tree_util.tree_map(stack, *items)


def make_scenarios(
    sim: Simulation,
    references: Sequence | None = None,
    params: Sequence[RobotParams] | None = None,
    initial_states: Sequence[InitialState] | None = None,
) -> Scenarios:
    """Every combination of references x robot parameters x initial states, equally weighted.

    Each list defaults to the simulation's own; an initial state is an `InitialState`
    (or a pair `(pose (3,), pose_rate (3,))`).

    The references' joint angles are not recomputed for other parameters: vary
    inertias, masses and gravity, or give one reference per geometry.

    Raises:
      ValueError: for an empty list or references of different kinds.
    """
    references = [sim.reference] if references is None else list(references)
    params = [sim.params] if params is None else list(params)
    initial_states = [sim.initial] if initial_states is None else list(initial_states)
    for name, items in (
        ("references", references),
        ("params", params),
        ("initial_states", initial_states),
    ):
        if not items:
            raise ValueError(f"make_scenarios: {name} is empty; give at least one or None")
    kinds = {type(r).__name__ for r in references}
    if len(kinds) > 1:
        raise ValueError(
            f"make_scenarios: references of different kinds ({', '.join(sorted(kinds))}) "
            "cannot share one batch; tune with one kind of reference"
        )
    combos = list(itertools.product(references, params, initial_states))
    dtype = sim.initial.pose.dtype
    initial = [InitialState(*(jnp.asarray(x, dtype) for x in c[2])) for c in combos]
    return Scenarios(
        reference=_stack([c[0] for c in combos]),
        params=_stack([c[1] for c in combos]),
        initial=_stack(initial),
        weight=jnp.full(len(combos), 1.0 / len(combos), dtype),
    )
