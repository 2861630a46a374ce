"""Gradient tuning of controller gains (and other controller leaves) through the simulation.

`tune(problem, loss)` minimizes the `rrr3jax.objective.objective` of a
`rrr3jax.losses.Loss` over the gains, per joint `Kp` and `Kd` (or one of each
shared by the joints), and any array field of the controller named in
`controller_fields` (e.g. the samples of an `OpenLoop` torque), differentiating
through the `lax.scan` of `rrr3jax.simulate.rollout`. Optimizers: Adam
(`optax.adam`), L-BFGS (`optax.lbfgs` with its zoom line search, the value and
gradient reused through `optax.value_and_grad_from_state`), any optax
`GradientTransformation`, or SciPy's L-BFGS-B on the host (`"scipy_lbfgs"`: one
compiled loss-and-gradient function, called by SciPy's line search, so the
simulation is compiled once rather than once per evaluation the optax L-BFGS
step holds). Gains stay positive through the `Parametrization`, `k = exp(z)` or
`k = softplus(z)`; the optimizer works on `z`. Controller fields are unconstrained.

The loss is averaged over a batch of `rrr3jax.scenarios.Scenarios` (references,
robot parameters and initial states, e.g. several set points times several
platform masses for a robust design), simulated as one `jax.vmap` of `rollout`.
With `checkpoint=True` the rollout is differentiated with `jax.checkpoint`
(memory grows with the saved samples, not the steps). With `gradient="forward"`
the gradient is made of one forward-mode derivative (`jax.jvp`) per tuned
variable instead of reverse mode (`rrr3jax.objective.forward_gradient`): for a
few variables (e.g. `tie_joints`, two) through a long scan it compiles and runs
faster and needs no memory for the backward pass.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from rrr3jax.controllers.base import Gains
from rrr3jax.losses import Loss
from rrr3jax.objective import (
    GAIN_NAMES,
    Parametrization,
    ProblemParts,
    batch_rollout,
    forward_gradient,
    objective,
    scenario_terms,
)
from rrr3jax.problem import Problem
from rrr3jax.scenarios import Scenarios, make_scenarios
from rrr3jax.simulate import Trajectory

OPTIMIZERS = ("adam", "lbfgs", "scipy_lbfgs")
"""The optimizers `tune` knows by name (any optax `GradientTransformation` works too)."""
GRADIENTS = ("reverse", "forward")
"""How `tune` differentiates the loss: reverse mode, or one `jax.jvp` per variable."""


def _check(problem: Problem, parametrization: Parametrization, optimizer, gradient) -> None:
    parametrization.validate(problem.gains, problem.controller)
    if gradient not in GRADIENTS:
        raise ValueError(f"tune: unknown gradient {gradient!r}; choose one of {GRADIENTS}")
    if isinstance(optimizer, str) and optimizer not in OPTIMIZERS:
        raise ValueError(
            f"tune: unknown optimizer {optimizer!r}; choose one of {OPTIMIZERS} or pass an "
            "optax.GradientTransformation"
        )


@dataclasses.dataclass(frozen=True)
class TuneResult:
    """What `tune` found.

    Attributes:
      gains: the tuned `Gains`. controller: the controller with tuned fields.
      loss: the loss of the tuned gains. initial_loss: that of the problem's gains.
      history: one dict per iteration: `iteration`, `loss`, `grad_norm` (of the
        loss in the optimizer's variables), `kp`, `kd` (lists), `evaluations`.
      evaluations: loss-and-gradient evaluations (each simulates every scenario once
        forward and once backward). simulations: `evaluations * scenarios`.
      converged: whether a stopping tolerance was met. message: why it stopped.
      compile_seconds, run_seconds: wall time of the first call, and of the rest.
    """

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


def _report(record: dict, callback, log) -> None:
    """Hands one iteration's record to the caller's `callback` and `log`, if given."""
    if callback is not None:
        callback(record["iteration"], record["loss"])
    if log is not None:
        log(_line(record))


def _line(record: dict) -> str:
    def fmt(values):
        return "[" + ", ".join(f"{v:.5g}" for v in values) + "]"

    gains = " ".join(f"{name} {fmt(record[name])}" for name in GAIN_NAMES if name in record)
    return (
        f"iter {record['iteration']:4d}  loss {record['loss']:.6e}  {gains}  "
        f"|grad| {record['grad_norm']:.3e}  evals {record['evaluations']}"
    )


# One compiled step per problem structure, shared by every `tune` call: the
# transformations are built once (Adam's learning rate is a leaf of its state).
_ADAM = optax.inject_hyperparams(optax.adam)(learning_rate=0.05)
_LBFGS = optax.lbfgs()
# Evaluations of the loss, counted on the host by `jax.debug.callback` from inside the
# compiled step (the line search evaluates it a varying number of times). It is a
# module-level total, never reset, that each `tune` call reads as a difference: a
# counter of each call's own would be a different callable per call, baked into the
# compiled step, and so would compile the step again for every call.
_EVALUATIONS = [0]


def _count(_) -> None:
    _EVALUATIONS[0] += 1


def _objective_fn(parts, loss, parametrization, checkpoint, gradient) -> Callable:
    """`objective` as `f(z, data)`, differentiated in the mode `gradient` names."""
    f = lambda z, data: objective(z, parts, loss, data, parametrization, checkpoint)  # noqa: E731
    return forward_gradient(f) if gradient == "forward" else f


def _counted(z, data, parts, loss, parametrization, checkpoint, gradient="reverse"):
    """`objective`, counting its evaluations on the host."""
    value = _objective_fn(parts, loss, parametrization, checkpoint, gradient)(z, data)
    jax.debug.callback(_count, value)
    return value


@functools.partial(
    jax.jit, static_argnames=("transform", "parametrization", "checkpoint", "gradient")
)
def _step(z, state, data, parts, loss, transform, parametrization, checkpoint, gradient):
    """One iteration from `z`: the new variables and state, and the loss and its
    gradient at `z` (L-BFGS reuses those its line search computed last time)."""

    def f(z, data):
        return _counted(z, data, parts, loss, parametrization, checkpoint, gradient)

    if transform is _LBFGS:
        value, grad = optax.value_and_grad_from_state(f)(z, data, state=state)
        updates, state = transform.update(
            grad, state, z, value=value, grad=grad, value_fn=f, data=data
        )
    else:
        value, grad = jax.value_and_grad(f)(z, data)
        updates, state = transform.update(grad, state, z)
    return optax.apply_updates(z, updates), state, value, grad


@functools.partial(jax.jit, static_argnames=("parametrization", "checkpoint", "gradient"))
def _value_and_grad(z, data, parts, loss, parametrization, checkpoint, gradient):
    """The loss and its gradient at `z` (the function SciPy's L-BFGS-B calls)."""
    f = _objective_fn(parts, loss, parametrization, checkpoint, gradient)
    return jax.value_and_grad(f)(z, data)


def tune(
    problem: Problem,
    loss: Loss,
    *,
    scenarios: Scenarios | None = None,
    optimizer: str | optax.GradientTransformation = "lbfgs",
    iterations: int = 50,
    learning_rate: float = 0.05,
    gains: Sequence[str] = GAIN_NAMES,
    controller_fields: Sequence[str] = (),
    tie_joints: bool = False,
    positivity: str = "log",
    checkpoint: bool = False,
    gradient: str = "reverse",
    gradient_tolerance: float = 1e-9,
    loss_tolerance: float = 1e-10,
    callback: Callable[[int, float], Any] | None = None,
    log: Callable[[str], Any] | None = None,
) -> TuneResult:
    """Minimizes `loss` over the gains (and `controller_fields`) of `problem`.

    Calls with problems of the same structure and shapes (values may differ)
    reuse one compiled step.

    Args:
      problem: the simulation (its gains are the starting point; they must be positive).
      loss: the `Loss` to minimize.
      scenarios: the batch to average over (default: the problem's own scenario).
      optimizer: "lbfgs" (optax, zoom line search), "adam", "scipy_lbfgs" (SciPy's
        L-BFGS-B on the host; one compiled loss-and-gradient function, called once per
        evaluation), or an optax transformation (hashable; reuse one object to reuse
        the compiled step).
      iterations: optimizer iterations at most.
      learning_rate: Adam's (L-BFGS's line search sets its own step).
      gains: which gains to tune, of ("kp", "kd").
      controller_fields: array fields of the controller to tune (unconstrained).
      tie_joints: one value of each gain for the three joints (started at their mean).
      positivity: "log" or "softplus" parametrization of the gains.
      checkpoint: differentiate the rollout with `jax.checkpoint` (less memory).
      gradient: "reverse" (`jax.grad`) or "forward" (one `jax.jvp` per tuned scalar;
        cheaper for a few variables, see `forward_gradient`).
      gradient_tolerance: stop when the gradient norm in `z` falls below it
        ("scipy_lbfgs": its largest component, SciPy's `gtol`).
      loss_tolerance: L-BFGS stops when the loss changes by less than this
        (relative) over an iteration ("scipy_lbfgs": SciPy's `ftol`).
      callback: called on the host after each iteration's loss is known, as
        `callback(iteration, loss)` (iteration 0 is the starting point; `history`
        has the rest of each record); None for none. `tune` itself prints nothing.
      log: called with one line of text per iteration (iteration, loss, gains,
        gradient norm, evaluations), e.g. `print`; None for none.

    Raises:
      ValueError: for an unknown gain, field, optimizer, gradient or parametrization,
        or initial gains that are not positive.
    """
    parametrization = Parametrization(
        tuple(gains), tuple(controller_fields), tie_joints, positivity
    )
    _check(problem, parametrization, optimizer, gradient)
    scenarios = scenarios if scenarios is not None else make_scenarios(problem)
    parts = ProblemParts.of(problem)
    z = parametrization.initial(problem.gains, problem.controller)
    if optimizer == "scipy_lbfgs":
        return _tune_on_host(
            problem, parts, loss, scenarios, z, parametrization, checkpoint, gradient,
            iterations, gradient_tolerance, loss_tolerance, callback, log,
        )  # fmt: skip
    transform = {"lbfgs": _LBFGS, "adam": _ADAM}.get(optimizer, optimizer)
    lbfgs = transform is _LBFGS
    # strong types throughout, as `update` returns them, so `_step` compiles once
    state = jax.tree.map(lambda leaf: jnp.array(leaf, dtype=leaf.dtype), transform.init(z))
    if transform is _ADAM:
        state.hyperparams["learning_rate"] = jnp.asarray(learning_rate, problem.initial_pose.dtype)
    counted_before = _EVALUATIONS[0]

    def evaluations() -> int:
        return _EVALUATIONS[0] - counted_before

    history: list[dict] = []
    best: tuple[float, dict] | None = None
    converged, message = False, f"reached {iterations} iterations"
    compile_seconds = run_seconds = 0.0

    def note(z, value, grad) -> float:
        nonlocal best
        value, grad_norm = float(value), float(optax.tree.norm(grad))
        tuned, _ = parametrization.apply(z, problem.gains, problem.controller)
        record = dict(
            iteration=len(history),
            loss=value,
            grad_norm=grad_norm,
            evaluations=evaluations(),
            **{n: np.asarray(getattr(tuned, n)).tolist() for n in GAIN_NAMES},
        )
        history.append(record)
        _report(record, callback, log)
        if math.isfinite(value) and (best is None or value < best[0]):
            best = (value, z)
        return grad_norm

    for iteration in range(iterations):
        start = time.perf_counter()
        new, state, value, grad = jax.block_until_ready(
            _step(
                z,
                state,
                scenarios,
                parts,
                loss,
                transform,
                parametrization,
                checkpoint,
                gradient,
            )  # fmt: skip
        )
        elapsed = time.perf_counter() - start
        compile_seconds, run_seconds = (
            (elapsed, run_seconds) if iteration == 0 else (compile_seconds, run_seconds + elapsed)
        )
        grad_norm = note(z, value, grad)
        if grad_norm < gradient_tolerance:
            converged, message = True, f"gradient norm {grad_norm:.3g} < {gradient_tolerance:g}"
            break
        if lbfgs and len(history) > 1:
            previous, current = history[-2]["loss"], history[-1]["loss"]
            if abs(previous - current) <= loss_tolerance * abs(previous):
                converged, message = True, f"relative loss change below {loss_tolerance:g}"
                break
        z = new
    else:
        if lbfgs:  # the last accepted point was evaluated by the line search
            note(z, optax.tree.get(state, "value"), optax.tree.get(state, "grad"))
    return _result(
        problem, parametrization, scenarios, best, history, evaluations(), converged,
        message, compile_seconds, run_seconds,
    )  # fmt: skip


def _result(
    problem, parametrization, scenarios, best, history, evaluations, converged, message,
    compile_seconds, run_seconds,
) -> TuneResult:  # fmt: skip
    """The `TuneResult` of the best `(loss, z)` found (None: none was finite)."""
    if best is None:
        raise ValueError("tune: every evaluated loss was non-finite; start from other gains")
    tuned_gains, tuned_controller = parametrization.apply(
        best[1], problem.gains, problem.controller
    )
    return TuneResult(
        gains=tuned_gains,
        controller=tuned_controller,
        loss=best[0],
        initial_loss=history[0]["loss"],
        history=history,
        evaluations=evaluations,
        simulations=evaluations * int(scenarios.weight.shape[0]),
        converged=converged,
        message=message,
        compile_seconds=compile_seconds,
        run_seconds=run_seconds,
    )


def _tune_on_host(
    problem, parts, loss, scenarios, z, parametrization, checkpoint, gradient,
    iterations, gradient_tolerance, loss_tolerance, callback, log,
) -> TuneResult:  # fmt: skip
    """`tune` with SciPy's L-BFGS-B driving `_value_and_grad` (compiled once)."""
    import scipy.optimize

    flat, unravel = ravel_pytree(z)
    seconds: list[float] = []
    evaluated: dict[bytes, tuple[float, np.ndarray]] = {}
    history: list[dict] = []
    best: list = [math.inf, None]

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        start = time.perf_counter()
        value, grad = jax.block_until_ready(
            _value_and_grad(
                unravel(jnp.asarray(x, flat.dtype)), scenarios, parts, loss, parametrization,
                checkpoint, gradient,
            )
        )  # fmt: skip
        seconds.append(time.perf_counter() - start)
        value, grad = float(value), np.asarray(ravel_pytree(grad)[0], np.float64)
        if not (math.isfinite(value) and np.all(np.isfinite(grad))):
            value, grad = math.inf, np.zeros_like(grad)  # the line search backs off
        evaluated[x.tobytes()] = (value, grad)
        if value < best[0]:
            best[:] = [value, np.array(x)]
        return value, grad

    def note(x: np.ndarray) -> None:
        x = np.asarray(x, np.float64)
        value, grad = evaluated.get(x.tobytes()) or fun(x)  # SciPy reports evaluated points
        tuned, _ = parametrization.apply(unravel(jnp.asarray(x)), problem.gains, problem.controller)
        record = dict(
            iteration=len(history),
            loss=value,
            grad_norm=float(np.linalg.norm(grad)),
            evaluations=len(seconds),
            **{n: np.asarray(getattr(tuned, n)).tolist() for n in GAIN_NAMES},
        )
        history.append(record)
        _report(record, callback, log)

    x0 = np.asarray(flat, np.float64)
    fun(x0)
    note(x0)
    result = scipy.optimize.minimize(
        fun,
        x0,
        jac=True,
        method="L-BFGS-B",
        callback=lambda intermediate_result: note(intermediate_result.x),
        options=dict(maxiter=iterations, gtol=gradient_tolerance, ftol=loss_tolerance),
    )
    found = None if best[1] is None else (best[0], unravel(jnp.asarray(best[1], flat.dtype)))
    return _result(
        problem, parametrization, scenarios, found, history, len(seconds), bool(result.success),
        str(result.message), seconds[0], float(sum(seconds[1:])),
    )  # fmt: skip


@jax.jit
def _evaluate(parts, gains, controller, scenarios, loss):
    trajectories = batch_rollout(parts, scenarios, gains, controller)
    return trajectories, scenario_terms(loss, trajectories, scenarios)


def evaluate(
    problem: Problem,
    loss: Loss,
    gains: Gains | None = None,
    controller=None,
    scenarios: Scenarios | None = None,
) -> tuple[Trajectory, dict]:
    """Simulates every scenario with `gains` and `controller` and scores it.

    Compiles once per problem structure: calls that differ only in values reuse it.

    Args:
      problem: the simulation.
      loss: the `Loss` whose terms are computed.
      gains: the `Gains` (kp, kd: (3,) each); default: the problem's.
      controller: the controller (e.g. a tuned `TuneResult.controller`); default: the
        problem's.
      scenarios: the batch of B scenarios (default: the problem's own, B = 1).

    Returns:
      The trajectories, every array with a leading axis B, and a dict of every loss
      term's (B,) values, unweighted.
    """
    scenarios = scenarios if scenarios is not None else make_scenarios(problem)
    return _evaluate(
        ProblemParts.of(problem),
        problem.gains if gains is None else gains,
        problem.controller if controller is None else controller,
        scenarios,
        loss,
    )
