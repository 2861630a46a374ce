"""Kinematics layer: batched maps of singularity measures over a grid of platform positions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.kinematics.ik import inverse_kinematics
from rrr3jax.kinematics.singularity import singularity_measures
from rrr3jax.robots.params import Geometry


def measure_at(geometry: Geometry, pose, measure: str):
    """One singularity measure () at a pose; NaN where a chain is out of reach.

    Args:
      geometry: the mechanism (its working modes pick the inverse kinematics).
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      measure: a field name of `rrr3jax.kinematics.SingularityMeasures`.
    """
    ik = inverse_kinematics(geometry, pose)
    value = getattr(singularity_measures(geometry, pose, ik.theta), measure)
    return jnp.where(jnp.all(ik.status == 0), value, jnp.nan)


def grid_bounds(geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper (2,) corners [m] of a box holding every reachable platform position."""
    reach = np.max(np.asarray(geometry.proximal_length + geometry.distal_length))
    base = np.asarray(geometry.base)
    return base.min(0) - reach, base.max(0) + reach


def workspace_map(geometry: Geometry, phi: float, measure: str, points: int = 121):
    """A singularity measure over a grid of platform positions at one orientation.

    Args:
      geometry: the mechanism.
      phi: platform orientation [rad].
      measure: a field name of `rrr3jax.kinematics.SingularityMeasures`.
      points: grid points n along each axis of `grid_bounds`.

    Returns:
      `(xs (n,) [m], ys (n,) [m], values (n, n))`, `values[j, i]` at `(xs[i], ys[j])`,
      NaN where out of reach.
    """
    lo, hi = grid_bounds(geometry)
    xs, ys = np.linspace(lo[0], hi[0], points), np.linspace(lo[1], hi[1], points)
    gx, gy = np.meshgrid(xs, ys)
    poses = jnp.stack([gx.ravel(), gy.ravel(), jnp.full(gx.size, phi)], -1)
    fn = jax.jit(jax.vmap(lambda p: measure_at(geometry, p, measure)))
    return xs, ys, np.asarray(fn(poses)).reshape(gx.shape)
