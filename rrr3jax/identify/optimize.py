"""Weighted nonlinear least squares with optax's L-BFGS, and its Fisher information.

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
    (`jacobi_scale`) equalize the sensitivities. Stops when the gradient norm of the relative loss is below `tolerance`, the
    relative loss below `loss_floor` (an exact fit: nothing is left to gain in
    float64), or after `max_iterations` (static).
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
    """`Fisher` of a weighted residual vector (m,) and its Jacobian (m, n)."""
    j = np.asarray(jacobian, float)
    r = np.asarray(residual, float)
    information = j.T @ j
    norms = np.sqrt(np.maximum(np.diag(information), 1e-300))
    scaled = information / np.outer(norms, norms)
    w, v = np.linalg.eigh(scaled)
    keep = w > 1e-18 * max(w.max(), 1e-300)  # singular values above 1e-9
    inverse = (v[:, keep] / w[keep]) @ v[:, keep].T / np.outer(norms, norms)
    dof = max(j.shape[0] - int(keep.sum()), 1)
    variance = 1.0 if known_sigma else float(r @ r) / dof
    return Fisher(information, inverse * variance, variance, int(keep.sum()))


def propagate(covariance: np.ndarray, jacobian: np.ndarray) -> np.ndarray:
    """Covariance `G C G^T` of `g(x)` for `x` of covariance `C` (n, n), `G = dg/dx` (k, n)."""
    g = np.asarray(jacobian, float)
    return g @ np.asarray(covariance) @ g.T


def standard_errors(covariance: np.ndarray) -> np.ndarray:
    """Square roots of the diagonal of a covariance."""
    return np.sqrt(np.maximum(np.diag(np.asarray(covariance)), 0.0))
