"""Identification layer: weighted nonlinear least squares (optax's L-BFGS), Fisher information.

An estimator gives `residuals(u) -> (m,)`, already divided by the noise
standard deviation of each measurement; the loss is `sum(r^2) / 2`, divided by
its value at the start so that the gradient tolerance means the same for any
data. `minimize` is a pure function of its inputs (a `lax.while_loop` of
`optax.lbfgs` steps with a zoom line search): jit it, or vmap it over datasets.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import optax.tree_utils as otu
from jax import Array


class Solution(NamedTuple):
    """The end of a minimization.

    Attributes:
      x: (n,) the minimizer.
      loss: () `sum(r^2) / 2` there.
      relative_loss: () the loss over its value at the start.
      gradient_norm: () of the relative loss.
      iterations: () L-BFGS iterations taken.
    """

    x: Array
    loss: Array
    relative_loss: Array
    gradient_norm: Array
    iterations: Array


def minimize(
    residuals: Callable[[Array], Array],
    x0: Array,
    scale: Array | None = None,
    *,
    max_iterations: int = 400,
    tolerance: float = 1e-11,
    loss_floor: float = 1e-26,
    memory_size: int = 20,
) -> Solution:
    """Minimizes `sum(residuals(x)^2) / 2` from `x0` (n,) with L-BFGS.

    `scale` (n,) is a diagonal preconditioner: the search runs in `v` with
    `x = x0 + scale * v`; the reciprocal column norms of the residual Jacobian
    (`jacobi_scale`) equalize the sensitivities. Stops when the gradient norm of
    the relative loss is below `tolerance`, the relative loss below `loss_floor`
    (an exact fit: nothing is left to gain in float64), or after `max_iterations`
    (static).
    """
    scale = jnp.ones_like(x0) if scale is None else scale
    start = 0.5 * jnp.sum(residuals(x0) ** 2)
    norm = jnp.where(start > 0, start, 1.0)

    def relative(v):
        return 0.5 * jnp.sum(residuals(x0 + scale * v) ** 2) / norm

    solver = optax.lbfgs(
        memory_size=memory_size,
        # A near-exact line search (strong Wolfe with a small curvature tolerance): on
        # these nearly quadratic losses L-BFGS then converges in about n steps,
        # where the default 0.9 takes hundreds.
        linesearch=optax.scale_by_zoom_linesearch(max_linesearch_steps=40, curv_rtol=0.1),
    )
    value_and_grad = optax.value_and_grad_from_state(relative)

    def step(carry):
        x, state = carry
        value, grad = value_and_grad(x, state=state)
        updates, state = solver.update(grad, state, x, value=value, grad=grad, value_fn=relative)
        return optax.apply_updates(x, updates), state

    def going(carry):
        _, state = carry
        count = otu.tree_get(state, "count")
        gradient = otu.tree_norm(otu.tree_get(state, "grad"))
        value = otu.tree_get(state, "value")
        return (count == 0) | (
            (count < max_iterations) & (gradient >= tolerance) & (value >= loss_floor)
        )

    v0 = jnp.zeros_like(x0)
    v, state = jax.lax.while_loop(going, step, (v0, solver.init(v0)))
    value = relative(v)
    return Solution(
        x=x0 + scale * v,
        loss=value * norm,
        relative_loss=value,
        gradient_norm=otu.tree_norm(jax.grad(relative)(v)),
        iterations=otu.tree_get(state, "count"),
    )


def jacobi_scale(jacobian: Array) -> Array:
    """Reciprocal column norms (n,) of a Jacobian (m, n), 1 for a zero column."""
    norms = jnp.linalg.norm(jacobian, axis=0)
    return jnp.where(norms > 0, 1.0 / jnp.where(norms > 0, norms, 1.0), 1.0)


class Fisher(NamedTuple):
    """Gauss-Newton Fisher information of weighted residuals and what follows from it.

    Attributes:
      information: (n, n) `J^T J` (residuals already divided by their sigma).
      covariance: (n, n) its pseudo-inverse times `residual_variance`.
      residual_variance: () 1 where the sigmas are known, else the reduced
        chi-square `sum(r^2) / (m - n)`.
      rank: rank of `J` (columns normalized, relative threshold 1e-9).
    """

    information: np.ndarray
    covariance: np.ndarray
    residual_variance: float
    rank: int


def fisher(jacobian, residual, known_sigma: bool) -> Fisher:
    """`Fisher` of a weighted residual vector (m,) and its Jacobian (m, n).

    The covariance is the pseudo-inverse of `J^T J` from the SVD of `J` with
    normalized columns; directions with a singular value below 1e-9 of the
    largest (and columns of zeros) get no information, i.e. infinite variance.
    """
    j = np.asarray(jacobian, float)
    r = np.asarray(residual, float)
    norms = np.linalg.norm(j, axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(j / safe, full_matrices=False)
    keep = s > 1e-9 * s[0]
    inverse = (vt[keep].T / s[keep] ** 2) @ vt[keep] / np.outer(safe, safe)
    blind = (norms == 0) | (np.abs(vt[~keep]).max(0, initial=0.0) > 1e-6)
    inverse[blind, blind] = np.inf
    rows = int(np.count_nonzero(np.any(j != 0, axis=1)))  # rows of zero weight do not count
    dof = max(rows - int(keep.sum()), 1)
    variance = 1.0 if known_sigma else float(r @ r) / dof
    return Fisher(j.T @ j, inverse * variance, variance, int(keep.sum()))


def propagate(covariance: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """Covariance `G C G^T` of `g(x)` for `x` of covariance `C` (n, n), `G = dg/dx` (k, n)."""
    g = np.asarray(jacobian, float)
    return g @ np.asarray(covariance) @ g.T


def standard_errors(covariance: np.ndarray) -> np.ndarray:
    """Square roots of the diagonal of a covariance."""
    return np.sqrt(np.maximum(np.diag(np.asarray(covariance)), 0.0))


def levenberg_marquardt(
    evaluate: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0,
    free: np.ndarray | None = None,
    step_limit: np.ndarray | None = None,
    *,
    max_iterations: int = 50,
    tolerance: float = 1e-10,
    loss_floor: float = 1e-26,
) -> tuple[Solution, np.ndarray, np.ndarray]:
    """Minimizes `sum(r^2) / 2` by Levenberg-Marquardt (Gauss-Newton with a trust region).

    For residuals whose Jacobian is cheap in forward mode and whose gradient is
    expensive to compile (the output error through a long scan): one compiled
    `evaluate(x) -> (r (m,), J (m, n))`, called from Python, and Gauss-Newton
    steps in NumPy on the normalized columns, with Nielsen's damping update.
    Only the entries where `free` (n,) bool is True move, each by at most
    `step_limit` (n,) a step, enforced by raising the damping (a log-parametrized
    mass changes by at most a factor `e` for a limit of 1: an unbounded
    Gauss-Newton step can send it to zero, where its gradient vanishes and it
    never comes back). Stops when the loss
    falls by less than `tolerance` relative, or below `loss_floor` relative to
    its start, or when no step lowers it.

    Returns:
      `(solution, r, J)` at the minimizer.
    """
    x = np.asarray(x0, float).copy()
    free = np.ones(x.size, bool) if free is None else np.asarray(free, bool)
    limit = np.full(x.size, np.inf) if step_limit is None else np.asarray(step_limit, float)
    r, j = evaluate(x)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(j[:, free]))):
        raise ValueError(
            "the residuals or their sensitivities are not finite at the starting point "
            "(a segment leaves the workspace); start nearer the solution or shorten the segments"
        )
    loss = start = 0.5 * float(r @ r)
    damping, growth, iteration = 1e-3, 2.0, 0
    for iteration in range(1, max_iterations + 1):  # noqa: B007
        columns = j[:, free]
        norms = np.linalg.norm(columns, axis=0)
        norms = np.where(norms > 0, norms, 1.0)
        unit = columns / norms
        normal = unit.T @ unit
        gradient = unit.T @ r
        while True:
            scaled = -np.linalg.solve(normal + damping * np.eye(normal.shape[0]), gradient)
            predicted = -(gradient @ scaled + 0.5 * scaled @ normal @ scaled)
            step = np.zeros_like(x)
            step[free] = scaled / norms
            if np.any(np.abs(step) > limit) and damping < 1e12:
                damping *= 2.0  # too long: shorten and turn towards the gradient
                continue
            r_try, j_try = evaluate(x + step)
            loss_try = 0.5 * float(r_try @ r_try)
            finite = np.isfinite(loss_try) and np.all(np.isfinite(j_try[:, free]))
            if finite and loss_try < loss:
                ratio = (loss - loss_try) / max(predicted, 1e-300)
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * ratio - 1.0) ** 3)
                growth = 2.0
                break
            damping *= growth
            growth *= 2.0
            if damping > 1e12:
                break
        if not (finite and loss_try < loss):
            break
        decrease = (loss - loss_try) / max(loss, 1e-300)
        x, r, j, loss = x + step, r_try, j_try, loss_try
        if decrease < tolerance or loss < loss_floor * start:
            break
    relative = loss / start if start > 0 else 0.0
    norms = np.linalg.norm(j[:, free], axis=0)
    unit = j[:, free] / np.where(norms > 0, norms, 1.0)
    gradient = np.linalg.norm(unit.T @ r) / max(start, 1e-300)
    return Solution(x, loss, relative, gradient, iteration), r, j
