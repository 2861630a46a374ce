"""Kinematics layer: all real assembly modes of the 3RRR for given actuated angles (at most 6).

With the elbows `B_i` fixed, the platform must place each `C_i` on the circle
of radius `l2_i` about `B_i` (the forward problem of a 3-RPR). Subtracting the
first circle equation from the other two leaves a system linear in the
position `p` for each orientation `phi`; substituting back gives one smooth
scalar equation `F(phi) = 0` (a trigonometric polynomial). Its real roots are
bracketed by sign changes on a dense periodic grid, refined by bisection on
`F`, and polished by Newton on the full closure equations; each returned pose
is verified to close every chain.

Two roots inside one grid cell leave no sign change on the grid. That happens
near a type II singularity, and also far from one: where the three circle
centres `B_i - R(phi) c_i` are nearly collinear, two modes mirrored about that
line have nearly the same `phi` (while `p` moves fast with `phi`). So each
local extremum of `F` that points towards zero between grid points is located
by golden-section search, and where `F` crosses zero there it gives two more
brackets. Only roots closer together than rounding resolves (a numerically
double root) can still be missed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import det2
from rrr3jax.kinematics.fk import forward_kinematics
from rrr3jax.kinematics.positions import elbows, rotation
from rrr3jax.robots.params import Geometry

MAX_ASSEMBLY_MODES = 6


class AssemblyModes(NamedTuple):
    """The assembly modes of one set of actuated angles, padded to 6.

    Attributes:
      poses: (6, 3) poses `(x, y, phi)`, phi in [-pi, pi); rows past `count` are NaN.
      valid: (6,) bool, True for the real, verified modes.
      count: () int32 number of valid modes.
      residual: (6,) largest closure error of each pose [m].
    """

    poses: Array
    valid: Array
    count: Array
    residual: Array


def _position_and_residual(geometry: Geometry, b: Array, phi: Array):
    """For an orientation phi: the position from the two linear equations and
    `F(phi) = det^2 * (first circle equation)`, free of the division."""
    u = (geometry.platform @ rotation(phi).T) - b  # (3, 2): C_i - B_i - p
    l2 = geometry.distal_length
    s = jnp.sum(u * u, -1) - l2**2
    m = 2.0 * (u[1:] - u[0])  # (2, 2): m p = rhs
    rhs = s[0] - s[1:]
    det = det2(m)
    adj = jnp.array([[m[1, 1], -m[0, 1]], [-m[1, 0], m[0, 0]]])
    p_scaled = adj @ rhs  # det * p
    f = jnp.dot(p_scaled, p_scaled) + 2.0 * det * jnp.dot(p_scaled, u[0]) + det**2 * s[0]
    return p_scaled / det, f


def _golden_section_min(f, lo, hi, iterations: int = 60):
    """Local minimizer of a scalar `f` on `[lo, hi]` and its value."""
    ratio = 0.5 * (jnp.sqrt(5.0) - 1.0)

    def step(_, carry):
        lo, hi = carry
        left, right = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        go_left = f(left) < f(right)
        return jnp.where(go_left, lo, left), jnp.where(go_left, right, hi)

    lo, hi = jax.lax.fori_loop(0, iterations, step, (lo, hi))
    x = 0.5 * (lo + hi)
    return x, f(x)


def assembly_modes(
    geometry: Geometry, theta: Array, grid_size: int = 2048, tolerance: float = 1e-10
) -> AssemblyModes:
    """Every real assembly mode (at most 6) for given actuated angles.

    Args:
      geometry: the mechanism.
      theta: (3,) actuated joint angles [rad].
      grid_size: points of the periodic grid in phi that brackets the roots (static).
      tolerance: largest loop-closure error [m] of a verified mode.

    Returns:
      The `AssemblyModes`, padded to `MAX_ASSEMBLY_MODES` poses (3,) each.
    """
    b = elbows(geometry, theta)
    residual_of = lambda phi: _position_and_residual(geometry, b, phi)[1]  # noqa: E731
    grid = jnp.linspace(-jnp.pi, jnp.pi, grid_size + 1)[:-1]
    spacing = 2.0 * jnp.pi / grid_size
    values = jax.vmap(residual_of)(grid)
    previous, following = jnp.roll(values, 1), jnp.roll(values, -1)

    # Brackets from sign changes between neighbours: [grid_k, grid_k + spacing].
    crossing = jnp.sign(values) * jnp.sign(following) <= 0.0
    lo_cross, f_lo_cross = grid, values
    hi_cross = grid + spacing

    # Brackets from dips: at a grid point where |F| is locally smallest and F keeps its
    # sign on both sides, F has an extremum within one cell; where that extremum has the
    # other sign, there is a root on each side of it.
    same_sign = (jnp.sign(previous) == jnp.sign(values)) & (jnp.sign(values) == jnp.sign(following))
    dip = (
        same_sign & (jnp.abs(values) <= jnp.abs(previous)) & (jnp.abs(values) <= jnp.abs(following))
    )
    # F is a trigonometric polynomial of degree 3 (so at most 6 roots, 6 extrema): 8
    # candidates leave room.
    dip_index = jnp.argsort(~dip, stable=True)[:8]

    def extremum(index):
        sign = jnp.sign(values[index])
        lo, hi = grid[index] - spacing, grid[index] + spacing
        phi, sf = _golden_section_min(lambda x: sign * residual_of(x), lo, hi)
        return lo, phi, hi, dip[index] & (sf < 0.0), sign * sf

    dip_lo, dip_phi, dip_hi, dip_crosses, dip_value = jax.vmap(extremum)(dip_index)
    lows = jnp.concatenate([lo_cross, dip_lo, dip_phi])
    highs = jnp.concatenate([hi_cross, dip_phi, dip_hi])
    f_lows = jnp.concatenate([f_lo_cross, previous[dip_index], dip_value])
    has_bracket = jnp.concatenate([crossing, dip_crosses, dip_crosses])
    # At most 6 real roots exist; keep the first 6 brackets.
    order = jnp.argsort(~has_bracket, stable=True)[:MAX_ASSEMBLY_MODES]
    has_bracket = has_bracket[order]

    def refine(lo, hi, f_lo):
        def bisect(_, carry):
            lo, hi, f_lo = carry
            mid = 0.5 * (lo + hi)
            f_mid = residual_of(mid)
            left = jnp.sign(f_mid) * jnp.sign(f_lo) <= 0.0
            return jnp.where(left, lo, mid), jnp.where(left, mid, hi), jnp.where(left, f_lo, f_mid)

        lo, hi, _ = jax.lax.fori_loop(0, 60, bisect, (lo, hi, f_lo))
        phi = 0.5 * (lo + hi)
        position, _ = _position_and_residual(geometry, b, phi)
        guess = jnp.concatenate([position, phi[None]])
        return forward_kinematics(geometry, theta, guess, tolerance=tolerance)

    solutions = jax.vmap(refine)(lows[order], highs[order], f_lows[order])
    phi = jnp.remainder(solutions.pose[:, 2] + jnp.pi, 2.0 * jnp.pi) - jnp.pi
    poses = solutions.pose.at[:, 2].set(phi)
    valid = has_bracket & (solutions.status == 0)
    # Two brackets polished onto one pose (possible beside a tangency) count once;
    # orientations are compared modulo 2 pi (a pose at -pi is one at pi).
    difference = poses[:, None, :] - poses[None, :, :]
    turn = jnp.remainder(difference[..., 2] + jnp.pi, 2.0 * jnp.pi) - jnp.pi
    gap = jnp.maximum(jnp.max(jnp.abs(difference[..., :2]), -1), jnp.abs(turn))
    earlier = jnp.tril(jnp.ones((MAX_ASSEMBLY_MODES,) * 2, bool), -1)
    duplicate = jnp.any((gap < 1e-8) & earlier & valid[None, :], axis=1)
    valid = valid & ~duplicate
    poses = jnp.where(valid[:, None], poses, jnp.nan)
    return AssemblyModes(poses, valid, jnp.sum(valid).astype(jnp.int32), solutions.residual)
