"""Tuning layer: the weighted mean of a `Loss` over scenarios, in the tuned variables.

The optimizer's variables `z` are mapped to gains and controller fields of a
`Simulation` (`Parametrization`, `with_variables`), every scenario is simulated with
them (`batch_rollout`), and `objective` averages the `Loss` over the scenarios.

`forward_gradient` makes the reverse-mode derivative of such a function out of one
forward-mode derivative per variable.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from rrr3jax.controllers.base import Gains
from rrr3jax.simulation import Simulation, Trajectory, rollout
from rrr3jax.tuning.losses import Loss
from rrr3jax.tuning.scenarios import Scenarios, scenario_axes

PARAMETRIZATIONS = ("log", "softplus")
GAIN_NAMES = ("kp", "kd")


def _replace_fields(controller, values: dict):
    if not values:
        return controller
    if dataclasses.is_dataclass(controller):
        return dataclasses.replace(controller, **values)
    return controller._replace(**values)


def _field_names(controller) -> tuple[str, ...]:
    if dataclasses.is_dataclass(controller):
        return tuple(f.name for f in dataclasses.fields(controller))
    return tuple(getattr(controller, "_fields", ()))


@dataclasses.dataclass(frozen=True)
class Parametrization:
    """How the optimizer's variables `z` map to gains and controller fields.

    Attributes:
      gains: names of the tuned gains, a subset of ("kp", "kd").
      controller_fields: names of the tuned array fields of the controller.
      tie_joints: one value of each gain shared by the three joints.
      positivity: "log" (`k = exp z`) or "softplus" (`k = softplus z`).
    """

    gains: tuple[str, ...] = GAIN_NAMES
    controller_fields: tuple[str, ...] = ()
    tie_joints: bool = False
    positivity: str = "log"

    def __post_init__(self):
        """Checks the names (any sequence of them is kept as a tuple).

        Raises:
          ValueError: one line, starting "tune:", for an unknown gain or positivity, or
            nothing to tune.
        """
        object.__setattr__(self, "gains", tuple(self.gains))
        object.__setattr__(self, "controller_fields", tuple(self.controller_fields))
        unknown = [g for g in self.gains if g not in GAIN_NAMES]
        if unknown:
            raise ValueError(f"tune: unknown gain(s) {unknown}; tune a subset of {GAIN_NAMES}")
        if not self.gains and not self.controller_fields:
            raise ValueError("tune: nothing to tune; name gains and/or controller_fields")
        if self.positivity not in PARAMETRIZATIONS:
            raise ValueError(
                f"tune: unknown positivity {self.positivity!r}; choose one of {PARAMETRIZATIONS}"
            )

    def validate(self, gains: Gains, controller) -> None:
        """Checks the parametrization against a simulation's gains and controller.

        Raises:
          ValueError: one line, starting "tune:", for a field the controller does not
            have, or starting gains that are not positive.
        """
        fields = _field_names(controller)
        for name in self.controller_fields:
            if name not in fields or not hasattr(getattr(controller, name), "shape"):
                arrays = [f for f in fields if hasattr(getattr(controller, f), "shape")]
                raise ValueError(
                    f"tune: the controller {type(controller).__name__} has no array field "
                    f"{name!r}; choose from {arrays or 'none (it has no array fields)'}"
                )
        for name in self.gains:
            k = np.asarray(getattr(gains, name))
            if not np.all(np.isfinite(k)) or np.any(k <= 0):
                raise ValueError(
                    f"tune: the initial {name} {k.tolist()} must be positive and finite (the "
                    "gains are tuned as exp or softplus of a free variable); set controller."
                    f"{name} > 0"
                )

    def positive(self, z: jax.Array) -> jax.Array:
        """Gains `k > 0` of variables `z` (any shape): `exp z` or `softplus z`."""
        return jnp.exp(z) if self.positivity == "log" else jax.nn.softplus(z)

    def unconstrained(self, k: jax.Array) -> jax.Array:
        """Variables `z` of gains `k > 0` (any shape): the inverse of `positive`."""
        return jnp.log(k) if self.positivity == "log" else k + jnp.log(-jnp.expm1(-k))

    def initial(self, gains: Gains, controller) -> dict:
        """The variables `z` of a simulation's gains and controller.

        Returns:
          `{gain name: (3,), or (1,) with tie_joints; "controller": {field: array}}`.
        """
        z = {}
        for name in self.gains:
            k = jnp.asarray(getattr(gains, name))
            z[name] = self.unconstrained(jnp.mean(k, keepdims=True) if self.tie_joints else k)
        z["controller"] = {
            name: jnp.asarray(getattr(controller, name)) for name in self.controller_fields
        }
        return z

    def apply(self, z: dict, gains: Gains, controller) -> tuple[Gains, Any]:
        """Gains and controller with the tuned values of `z` put in."""
        tuned = {
            n: jnp.broadcast_to(self.positive(z[n]), jnp.shape(getattr(gains, n)))
            for n in self.gains
        }
        return gains._replace(**tuned), _replace_fields(controller, z["controller"])


def with_variables(sim: Simulation, z: dict, parametrization: Parametrization) -> Simulation:
    """`sim` with the gains and controller fields of the variables `z` put in."""
    gains, controller = parametrization.apply(z, sim.gains, sim.controller)
    return sim.replace(gains=gains, controller=controller)


def batch_rollout(sim: Simulation, scenarios: Scenarios) -> Trajectory:
    """`rollout` of every scenario, one `jax.vmap` over `scenarios.batched(sim)`.

    Args:
      sim: the simulation: its model, controller, gains, actuation, `dt` and static
        fields are shared by every scenario.
      scenarios: B situations (leading axis B on every leaf).

    Returns:
      The `Trajectory` of every scenario, each leaf with a leading axis B.
    """
    return jax.vmap(rollout, in_axes=(scenario_axes(sim),))(scenarios.batched(sim))


def scenario_terms(loss: Loss, trajectories: Trajectory, scenarios: Scenarios) -> dict:
    """Every loss term of every scenario, `{name: (B,)}` (see `Loss.terms`)."""
    return jax.vmap(loss.terms)(trajectories, scenarios.reference, scenarios.params)


def objective(
    z: dict,
    sim: Simulation,
    loss: Loss,
    scenarios: Scenarios,
    parametrization: Parametrization,
) -> jax.Array:
    """The weighted mean () over `scenarios` of `loss` at variables `z`.

    Args:
      z: the optimizer's variables (see `Parametrization.initial`).
      sim: the simulation whose gains and controller fields `z` replaces (with
        `checkpoint=True`, differentiated with `jax.checkpoint`).
      loss: the `Loss`.
      scenarios: B situations and their weights.
      parametrization: how `z` maps to gains and controller fields.
    """
    trajectories = batch_rollout(with_variables(sim, z, parametrization), scenarios)
    per_scenario = jax.vmap(loss)(trajectories, scenarios.reference, scenarios.params)
    return jnp.sum(scenarios.weight * per_scenario) / jnp.sum(scenarios.weight)


def forward_gradient(f: Callable) -> Callable:
    """`f(z, data) -> ()` whose reverse-mode derivative in `z` is made in forward mode.

    One `jax.jvp` per scalar of `z` (mapped with `lax.map`, so the simulation is
    traced once), the value taken from the first; `data` gets no derivative.

    Args:
      f: `f(z, data) -> ()`, `z` a pytree of arrays.

    Returns:
      `g(z, data)`, equal to `f`, with a `jax.custom_vjp`.
    """

    @jax.custom_vjp
    def g(z, data):
        return f(z, data)

    def g_fwd(z, data):
        flat, unravel = ravel_pytree(z)

        def directional(tangent):
            return jax.jvp(lambda x: f(unravel(x), data), (flat,), (tangent,))

        values, slopes = jax.lax.map(directional, jnp.eye(flat.size, dtype=flat.dtype))
        return values[0], unravel(slopes)

    def g_bwd(grad, cotangent):
        return jax.tree.map(lambda d: cotangent * d, grad), None

    g.defvjp(g_fwd, g_bwd)
    return g
