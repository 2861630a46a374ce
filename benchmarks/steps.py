"""One step of `rrr3jax.simulate.rollout`, and its parts, for profiling.

`step_function(model, ..., part)` returns `advance(carry, index) -> carry` for one
robot, the body of rollout's inner `lax.scan`:

- `"full"`: what rollout does every step (a copy of its `advance`: the controller
  and the model's vector field at every RK4 stage, the actuator work, then
  `model.project`, the finiteness check, `model.status` and the freeze);
- `"no_checks"`: the same without project, finiteness, status and freeze;
- `"field"`: RK4 of the closed-loop vector field only (no work integral either).

`final_state(...)` scans a part over `num_steps` steps. The throughput script
checks that `"full"` reproduces `rrr3jax.simulate.rollout`'s final state, so this
copy cannot drift silently from the code it profiles.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rrr3jax import integrators
from rrr3jax.dynamics.base import NON_FINITE, OK
from rrr3jax.phase import Phase

PARTS = ("full", "no_checks", "field")


def step_function(model, controller, params, gains, reference, actuation, dt, part="full"):
    """`advance(carry, index) -> carry`, carry `((state, work), status)`, for one robot."""
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}: choose one of {PARTS}")
    step = integrators.get("rk4")

    def torque_of(observation, t):
        tau = controller.torque(gains, params, observation, reference, t)
        return jnp.clip(tau, -actuation.torque_limit, actuation.torque_limit)

    def advance(carry, index):
        (state, work), status = carry
        t = index * dt
        if part == "field":

            def plain(time, current):
                return model.controlled_rates(params, current, lambda o: torque_of(o, time))[0]

            return ((step(plain, state, t, dt), work), status)

        def field(time, augmented):
            (position, _), (velocity, _) = augmented
            rates, observation, tau = model.controlled_rates(
                params, Phase(position, velocity), lambda o: torque_of(o, time)
            )
            power = jnp.dot(tau, observation.theta_rate)
            return Phase((rates.position, power), (rates.velocity, jnp.zeros_like(power)))

        augmented = Phase((state.position, work), (state.velocity, jnp.zeros_like(work)))
        (position, new_work), (velocity, _) = step(field, augmented, t, dt)
        if part == "no_checks":
            return ((Phase(position, velocity), new_work), status)
        new_state, settled = model.settle(params, Phase(position, velocity))
        finite = jnp.all(jnp.isfinite(new_state.position)) & jnp.all(
            jnp.isfinite(new_state.velocity)
        )
        new_status = jnp.where(finite, settled, NON_FINITE)
        stop = (status != OK) | (new_status != OK)
        keep = lambda new, old: jnp.where(stop, old, new)  # noqa: E731
        carry_state = jax.tree_util.tree_map(keep, new_state, state)
        return ((carry_state, keep(new_work, work)), jnp.where(status != OK, status, new_status))

    return advance


def initial_carry(model, params, initial_pose, initial_pose_rate):
    """`((state, work), status)` at t = 0, as rollout builds it."""
    state = model.initial_state(params, initial_pose, initial_pose_rate)
    dtype = state.position.dtype
    return ((state, jnp.zeros((), dtype)), model.status(params, state))


def final_state(
    model,
    controller,
    params,
    gains,
    reference,
    initial_pose,
    initial_pose_rate,
    actuation,
    dt,
    *,
    num_steps,
    part="full",
):
    """The model state after `num_steps` steps of `part`, for one robot (vmap it)."""
    carry = initial_carry(model, params, initial_pose, initial_pose_rate)
    dt = jnp.asarray(dt, carry[0][0].position.dtype)
    advance = step_function(model, controller, params, gains, reference, actuation, dt, part)
    carry, _ = jax.lax.scan(lambda c, i: (advance(c, i), None), carry, jnp.arange(num_steps))
    return carry[0][0]
