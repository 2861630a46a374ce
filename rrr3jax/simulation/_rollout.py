"""Simulation layer: `init`, `step` and `rollout`, a `lax.scan` of `step`.

Every step: the controller is evaluated (inside every integrator stage for
`control="continuous"`, or once per step and held for `control="sampled"`, a
zero-order hold as on a real controller and in MuJoCo), the torques are saturated,
the integrator advances the model and the actuator work, the model removes
constraint drift, and the model's status is checked: from the first step whose
status is not OK (or whose state is not finite) the state stays frozen and the
status is kept, so a batch never fills with NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax import integrators
from rrr3jax.algebra.phase import Phase
from rrr3jax.dynamics.base import NON_FINITE, OK, Observation
from rrr3jax.simulation._simulation import Simulation
from rrr3jax.simulation._xla import stage_loop, steps_per_loop


class State(NamedTuple):
    """Where a simulation stands between two steps.

    Attributes:
      phase: the model's state, a `Phase` in the model's coordinates.
      work: () actuator work since t = 0 [J].
      status: () int32 model status (see `rrr3jax.dynamics.base`); from the first
        step whose status is not OK, `step` leaves the state as it was.
      index: () int32 steps taken; the time is `index * dt`.
    """

    phase: Phase
    work: Array
    status: Array
    index: Array


class Trajectory(NamedTuple):
    """Saved samples of a simulation, initial state first; N = num_steps // save_every + 1.

    Attributes:
      t: (N,) time [s].
      theta, theta_rate: (N, 3) actuated angles [rad] and rates [rad/s].
      pose, pose_rate: (N, 3) `(x, y, phi)` [m, m, rad] and its rates [m/s, m/s, rad/s]
        (`theta` and `pose` absolute, for every model).
      tau: (N, 3) actuator torques commanded at the sample [N m].
      platform_wrench: (N, 3) the paper's `tau_x` `(fx, fy, mz)` [N, N, N m].
      energy: (N,) `T + V` [J] (zero potential at y = 0).
      work: (N,) actuator work since t = 0 [J].
      type_i_margin, type_ii_margin: (N,) singularity margins in [0, 1].
      working_modes: (N, 3) elbow signs.
      assembly_sign: (N,) `sign(det Jx)`.
      closure: (N,) loop-closure error [m].
      status: (N,) int32 model status at the sample (see `rrr3jax.dynamics.base`).
      final_state: the model state after the last step (a `Phase`).
    """

    t: Array
    theta: Array
    theta_rate: Array
    pose: Array
    pose_rate: Array
    tau: Array
    platform_wrench: Array
    energy: Array
    work: Array
    type_i_margin: Array
    type_ii_margin: Array
    working_modes: Array
    assembly_sign: Array
    closure: Array
    status: Array
    final_state: Phase


def _noisy(sim: Simulation, observation: Observation, index: Array) -> Observation:
    key = jax.random.fold_in(jax.random.wrap_key_data(sim.actuation.key), index)
    noise = jax.random.normal(key, (4, 3), observation.theta.dtype) * sim.actuation.noise_std
    return Observation(*(value + n for value, n in zip(observation, noise, strict=True)))


def _torque(sim: Simulation, observation: Observation, t: Array, index: Array) -> Array:
    """The saturated torque (3,) [N m] the controller commands for an observation."""
    if sim.control == "sampled":
        observation = _noisy(sim, observation, index)
    tau = sim.controller.torque(sim.gains, sim.params, observation, sim.reference, t)
    return jnp.clip(tau, -sim.actuation.torque_limit, sim.actuation.torque_limit)


def init(sim: Simulation) -> State:
    """The `State` at t = 0: the model's state at `sim.initial`, no work, its status."""
    phase = sim.model.initial_state(sim.params, sim.initial.pose, sim.initial.pose_rate)
    status = sim.model.status(sim.params, phase)
    # Zero work and index derived from a batched value: under vmap the carry then starts
    # batched and `lax.scan` batches its body once (from an unbatched zero, twice).
    work = 0 * status.astype(phase.position.dtype)
    return State(phase, work, status, 0 * status)


def step(sim: Simulation, state: State) -> State:
    """One integrator step of `sim.dt` from `state` (frozen where its status is not OK).

    A loop of steps runs faster on `sim.replace(model=sim.model.for_params(sim.params))`,
    as `rollout` does: the model's robot-only work (the paper model's linearization) is
    then done once, not at every step.
    """
    model, params = sim.model, sim.params
    dt = jnp.asarray(sim.dt, state.work.dtype)
    index = state.index
    t = index * dt
    sampled = sim.control == "sampled"
    held = _torque(sim, model.observe(params, state.phase), t, index) if sampled else None

    @jax.jit  # traced, batched and lowered once for all the integrator's stages
    def field(time, augmented: Phase) -> Phase:
        (position, _), (velocity, _) = augmented
        control = (lambda _: held) if sampled else (lambda o: _torque(sim, o, time, index))
        rates, observation, tau = model.controlled_rates(params, Phase(position, velocity), control)
        power = jnp.dot(tau, observation.theta_rate)
        return Phase((rates.position, power), (rates.velocity, jnp.zeros_like(power)))

    phase, work = state.phase, state.work
    augmented = Phase((phase.position, work), (phase.velocity, jnp.zeros_like(work)))
    (position, new_work), (velocity, _) = integrators.get(sim.integrator)(
        field, augmented, t, dt, stage_loop=stage_loop(model, sim.stage_loop)
    )
    new_phase, settled = model.settle(params, Phase(position, velocity))
    finite = jnp.all(jnp.isfinite(new_phase.position)) & jnp.all(jnp.isfinite(new_phase.velocity))
    new_status = jnp.where(finite, settled, NON_FINITE)
    stop = (state.status != OK) | (new_status != OK)
    keep = lambda new, old: jnp.where(stop, old, new)  # noqa: E731
    return State(
        jax.tree_util.tree_map(keep, new_phase, phase),
        keep(new_work, work),
        jnp.where(state.status != OK, state.status, new_status),
        index + 1,
    )


def _record(sim: Simulation, state: State) -> dict:
    """The `Trajectory` fields of one state (without `final_state`)."""
    model, params = sim.model, sim.params
    t = state.index * jnp.asarray(sim.dt, state.work.dtype)
    observation = model.observe(params, state.phase)
    tau = _torque(sim, observation, t, state.index)
    health = model.diagnostics(params, state.phase, state.status)  # the status a step found
    return dict(
        t=t,
        theta=observation.theta,
        theta_rate=observation.theta_rate,
        pose=observation.pose,
        pose_rate=observation.pose_rate,
        tau=tau,
        platform_wrench=model.platform_wrench(params, observation, tau),
        energy=model.energy(params, state.phase),
        work=state.work,
        type_i_margin=health.type_i_margin,
        type_ii_margin=health.type_ii_margin,
        working_modes=health.working_modes,
        assembly_sign=health.assembly_sign,
        closure=health.closure,
        status=health.status,
    )


def rollout(sim: Simulation) -> Trajectory:
    """Simulates `sim.num_steps` steps from `init(sim)`, saving every `sim.save_every`.

    Not jitted (see `simulate`): vmap it over any leaf of `sim` (parameters, gains,
    references, initial states, noise keys) or differentiate it.

    Returns:
      The `Trajectory` of `sim.num_saved` samples, the initial state first; from the
      first step whose status is not OK the state stays frozen.
    """
    sim = sim.replace(model=sim.model.for_params(sim.params))  # robot-only work, once
    advance = lambda state, _: (step(sim, state), None)  # noqa: E731
    body = jax.checkpoint(advance) if sim.checkpoint else advance
    group = steps_per_loop(sim.save_every, stage_loop(sim.model, sim.stage_loop))

    def block(state, _):
        if 1 < group < sim.save_every:  # a group of 1 would only nest a loop of one step
            inner = lambda s, _: (jax.lax.scan(body, s, length=group)[0], None)  # noqa: E731
            state, _ = jax.lax.scan(inner, state, length=sim.save_every // group)
        else:
            state, _ = jax.lax.scan(body, state, length=sim.save_every)
        return state, state

    if sim.checkpoint and sim.num_steps > sim.save_every:
        # With one block, recomputing it would store the states the forward pass can
        # store itself: the block checkpoint saves memory only when there are several.
        block = jax.checkpoint(block)

    state0 = init(sim)
    final, saved = jax.lax.scan(block, state0, length=sim.num_steps // sim.save_every)
    states = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a[None], b]), state0, saved)
    samples = jax.vmap(lambda state: _record(sim, state))(states)
    return Trajectory(**samples, final_state=final.phase)
