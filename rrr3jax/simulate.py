"""Closed-loop simulation: a model, a controller and a fixed-step integrator in `lax.scan`.

`rollout` is the pure function (vmap it over any leaf: parameters, gains,
references, initial states, noise keys); `simulate` is its jitted entry point.
Every step: the controller is evaluated (inside every integrator stage for
`control="continuous"`, or once per step and held for `control="sampled"`,
a zero-order hold as on a real controller and in MuJoCo), the torques are
saturated, the integrator advances the model and the actuator work, the model
removes constraint drift, and the model's status is checked: from the first
step whose status is not OK (or whose state is not finite) the state stays
frozen and the status is kept, so a batch never fills with NaN.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.sharding import Mesh, PartitionSpec

from rrr3jax import integrators
from rrr3jax.controllers.base import Controller, Gains
from rrr3jax.controllers.references import Reference
from rrr3jax.dynamics.base import NON_FINITE, OK, Model, Observation
from rrr3jax.params import RobotParams
from rrr3jax.phase import Phase

CONTROL_MODES = ("continuous", "sampled")


class Actuation(NamedTuple):
    """Actuator and sensor models, leaves so they can be swept.

    Attributes:
      torque_limit: (3,) saturation `|tau_i| <= limit_i` [N m]; `inf` for none.
      noise_std: (3,) standard deviation of the noise added to every measured
        coordinate of joint i and pose coordinate i (angles [rad], rates [rad/s]
        or [m], [m/s]); 0 for none. Needs `control="sampled"`.
      key: a `jax.random` key for the noise, folded with the step index.
    """

    torque_limit: Array
    noise_std: Array
    key: Array


def ideal_actuation(dtype=None) -> Actuation:
    """An `Actuation` with no saturation (infinite limits) and no noise, leaves in `dtype`."""
    dtype = dtype or jnp.result_type(float)
    return Actuation(
        jnp.full(3, jnp.inf, dtype), jnp.zeros(3, dtype), jax.random.key_data(jax.random.key(0))
    )


class Trajectory(NamedTuple):
    """Saved samples of a simulation, initial state first; N = num_steps // save_every + 1.

    Attributes:
      t: (N,) time [s].
      theta, theta_rate: (N, 3) actuated angles [rad] and rates [rad/s].
      pose, pose_rate: (N, 3) `(x, y, phi)` [m, m, rad] and its rates [m/s, m/s, rad/s]
        (deviations from the linearization configuration for the paper model, as are
        `theta` and `theta_rate`).
      tau: (N, 3) actuator torques commanded at the sample [N m].
      platform_wrench: (N, 3) the paper's `tau_x` `(fx, fy, mz)` [N, N, N m].
      energy: (N,) `T + V` [J].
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


def _noisy(observation: Observation, actuation: Actuation, step: Array) -> Observation:
    key = jax.random.fold_in(jax.random.wrap_key_data(actuation.key), step)
    noise = jax.random.normal(key, (4, 3), observation.theta.dtype) * actuation.noise_std
    return Observation(*(value + n for value, n in zip(observation, noise, strict=True)))


STEPS_PER_LOOP = 4
"""Most steps of a block that one innermost loop runs (a divisor of `save_every`).

XLA's CPU runtime runs a loop body's kernels one after another only where none touches a
buffer over 512 bytes, and otherwise dispatches them to its thread pool, which for one
robot costs more than the kernels: groups of 4 steps keep what a reverse-mode gradient
stacks per group (RK4's 4 stage inputs, 4 x 4 x 3 floats a leaf for the task model; a
checkpointed step's state, 4 x 9 floats for the constrained model) under that size
(`python benchmarks/studies/loop_groups.py`)."""


INLINED_STEPS_PER_LOOP = 8
"""`STEPS_PER_LOOP` for a model without `stage_loop` (the paper model).

Its gradient stores 3 floats a leaf per step, so groups of 8 stay under 512 bytes, and
its steps are so cheap that groups of 4 slow its batched forward rollout."""


def _steps_per_loop(save_every: int, stage_loop: bool) -> int:
    """The largest divisor of `save_every` not over `STEPS_PER_LOOP` (or the inlined limit)."""
    limit = STEPS_PER_LOOP if stage_loop else INLINED_STEPS_PER_LOOP
    return max(d for d in range(1, limit + 1) if save_every % d == 0)


def rollout(
    model: Model,
    controller: Controller,
    params: RobotParams,
    gains: Gains,
    reference: Reference,
    initial_pose: Array,
    initial_pose_rate: Array,
    actuation: Actuation,
    dt: Array,
    *,
    num_steps: int,
    save_every: int = 1,
    integrator: str = "rk4",
    control: str = "continuous",
    checkpoint: bool = False,
) -> Trajectory:
    """Simulates one robot for `num_steps` steps of `dt` from a pose and a twist.

    `num_steps`, `save_every`, `integrator`, `control` and `checkpoint` are static;
    every other argument is a pytree of array leaves (vmap over any of them).

    Args:
      model: the dynamics (`TaskModel`, `ConstrainedModel`, `PaperModel`).
      controller: a `Controller`.
      params: the robot.
      gains: the controller's `Gains`.
      reference: what the controller tracks.
      initial_pose: (3,) platform pose (x [m], y [m], phi [rad]) at t = 0.
      initial_pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.
      actuation: torque saturation and sensor noise (`ideal_actuation()` for none).
      dt: () integrator step [s].
      num_steps: steps to take, a positive multiple of `save_every`.
      save_every: steps per saved sample.
      integrator: a name of `rrr3jax.integrators.NAMES`.
      control: "continuous" (the controller inside every integrator stage) or
        "sampled" (once per step and held, with the sensor noise of `actuation`).
      checkpoint: make reverse-mode differentiation store a step's state, not its
        intermediates, and recompute the step from it (`jax.checkpoint` on each
        step). Without it, a model with `stage_loop` still stores only each
        integrator stage's input (see `integrators.chained_stages`; the constrained
        model's `settle` stores its settled state). With several saved samples it
        also keeps only one state per saved sample and recomputes the `save_every`
        steps between them: memory then grows with the saved samples plus
        `save_every`, not the steps, for one more forward pass.

    Returns:
      The `Trajectory` of `num_steps // save_every + 1` samples, the initial state
      first; from the first step whose status is not OK the state stays frozen.

    Raises:
      ValueError: for an unknown `control` or a `num_steps` that is not a positive
        multiple of `save_every`.
    """
    if control not in CONTROL_MODES:
        raise ValueError(f"unknown control mode {control!r}: choose one of {CONTROL_MODES}")
    if num_steps < 1 or save_every < 1 or num_steps % save_every:
        raise ValueError(
            f"num_steps={num_steps} must be a positive multiple of save_every={save_every}"
        )
    step = integrators.get(integrator)
    sampled = control == "sampled"

    def torque_of(observation: Observation, t: Array, index: Array) -> Array:
        if sampled:
            observation = _noisy(observation, actuation, index)
        tau = controller.torque(gains, params, observation, reference, t)
        return jnp.clip(tau, -actuation.torque_limit, actuation.torque_limit)

    def torque_at(state: Phase, t: Array, index: Array) -> Array:
        return torque_of(model.observe(params, state), t, index)

    def advance(carry, index):
        (state, work), status = carry
        t = index * dt
        held = torque_at(state, t, index) if sampled else None

        @jax.jit  # traced, batched and lowered once for all the integrator's stages
        def field(time, augmented: Phase) -> Phase:
            (position, _), (velocity, _) = augmented
            control = (lambda _: held) if sampled else (lambda o: torque_of(o, time, index))
            rates, observation, tau = model.controlled_rates(
                params, Phase(position, velocity), control
            )
            power = jnp.dot(tau, observation.theta_rate)
            return Phase((rates.position, power), (rates.velocity, jnp.zeros_like(power)))

        augmented = Phase((state.position, work), (state.velocity, jnp.zeros_like(work)))
        (position, new_work), (velocity, _) = step(
            field, augmented, t, dt, stage_loop=model.stage_loop
        )
        new_state, settled = model.settle(params, Phase(position, velocity))
        finite = jnp.all(jnp.isfinite(new_state.position)) & jnp.all(
            jnp.isfinite(new_state.velocity)
        )
        new_status = jnp.where(finite, settled, NON_FINITE)
        stop = (status != OK) | (new_status != OK)
        keep = lambda new, old: jnp.where(stop, old, new)  # noqa: E731
        carry_state = jax.tree_util.tree_map(keep, new_state, state)
        carry = ((carry_state, keep(new_work, work)), jnp.where(status != OK, status, new_status))
        return carry, None

    def block(carry, first_index):
        body = jax.checkpoint(advance) if checkpoint else advance
        steps = first_index + jnp.arange(save_every)
        group = _steps_per_loop(save_every, model.stage_loop)
        if 1 < group < save_every:  # a group of 1 would only nest a loop of one step
            inner = lambda c, group_steps: (jax.lax.scan(body, c, group_steps)[0], None)  # noqa: E731
            carry, _ = jax.lax.scan(inner, carry, steps.reshape(-1, group))
        else:
            carry, _ = jax.lax.scan(body, carry, steps)
        return carry, carry

    if checkpoint and num_steps > save_every:
        # With one block, recomputing it would store the states the forward pass can
        # store itself: the block checkpoint saves memory only when there are several.
        block = jax.checkpoint(block)

    def record(state: Phase, work: Array, status: Array, index: Array) -> dict:
        t = index * dt
        observation = model.observe(params, state)
        tau = torque_at(state, t, index)
        health = model.diagnostics(params, state, status)  # the status a step found
        return dict(
            t=t,
            theta=observation.theta,
            theta_rate=observation.theta_rate,
            pose=observation.pose,
            pose_rate=observation.pose_rate,
            tau=tau,
            platform_wrench=model.platform_wrench(params, observation, tau),
            energy=model.energy(params, state),
            work=work,
            type_i_margin=health.type_i_margin,
            type_ii_margin=health.type_ii_margin,
            working_modes=health.working_modes,
            assembly_sign=health.assembly_sign,
            closure=health.closure,
            status=health.status,
        )

    state0 = model.initial_state(params, initial_pose, initial_pose_rate)
    dtype = state0.position.dtype
    dt = jnp.asarray(dt, dtype)
    status0 = model.status(params, state0)
    # Zero work derived from a batched value: under vmap the carry then starts batched
    # and `lax.scan` batches its body once (from an unbatched zero it batches it twice).
    work0 = 0 * status0.astype(dtype)
    carry0 = ((state0, work0), status0)
    starts = jnp.arange(num_steps // save_every) * save_every
    ((final, _), _), saved = jax.lax.scan(block, carry0, starts)
    prepend = lambda a, b: jnp.concatenate([a[None], b])  # noqa: E731
    states, works, statuses = jax.tree_util.tree_map(
        prepend, (state0, work0, status0), (saved[0][0], saved[0][1], saved[1])
    )
    indices = jnp.concatenate([jnp.zeros(1, starts.dtype), starts + save_every])
    samples = jax.vmap(record)(states, works, statuses, indices)
    return Trajectory(**samples, final_state=final)


COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""XLA options of the rollout programs (`simulate`, `simulate_batch`, `sweep`'s).

On the CPU, XLA's older loop emitters instead of its MLIR fusion emitters: they compile
the batched task and constrained rollouts in less time and run them faster
(`docs/ARCHITECTURE.md`, Speed). An `xla_cpu_` option, which XLA's GPU compiler does not
read. A function that calls `rollout` inside its own `jax.jit` can pass
`compiler_options=COMPILER_OPTIONS`."""


simulate = jax.jit(
    rollout,
    static_argnames=("num_steps", "save_every", "integrator", "control", "checkpoint"),
    compiler_options=COMPILER_OPTIONS,
)
simulate.__doc__ = "Jitted `rollout`: " + (rollout.__doc__ or "")


DEFAULT_CHUNK = 128
"""Robots per vmapped chunk of `simulate_batch`.

A chunk's working set must stay in cache: in chunks of about 128 the batched task model
ran up to twice as fast as in one vmap of 1024 robots
(`python benchmarks/throughput.py --sections extras`)."""


def batch_mesh(devices=None) -> Mesh:
    """A 1-D mesh (axis `"batch"`) for `simulate_batch` over `devices` (default: all)."""
    return Mesh(np.asarray(jax.devices() if devices is None else devices), ("batch",))


def rollout_batch(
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
    save_every=1,
    integrator="rk4",
    control="continuous",
    chunk_size=DEFAULT_CHUNK,
) -> Trajectory:
    """`rollout` over a leading batch axis B, in chunks of `chunk_size` robots.

    `params`, `gains`, `reference`, `initial_pose` (B, 3), `initial_pose_rate` (B, 3)
    and `actuation` all carry the batch axis (broadcast them first); `model`,
    `controller` and `dt` are shared. The chunks, each one `vmap`, run one after
    another (`lax.map`); one `vmap` where `chunk_size` is None or the batch is no
    larger. The other arguments are those of `rollout`.

    Returns:
      The `Trajectory` of every robot, each leaf with a leading axis B.
    """
    run = functools.partial(
        rollout,
        model,
        controller,
        num_steps=num_steps,
        save_every=save_every,
        integrator=integrator,
        control=control,
    )
    batched = (params, gains, reference, initial_pose, initial_pose_rate, actuation)
    one = lambda leaves: run(*leaves, dt)  # noqa: E731
    if chunk_size is None or initial_pose.shape[0] <= chunk_size:
        return jax.vmap(one)(batched)
    return jax.lax.map(one, batched, batch_size=chunk_size)


@functools.partial(
    jax.jit,
    static_argnames=("num_steps", "save_every", "integrator", "control", "chunk_size", "mesh"),
    compiler_options=COMPILER_OPTIONS,
)
def simulate_batch(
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
    save_every=1,
    integrator="rk4",
    control="continuous",
    chunk_size=DEFAULT_CHUNK,
    mesh=None,
) -> Trajectory:
    """Jitted `rollout_batch`, the batch split over the devices of `mesh` where one is given.

    With a 1-D `mesh` (see `batch_mesh`), the batch is padded to a multiple of its
    device count by repeating the first robot, and each device runs its share in
    chunks of `chunk_size`. The other arguments are those of `rollout_batch`.

    Returns:
      The `Trajectory` of every robot, each leaf with a leading axis B.

    Raises:
      ValueError: for a mesh of more than one axis.
    """
    local = functools.partial(
        rollout_batch,
        num_steps=num_steps,
        save_every=save_every,
        integrator=integrator,
        control=control,
        chunk_size=chunk_size,
    )
    batched = (params, gains, reference, initial_pose, initial_pose_rate, actuation)
    dt = jnp.asarray(dt, initial_pose.dtype)
    if mesh is None:
        return local(model, controller, *batched, dt)
    if len(mesh.axis_names) != 1:
        raise ValueError(f"mesh must have one axis, got axes {mesh.axis_names}; use batch_mesh()")
    size, count = initial_pose.shape[0], mesh.devices.size
    padding = -size % count
    if padding:
        batched = jax.tree_util.tree_map(
            lambda x: jnp.concatenate([x, jnp.repeat(x[:1], padding, 0)]), batched
        )
    spec = PartitionSpec(mesh.axis_names[0])
    sharded = jax.shard_map(
        lambda m, c, b, step: local(m, c, *b, step),
        mesh=mesh,
        in_specs=(PartitionSpec(), PartitionSpec(), spec, PartitionSpec()),
        out_specs=spec,
        check_vma=False,  # robots are independent; the scan carries start unvarying
    )
    out = sharded(model, controller, batched, dt)
    return jax.tree_util.tree_map(lambda x: x[:size], out) if padding else out
