"""Shared factories for the tests: the canonical-1 robot and its home state."""

from __future__ import annotations

import functools
import tomllib
from pathlib import Path

import jax.numpy as jnp

from rrr3jax import robots
from rrr3jax.robots.params import RobotParams, make_params

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
"""The first bytes of every PNG file."""


def canonical_path() -> Path:
    """Path of the packaged `canonical-1.toml`."""
    return robots.path("canonical-1")


@functools.cache
def canonical_data() -> dict:
    """The parsed canonical-1 TOML."""
    return tomllib.loads(robots.text("canonical-1"))


def canonical_params() -> RobotParams:
    """canonical-1 as `RobotParams` in float64 (tests enable x64)."""
    d = canonical_data()
    g, i = d["geometry"], d["inertia"]
    return make_params(
        base=g["base"],
        platform=g["platform"],
        proximal_length=g["proximal"],
        distal_length=g["distal"],
        working_modes=g["working_modes"],
        rotor=i["rotor"],
        proximal_mass=i["proximal_mass"],
        distal_mass=i["distal_mass"],
        platform_mass=i["platform_mass"],
        platform_inertia=i["platform_inertia"],
        joint_damping=i["joint_damping"],
        gravity=d["environment"]["gravity"],
        dtype=jnp.float64,
    )


def home_pose() -> jnp.ndarray:
    """canonical-1's initial pose (3,)."""
    return jnp.asarray(canonical_data()["initial"]["pose"], dtype=jnp.float64)
