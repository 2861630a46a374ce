"""All real assembly modes of the 3RRR for given actuated angles (at most 6).

With the elbows `B_i` fixed, the platform must place each `C_i` on the circle
of radius `l2_i` about `B_i` (the forward problem of a 3-RPR). Subtracting the
first circle equation from the other two leaves a system linear in the
position `p` for each orientation `phi`; substituting back gives one smooth
scalar equation `F(phi) = 0` (a trigonometric polynomial). Its real roots are
bracketed by sign changes on a dense periodic grid, refined by bisection on
`F`, and polished by Newton on the full closure equations; each returned pose
is verified to close every chain. Roots closer than the grid spacing (a
near-tangency, i.e. close to a type II singularity) can be missed.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.kinematics.fk import forward_kinematics
from rrr3jax.kinematics.positions import elbows, rotation
from rrr3jax.linalg import det2
from rrr3jax.params import Geometry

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


def assembly_modes(
    geometry: Geometry, theta: Array, grid_size: int = 2048, tolerance: float = 1e-10
) -> AssemblyModes:
    """Every real assembly mode (at most 6) for actuated angles `theta` (3,) [rad]."""
    b = elbows(geometry, theta)
    residual_of = lambda phi: _position_and_residual(geometry, b, phi)[1]  # noqa: E731
    grid = jnp.linspace(-jnp.pi, jnp.pi, grid_size + 1)[:-1]
    values = jax.vmap(residual_of)(grid)
    following = jnp.roll(values, -1)
    brackets = jnp.sign(values) * jnp.sign(following) <= 0.0
    # At most 6 real roots exist; keep the first 6 brackets in grid order.
    order = jnp.argsort(~brackets, stable=True)[:MAX_ASSEMBLY_MODES]
    has_bracket = brackets[order]
    spacing = 2.0 * jnp.pi / grid_size

    def refine(index):
        lo, hi = grid[index], grid[index] + spacing
        f_lo = values[index]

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

    solutions = jax.vmap(refine)(order)
    phi = jnp.remainder(solutions.pose[:, 2] + jnp.pi, 2.0 * jnp.pi) - jnp.pi
    poses = solutions.pose.at[:, 2].set(phi)
    valid = has_bracket & (solutions.status == 0)
    # Two brackets polished onto one pose (possible beside a tangency) count once.
    gap = jnp.max(jnp.abs(poses[:, None, :] - poses[None, :, :]), -1)
    earlier = jnp.tril(jnp.ones((MAX_ASSEMBLY_MODES,) * 2, bool), -1)
    duplicate = jnp.any((gap < 1e-8) & earlier & valid[None, :], axis=1)
    valid = valid & ~duplicate
    poses = jnp.where(valid[:, None], poses, jnp.nan)
    return AssemblyModes(poses, valid, jnp.sum(valid).astype(jnp.int32), solutions.residual)
