"""Prototype of an optimization without touching `rrr3jax/`: rewrite `dot_general` away.

XLA's CPU backend runs every batched `dot_general` (what `@`, `jnp.dot` and
`jnp.einsum` lower to) as a library matrix product per batch element; on the
2x2 and 3x3 blocks of the robot, vmapped to (B, 3, 2, 3), that is far slower
than an elementwise loop, and a dot also ends the surrounding fusion.
`without_dots(f)` traces `f` to a jaxpr and evaluates it with every
`dot_general` (in nested jaxprs too: scan, while, cond, pjit; custom derivatives
and checkpoints evaluated in line, their rules dropped) replaced by a
broadcast multiply and a sum over the contracted axes, which XLA fuses with
their neighbours. The result is the same function (to rounding), so measuring
it against `f` measures what writing the small products by hand in
`rrr3jax/dynamics` would gain.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
from jax import lax
from jax.extend import core


def _dot_as_sum(lhs, rhs, *, dimension_numbers, preferred_element_type=None, **_):
    """`lax.dot_general` as a broadcast multiply and a sum (same output layout)."""
    (lhs_contract, rhs_contract), (lhs_batch, rhs_batch) = dimension_numbers
    lhs_free = [d for d in range(lhs.ndim) if d not in lhs_contract and d not in lhs_batch]
    rhs_free = [d for d in range(rhs.ndim) if d not in rhs_contract and d not in rhs_batch]
    lhs = jnp.transpose(lhs, [*lhs_batch, *lhs_free, *lhs_contract])
    rhs = jnp.transpose(rhs, [*rhs_batch, *rhs_free, *rhs_contract])
    nb, nl, nr, nc = len(lhs_batch), len(lhs_free), len(rhs_free), len(lhs_contract)
    # (batch, lhs free, 1.., contract) * (batch, 1.., rhs free, contract)
    lhs = lhs.reshape(lhs.shape[: nb + nl] + (1,) * nr + lhs.shape[nb + nl :])
    rhs = rhs.reshape(rhs.shape[:nb] + (1,) * nl + rhs.shape[nb:])
    dtype = preferred_element_type or jnp.result_type(lhs, rhs)
    product = lhs.astype(dtype) * rhs.astype(dtype)
    return jnp.sum(product, axis=tuple(range(product.ndim - nc, product.ndim)), dtype=dtype)


def _rewrite_param(value):
    if isinstance(value, core.ClosedJaxpr):
        return rewrite_closed_jaxpr(value)
    if isinstance(value, tuple) and value and all(isinstance(v, core.ClosedJaxpr) for v in value):
        return tuple(rewrite_closed_jaxpr(v) for v in value)
    return value


# Evaluated in line, their rules dropped: the rewritten function is run, not differentiated.
_INLINED = ("custom_jvp_call", "custom_vjp_call", "remat2", "checkpoint")


def _evaluate(jaxpr: core.Jaxpr, consts, *args):
    env = {}

    def read(var):
        return var.val if isinstance(var, core.Literal) else env[var]

    for var, value in zip(jaxpr.constvars, consts, strict=True):
        env[var] = value
    for var, value in zip(jaxpr.invars, args, strict=True):
        env[var] = value
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        if eqn.primitive is lax.dot_general_p:
            outvals = [_dot_as_sum(*invals, **eqn.params)]
        elif eqn.primitive.name in _INLINED:
            body = eqn.params.get("call_jaxpr", eqn.params.get("jaxpr"))
            if isinstance(body, core.ClosedJaxpr):
                outvals = _evaluate(body.jaxpr, body.consts, *invals)
            else:
                outvals = _evaluate(body, [], *invals)
        else:
            params = {k: _rewrite_param(v) for k, v in eqn.params.items()}
            outvals = eqn.primitive.bind(*invals, **params)
            if not eqn.primitive.multiple_results:
                outvals = [outvals]
        for var, value in zip(eqn.outvars, outvals, strict=True):
            env[var] = value
    return [read(v) for v in jaxpr.outvars]


@functools.cache
def _rewrite_cached(closed: core.ClosedJaxpr) -> core.ClosedJaxpr:
    avals = [v.aval for v in closed.jaxpr.invars]
    return jax.make_jaxpr(functools.partial(_evaluate, closed.jaxpr, closed.consts))(*avals)


def rewrite_closed_jaxpr(closed: core.ClosedJaxpr) -> core.ClosedJaxpr:
    """`closed` with every `dot_general`, at any depth, as multiply-and-sum."""
    try:
        return _rewrite_cached(closed)
    except TypeError:  # unhashable consts
        return _rewrite_cached.__wrapped__(closed)


def without_dots(fn):
    """`fn` (positional array pytrees in, pytree out) with its dots rewritten; vmap/jit it."""

    def wrapped(*args):
        flat, in_tree = jax.tree_util.tree_flatten(args)
        closed, out_shape = jax.make_jaxpr(
            lambda *leaves: fn(*jax.tree_util.tree_unflatten(in_tree, leaves)), return_shape=True
        )(*flat)
        new = rewrite_closed_jaxpr(closed)
        out = _evaluate(new.jaxpr, new.consts, *flat)
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_shape), out)

    return wrapped


def count_primitives(fn, *args) -> dict[str, int]:
    """Primitive counts of `fn`'s jaxpr, nested jaxprs included (each counted once)."""
    counts: dict[str, int] = {}

    def walk(jaxpr):
        for eqn in jaxpr.eqns:
            counts[eqn.primitive.name] = counts.get(eqn.primitive.name, 0) + 1
            for value in eqn.params.values():
                values = value if isinstance(value, tuple) else (value,)
                for v in values:
                    if isinstance(v, core.ClosedJaxpr):
                        walk(v.jaxpr)
                    elif isinstance(v, core.Jaxpr):
                        walk(v)

    walk(jax.make_jaxpr(fn)(*args).jaxpr)
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))
