"""Simulation layer: `Simulation`, one closed-loop experiment as a pytree.

Its structure (model and controller types, integrator, step count, sampling, control
mode, checkpointing) is static; its arrays (robot parameters, gains, reference,
initial state, actuation, `dt`, and any array a model or controller holds) are leaves,
so `jax.jit`, `jax.vmap` and `jax.grad` take a `Simulation` as they take any pytree.

Examples:
  >>> from rrr3jax import robots
  >>> from rrr3jax.simulation import Simulation
  >>> sim = Simulation.from_config(robots.load("canonical-1"))
  >>> type(sim.model).__name__, type(sim.controller).__name__, sim.num_steps, sim.integrator
  ('ConstrainedModel', 'NoTorque', 1000, 'rk4')
  >>> float(sim.replace(num_steps=500).duration)
  0.5
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax import integrators
from rrr3jax.controllers.base import Controller, Gains
from rrr3jax.controllers.references import Reference
from rrr3jax.dynamics.base import Model
from rrr3jax.robots.config import Config
from rrr3jax.robots.params import RobotParams, check_params, is_concrete
from rrr3jax.simulation import _config

CONTROL_MODES = ("continuous", "sampled")


_RULES = {  # field, its part, what the values must be, and a test of them
    ("gains", "kp"): ("finite numbers", np.isfinite),
    ("gains", "kd"): ("finite numbers", np.isfinite),
    ("actuation", "torque_limit"): ("> 0 (inf for none)", lambda v: v > 0),
    ("actuation", "noise_std"): ("finite numbers >= 0", lambda v: np.isfinite(v) & (v >= 0)),
}


_CHECKED = threading.local()  # `fields`: those `Simulation.replace` is changing, else None


def _check_values(sim: Simulation) -> None:
    """Raises `ValueError` for a concrete leaf of `sim` out of its range (see `Simulation`)."""
    changed = getattr(_CHECKED, "fields", None)
    fields = set(changed) if changed is not None else {"params", "dt", "gains", "actuation"}
    if "params" in fields:
        check_params(sim.params, rules=False)  # a derivative by differences may cross a bound
    if "dt" in fields and is_concrete(sim.dt):
        dt = np.asarray(sim.dt)  # NumPy: under a trace, a jnp comparison would be traced
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt = {dt}: give a positive time step [s]")
    for (field, part), (rule, ok) in _RULES.items():
        if field not in fields:
            continue
        value = getattr(getattr(sim, field), part, None)
        if is_concrete(value) and not np.all(ok(np.asarray(value))):
            raise ValueError(f"{field}.{part} = {np.asarray(value).tolist()}: give {rule}")


class Actuation(NamedTuple):
    """Actuator and sensor models, leaves so they can be swept.

    Attributes:
      torque_limit: (3,) saturation `|tau_i| <= limit_i` [N m]; `inf` for none.
      noise_std: (3,) standard deviation of the noise added to every measured
        coordinate of joint i and pose coordinate i (angles [rad], rates [rad/s]
        or [m], [m/s]); 0 for none. Needs `control="sampled"`.
      key: a `jax.random` key's data (`jax.random.key_data`) for the noise, folded
        with the step index.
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


class InitialState(NamedTuple):
    """The platform's state at t = 0, from which every model builds its own.

    Attributes:
      pose: (3,) platform pose `(x [m], y [m], phi [rad])`.
      pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.
    """

    pose: Array
    pose_rate: Array


def _static(default=dataclasses.MISSING):
    return dataclasses.field(default=default, metadata=dict(static=True))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Simulation:
    """One closed-loop simulation of one robot: what `rollout` runs.

    Attributes:
      model: the dynamics (`TaskModel`, `ConstrainedModel`, `PaperModel`).
      controller: a `Controller` (`PD`, `PDGravity`, `ComputedTorque`, ...).
      params: the robot, `RobotParams` (names `geometry.*`, `inertia.*`, `gravity`).
      gains: the controller's `Gains` (names `gains.kp`, `gains.kd`).
      reference: what the controller tracks (names `reference.*`).
      initial: the platform's `InitialState` (names `initial.pose`, `initial.pose_rate`).
      actuation: torque saturation and sensor noise (names `actuation.*`).
      dt: () integrator step [s].
      num_steps: steps to take, a positive multiple of `save_every` (static).
      save_every: steps per saved sample (static).
      integrator: a name of `rrr3jax.integrators.NAMES` (static).
      control: "continuous" (the controller inside every integrator stage) or
        "sampled" (once per step and held, a zero-order hold as on a real
        controller, with the sensor noise of `actuation`) (static).
      checkpoint: make reverse-mode differentiation store a step's state, not its
        intermediates, and recompute the step from it (`jax.checkpoint` on each
        step). Without it, a model whose stages loop (`stage_loop`) still stores only each
        integrator stage's input (see `integrators.chained_stages`; the constrained
        model's `settle` stores its settled state). With several saved samples it
        also keeps only one state per saved sample and recomputes the `save_every`
        steps between them: memory then grows with the saved samples plus
        `save_every`, not the steps, for one more forward pass (static).
      stage_loop: a multi-stage integrator evaluates the rate in a loop over one
        compiled copy of it (True) or inlines its stages (False); the results agree to
        rounding. None: the choice of `rrr3jax.simulation._xla.stage_loop` for the
        model (static).

    Raises:
      ValueError: for an unknown integrator or control mode, a `num_steps` that is
        not a positive multiple of `save_every`, a `stage_loop` not a bool or None, or
        a concrete (untraced) value out of its range: a robot parameter or a gain that
        is not finite, a `dt` that is not a positive number, a torque limit not > 0
        (`inf` for none), a negative or non-finite noise level. (Bounds that a
        derivative by finite differences may cross, a gain or a mass below zero, are
        the config's, `rrr3jax.robots.params.make_params`' and the sweeps'.)
    """

    model: Model
    controller: Controller
    params: RobotParams
    gains: Gains
    reference: Reference
    initial: InitialState
    actuation: Actuation
    dt: Array
    num_steps: int = _static()
    save_every: int = _static(1)
    integrator: str = _static("rk4")
    control: str = _static("continuous")
    checkpoint: bool = _static(False)
    stage_loop: bool | None = _static(None)

    def __post_init__(self):
        if self.control not in CONTROL_MODES:
            raise ValueError(
                f"unknown control mode {self.control!r}: choose one of {CONTROL_MODES}"
            )
        if self.integrator not in integrators.NAMES:
            raise ValueError(
                f"unknown integrator {self.integrator!r}: choose one of {integrators.NAMES}"
            )
        if self.stage_loop not in (None, True, False):
            raise ValueError(f"stage_loop={self.stage_loop!r}: give True, False or None")
        _check_values(self)
        steps, every = self.num_steps, self.save_every
        if not (isinstance(steps, int) and isinstance(every, int)) or (
            steps < 1 or every < 1 or steps % every
        ):
            raise ValueError(
                f"num_steps={steps!r} must be a positive multiple of save_every={every!r} "
                "(both Python ints)"
            )

    @property
    def num_saved(self) -> int:
        """Saved samples of a rollout, the initial state included."""
        return self.num_steps // self.save_every + 1

    @property
    def duration(self) -> Any:
        """Simulated time `num_steps * dt` [s]."""
        return self.num_steps * self.dt

    def replace(self, **changes) -> Simulation:
        """A copy with some fields changed (`dataclasses.replace`); the values of the
        changed fields are checked as a new `Simulation`'s are, the others were."""
        _CHECKED.fields = tuple(changes)
        try:
            return dataclasses.replace(self, **changes)
        finally:
            _CHECKED.fields = None

    @classmethod
    def from_config(cls, config: Config, dtype=None) -> Simulation:
        """The simulation a `Config` describes, every array in `dtype` (default: JAX's
        default float).

        The control mode is "sampled" where the config asks for sensor noise, else
        "continuous"; without a target the controller holds the initial configuration.

        Raises:
          ValueError: where an open-loop controller's torque file cannot be read.
        """
        dtype = dtype or jnp.result_type(float)
        params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), config.params)
        model = _config.build_model(config, dtype)
        actuation = Actuation(*_config.build_actuation(config, dtype))
        sim = config.simulation
        return cls(
            model=model,
            controller=_config.build_controller(config, model, dtype),
            params=params,
            gains=_config.build_gains(config, dtype),
            reference=_config.build_reference(config, model, params, dtype),
            initial=InitialState(
                jnp.asarray(config.initial_pose, dtype), jnp.asarray(config.initial_velocity, dtype)
            ),
            actuation=actuation,
            dt=jnp.asarray(sim.dt, dtype),
            num_steps=sim.num_steps,
            save_every=sim.save_every,
            integrator=sim.integrator,
            control="sampled" if bool(jnp.any(actuation.noise_std > 0)) else "continuous",
        )
