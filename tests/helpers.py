"""Shared factories for the tests: the canonical-1 robot and its home state."""

from __future__ import annotations

import functools
import struct
import tomllib
import zipfile
from pathlib import Path

import jax.numpy as jnp

from rrr3jax import robots
from rrr3jax.robots.params import RobotParams, make_params

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
"""The first bytes of every PNG file."""


def damage_member(path: Path, prefix: str) -> None:
    """Flips the last byte of the data of the first member of the zip (npz) file `path`
    whose name starts with `prefix`: its CRC no longer matches, which a full read finds."""
    with zipfile.ZipFile(path) as archive:
        member = next(i for i in archive.infolist() if i.filename.startswith(prefix))
    data = bytearray(path.read_bytes())
    start = member.header_offset + 26  # the local header's name and extra-field lengths
    name_length, extra_length = struct.unpack("<HH", data[start : start + 4])
    data[start + 4 + name_length + extra_length + member.compress_size - 1] ^= 0xFF
    path.write_bytes(bytes(data))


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
