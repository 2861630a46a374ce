"""Tuning layer: `tune`, its options and its result (see `rrr3jax.tuning`)."""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from rrr3jax.controllers.base import Gains
from rrr3jax.simulation import Simulation, Trajectory
from rrr3jax.tuning.losses import Loss
from rrr3jax.tuning.objective import (
    GAIN_NAMES,
    Parametrization,
    batch_rollout,
    forward_gradient,
    objective,
    scenario_terms,
)
from rrr3jax.tuning.scenarios import Scenarios, make_scenarios

OPTIMIZERS = ("adam", "lbfgs", "scipy_lbfgs")
"""The optimizers `tune` knows by name (any optax `GradientTransformation` works too)."""
GRADIENTS = ("reverse", "forward")
"""How `tune` differentiates the loss: reverse mode, or one `jax.jvp` per variable."""


@dataclasses.dataclass(frozen=True)
class TuneOptions:
    """How `tune` tunes: what it varies, the optimizer, and when it stops.

    Attributes:
      optimizer: "lbfgs" (optax, zoom line search), "adam", "scipy_lbfgs" (SciPy's
        L-BFGS-B on the host; one compiled loss-and-gradient function, called once per
        evaluation), or an optax `GradientTransformation` (reuse one object to reuse
        the compiled step).
      iterations: optimizer iterations at most (a positive int).
      learning_rate: Adam's step size (> 0; L-BFGS's line search sets its own step).
      gains: which gains to tune, a subset of ("kp", "kd").
      controller_fields: array fields of the controller to tune (unconstrained).
      tie_joints: one value of each gain for the three joints (started at their mean).
      positivity: "log" or "softplus" parametrization of the gains.
      checkpoint: differentiate the rollout with `jax.checkpoint` (less memory), as
        `Simulation.checkpoint` does.
      gradient: "reverse" (`jax.grad`) or "forward" (one `jax.jvp` per tuned scalar;
        cheaper for a few variables, see `forward_gradient`).
      gradient_tolerance: stop when the gradient norm in `z` falls below it
        ("scipy_lbfgs": its largest component, SciPy's `gtol`); >= 0.
      loss_tolerance: L-BFGS stops when the loss changes by less than this
        (relative) over an iteration ("scipy_lbfgs": SciPy's `ftol`); >= 0.

    Raises:
      ValueError: one line, starting "tune:", for an unknown optimizer, gradient,
        gain or positivity, nothing to tune, or a count, step or tolerance out of range.
    """

    optimizer: str | optax.GradientTransformation = "lbfgs"
    iterations: int = 50
    learning_rate: float = 0.05
    gains: tuple[str, ...] = GAIN_NAMES
    controller_fields: tuple[str, ...] = ()
    tie_joints: bool = False
    positivity: str = "log"
    checkpoint: bool = False
    gradient: str = "reverse"
    gradient_tolerance: float = 1e-9
    loss_tolerance: float = 1e-10

    def __post_init__(self):
        object.__setattr__(self, "gains", tuple(self.gains))
        object.__setattr__(self, "controller_fields", tuple(self.controller_fields))
        _ = self.parametrization  # raises for unknown gains or positivity, nothing to tune
        optimizer = self.optimizer
        if isinstance(optimizer, str):
            if optimizer not in OPTIMIZERS:
                raise ValueError(
                    f"tune: unknown optimizer {optimizer!r}; choose one of {OPTIMIZERS} or "
                    "pass an optax.GradientTransformation"
                )
        elif not isinstance(optimizer, optax.GradientTransformation):
            raise ValueError(
                f"tune: the optimizer must be a name of {OPTIMIZERS} or an "
                f"optax.GradientTransformation, got {type(optimizer).__name__}"
            )
        if self.gradient not in GRADIENTS:
            raise ValueError(f"tune: unknown gradient {self.gradient!r}; choose one of {GRADIENTS}")
        iterations = self.iterations
        if not isinstance(iterations, numbers.Integral) or isinstance(iterations, bool):
            raise ValueError(f"tune: iterations must be an int, got {iterations!r}")
        if iterations < 1:
            raise ValueError(f"tune: iterations={iterations}; give at least 1")
        if not (math.isfinite(self.learning_rate) and self.learning_rate > 0):
            raise ValueError(
                f"tune: learning_rate={self.learning_rate!r}; give a positive step size"
            )
        for name in ("gradient_tolerance", "loss_tolerance"):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"tune: {name}={value!r}; give a tolerance >= 0 (0: never)")

    @property
    def parametrization(self) -> Parametrization:
        """The `Parametrization` of the tuned gains and controller fields."""
        return Parametrization(self.gains, self.controller_fields, self.tie_joints, self.positivity)


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """What `tune` found.

    Attributes:
      simulation: the simulation with the tuned gains and controller (run it with
        `rrr3jax.simulation.simulate`, score it with `evaluate`).
      gains: the tuned `Gains`. controller: the controller with tuned fields.
      loss: the loss of the tuned gains. initial_loss: that of the simulation's gains.
      history: one dict per iteration: `iteration`, `loss`, `grad_norm` (of the
        loss in the optimizer's variables), `kp`, `kd` (lists), `evaluations` (so far).
      evaluations: loss-and-gradient evaluations of this call (each simulates every
        scenario once forward and once backward). simulations: `evaluations * scenarios`.
      converged: whether a stopping tolerance was met. message: why it stopped.
      compile_seconds, run_seconds: wall time of the first call, and of the rest.
    """

    simulation: Simulation
    gains: Gains
    controller: Any
    loss: float
    initial_loss: float
    history: list
    evaluations: int
    simulations: int
    converged: bool
    message: str
    compile_seconds: float
    run_seconds: float


def format_iteration(record: dict) -> str:
    """One line of text of a `TuneResult.history` record: iteration, loss, gains,
    gradient norm and evaluations (e.g. `callback=lambda r: print(format_iteration(r))`)."""

    def fmt(values):
        return "[" + ", ".join(f"{v:.5g}" for v in values) + "]"

    gains = " ".join(f"{name} {fmt(record[name])}" for name in GAIN_NAMES if name in record)
    return (
        f"iter {record['iteration']:4d}  loss {record['loss']:.6e}  {gains}  "
        f"|grad| {record['grad_norm']:.3e}  evals {record['evaluations']}"
    )


# One compiled step per simulation structure, shared by every `tune` call: the
# transformations are built once (Adam's learning rate is a leaf of its state).
_ADAM = optax.inject_hyperparams(optax.adam)(learning_rate=0.05)
_LBFGS = optax.lbfgs()


def _objective_fn(sim, loss, parametrization, gradient) -> Callable:
    """`objective` as `f(z, data)` (`data`: the scenarios), differentiated in the mode
    `gradient` names."""
    f = lambda z, data: objective(z, sim, loss, data, parametrization)  # noqa: E731
    return forward_gradient(f) if gradient == "forward" else f


@functools.partial(jax.jit, static_argnames=("transform", "parametrization", "gradient"))
def _step(z, state, sim, scenarios, loss, transform, parametrization, gradient):
    """One iteration from `z`: the new variables and state, the loss and its gradient
    at `z` (L-BFGS reuses those its line search computed last time), and how many
    times the loss and its gradient were evaluated (int32 ())."""
    f = _objective_fn(sim, loss, parametrization, gradient)
    if transform is _LBFGS:
        stored = optax.tree.get(state, "value")  # not finite: evaluated here
        value, grad = optax.value_and_grad_from_state(f)(z, scenarios, state=state)
        updates, state = transform.update(
            grad, state, z, value=value, grad=grad, value_fn=f, data=scenarios
        )
        searched = optax.tree.get(state, "num_linesearch_steps")  # one evaluation each
        evaluations = jnp.int32(searched) + jnp.where(jnp.isfinite(stored), 0, 1)
    else:
        value, grad = jax.value_and_grad(f)(z, scenarios)
        updates, state = transform.update(grad, state, z)
        evaluations = jnp.int32(1)
    return optax.apply_updates(z, updates), state, value, grad, evaluations


@functools.partial(jax.jit, static_argnames=("parametrization", "gradient"))
def _value_and_grad(z, sim, scenarios, loss, parametrization, gradient):
    """The loss and its gradient at `z` (the function SciPy's L-BFGS-B calls)."""
    return jax.value_and_grad(_objective_fn(sim, loss, parametrization, gradient))(z, scenarios)


class _Progress:
    """The history of one `tune` call: records, the best point, its own evaluation count."""

    def __init__(self, sim: Simulation, parametrization: Parametrization, callback):
        self.sim, self.parametrization, self.callback = sim, parametrization, callback
        self.history: list[dict] = []
        self.best: tuple[float, Any] | None = None
        self.evaluations = 0

    def note(self, z, value: float, grad_norm: float) -> None:
        """Records the point `z`, hands the record to the callback, keeps the best."""
        gains, _ = self.parametrization.apply(z, self.sim.gains, self.sim.controller)
        record = dict(
            iteration=len(self.history),
            loss=value,
            grad_norm=grad_norm,
            evaluations=self.evaluations,
            **{n: np.asarray(getattr(gains, n)).tolist() for n in GAIN_NAMES},
        )
        self.history.append(record)
        if self.callback is not None:
            self.callback(record)
        self.consider(z, value)

    def consider(self, z, value: float) -> None:
        """Keeps `z` as the best point if its finite loss `value` is the lowest yet."""
        if math.isfinite(value) and (self.best is None or value < self.best[0]):
            self.best = (value, z)

    def result(self, scenarios, converged, message, compile_seconds, run_seconds) -> TuneResult:
        """The `TuneResult` of the best point found."""
        if self.best is None:
            raise ValueError("tune: every evaluated loss was non-finite; start from other gains")
        gains, controller = self.parametrization.apply(
            self.best[1], self.sim.gains, self.sim.controller
        )
        return TuneResult(
            simulation=self.sim.replace(gains=gains, controller=controller),
            gains=gains,
            controller=controller,
            loss=self.best[0],
            initial_loss=self.history[0]["loss"],
            history=self.history,
            evaluations=self.evaluations,
            simulations=self.evaluations * int(scenarios.weight.shape[0]),
            converged=converged,
            message=message,
            compile_seconds=compile_seconds,
            run_seconds=run_seconds,
        )


def tune(
    sim: Simulation,
    loss: Loss,
    scenarios: Scenarios | None = None,
    options: TuneOptions = TuneOptions(),
    *,
    callback: Callable[[dict], Any] | None = None,
) -> TuneResult:
    """Minimizes `loss` over the gains (and controller fields) of `sim`.

    Calls with simulations of the same structure and shapes (values may differ)
    reuse one compiled step.

    Args:
      sim: the simulation (its gains are the starting point; they must be positive).
      loss: the `Loss` to minimize.
      scenarios: the batch to average over (default: the simulation's own scenario).
      options: the `TuneOptions`.
      callback: called on the host after each iteration with its record, the dict
        appended to `TuneResult.history` (iteration 0 is the starting point; see
        `format_iteration` for a line of text); None for none. `tune` itself prints
        nothing.

    Raises:
      ValueError: for a controller field `sim`'s controller does not have, initial
        gains that are not positive, or no finite loss at any evaluated point.
    """
    parametrization = options.parametrization
    parametrization.validate(sim.gains, sim.controller)
    scenarios = scenarios if scenarios is not None else make_scenarios(sim)
    progress = _Progress(sim, parametrization, callback)
    tuned = sim.replace(checkpoint=True) if options.checkpoint else sim
    z = parametrization.initial(sim.gains, sim.controller)
    if options.optimizer == "scipy_lbfgs":
        return _tune_on_host(tuned, loss, scenarios, z, options, progress)
    transform = {"lbfgs": _LBFGS, "adam": _ADAM}.get(options.optimizer, options.optimizer)
    lbfgs = transform is _LBFGS
    # strong types throughout, as `update` returns them, so `_step` compiles once
    state = jax.tree.map(lambda leaf: jnp.array(leaf, dtype=leaf.dtype), transform.init(z))
    if transform is _ADAM:
        state.hyperparams["learning_rate"] = jnp.asarray(
            options.learning_rate, sim.initial.pose.dtype
        )
    history = progress.history
    converged, message = False, f"reached {options.iterations} iterations"
    compile_seconds = run_seconds = 0.0

    def note(z, value, grad) -> float:
        grad_norm = float(optax.tree.norm(grad))
        progress.note(z, float(value), grad_norm)
        return grad_norm

    for iteration in range(options.iterations):
        start = time.perf_counter()
        new, state, value, grad, evaluations = jax.block_until_ready(
            _step(z, state, tuned, scenarios, loss, transform, parametrization, options.gradient)
        )
        elapsed = time.perf_counter() - start
        compile_seconds, run_seconds = (
            (elapsed, run_seconds) if iteration == 0 else (compile_seconds, run_seconds + elapsed)
        )
        progress.evaluations += int(evaluations)
        grad_norm = note(z, value, grad)
        if grad_norm < options.gradient_tolerance:
            converged = True
            message = f"gradient norm {grad_norm:.3g} < {options.gradient_tolerance:g}"
            break
        if lbfgs and len(history) > 1:
            previous, current = history[-2]["loss"], history[-1]["loss"]
            if abs(previous - current) <= options.loss_tolerance * abs(previous):
                converged = True
                message = f"relative loss change below {options.loss_tolerance:g}"
                break
        z = new
    else:
        if lbfgs:  # the last accepted point was evaluated by the line search
            note(z, optax.tree.get(state, "value"), optax.tree.get(state, "grad"))
    return progress.result(scenarios, converged, message, compile_seconds, run_seconds)


def _tune_on_host(sim, loss, scenarios, z, options: TuneOptions, progress) -> TuneResult:
    """`tune` with SciPy's L-BFGS-B driving `_value_and_grad` (compiled once)."""
    import scipy.optimize

    flat, unravel = ravel_pytree(z)
    parametrization = progress.parametrization
    seconds: list[float] = []
    evaluated: dict[bytes, tuple[float, np.ndarray]] = {}

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        start = time.perf_counter()
        point = unravel(jnp.asarray(x, flat.dtype))
        value, grad = jax.block_until_ready(
            _value_and_grad(point, sim, scenarios, loss, parametrization, options.gradient)
        )
        seconds.append(time.perf_counter() - start)
        progress.evaluations += 1
        value, grad = float(value), np.asarray(ravel_pytree(grad)[0], np.float64)
        if not (math.isfinite(value) and np.all(np.isfinite(grad))):
            value, grad = math.inf, np.zeros_like(grad)  # the line search backs off
        evaluated[x.tobytes()] = (value, grad)
        progress.consider(point, value)  # line-search points too
        return value, grad

    def note(x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        value, grad = evaluated.get(x.tobytes()) or fun(x)  # SciPy reports evaluated points
        progress.note(unravel(jnp.asarray(x, flat.dtype)), value, float(np.linalg.norm(grad)))

    x0 = np.asarray(flat, np.float64)
    fun(x0)
    note(x0)
    result = scipy.optimize.minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        callback=lambda intermediate_result: note(intermediate_result.x),
        options=dict(
            maxiter=options.iterations,
            gtol=options.gradient_tolerance,
            ftol=options.loss_tolerance,
        ),
    )
    return progress.result(
        scenarios, bool(result.success), str(result.message), seconds[0], float(sum(seconds[1:]))
    )


@jax.jit
def _evaluate(sim, scenarios, loss):
    trajectories = batch_rollout(sim, scenarios)
    return trajectories, scenario_terms(loss, trajectories, scenarios)


def evaluate(
    sim: Simulation, loss: Loss, scenarios: Scenarios | None = None
) -> tuple[Trajectory, dict]:
    """Simulates every scenario of `sim` and scores it.

    Compiles once per simulation structure: calls that differ only in values reuse it
    (`evaluate(result.simulation, loss)` after `evaluate(sim, loss)`, for one).

    Args:
      sim: the simulation, with the gains and controller to score (e.g. a
        `TuneResult.simulation`).
      loss: the `Loss` whose terms are computed.
      scenarios: the batch of B scenarios (default: the simulation's own, B = 1).

    Returns:
      The trajectories, every array with a leading axis B, and a dict of every loss
      term's (B,) values, unweighted.
    """
    scenarios = scenarios if scenarios is not None else make_scenarios(sim)
    return _evaluate(sim, scenarios, loss)
