"""Robot parameters of the planar 3RRR as pytrees of array leaves.

Every length, position, inertia and the gravity vector is a leaf, so any of
them can be swept with `jax.vmap` or differentiated with `jax.grad`. The
conventions are those of `shared/REFERENCE_ROBOT.md`: pose `X = (x, y, phi)`,
`theta_i` the absolute angle of the proximal link `A_i -> B_i`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array


class Geometry(NamedTuple):
    """Geometry of the mechanism.

    Attributes:
      base: (3, 2) actuated base joints `A_i` in the world frame [m].
      platform: (3, 2) platform joints `c_i` in the platform frame, origin at
        the platform reference point (its centroid for canonical-1) [m].
      proximal_length: (3,) `l1_i = |A_i B_i|` [m].
      distal_length: (3,) `l2_i = |B_i C_i|` [m].
      working_modes: (3,) elbow sign of each chain, +1 where
        `cross(C_i - A_i, B_i - A_i) > 0`, else -1 (float, not differentiated).
    """

    base: Array
    platform: Array
    proximal_length: Array
    distal_length: Array
    working_modes: Array


class Inertia(NamedTuple):
    """Inertial parameters of the rigid bodies and actuators.

    Attributes:
      rotor: (3,) actuator inertia about each base joint, the paper's `D_q` [kg m^2].
      proximal_mass: (3,) mass of each proximal link [kg].
      proximal_com: (3,) centre of mass of each proximal link as a fraction of
        `l1_i` along `A_i -> B_i` [-].
      proximal_inertia: (3,) inertia of each proximal link about z through its
        centre of mass [kg m^2].
      distal_mass: (3,) mass of each distal link [kg].
      distal_com: (3,) centre of mass as a fraction of `l2_i` along `B_i -> C_i` [-].
      distal_inertia: (3,) inertia of each distal link about z through its
        centre of mass [kg m^2].
      platform_mass: () platform mass, the paper's `m_p` [kg].
      platform_inertia: () platform inertia about z through the reference point,
        the paper's `I_zz` [kg m^2].
      joint_damping: (3,) viscous friction at the actuated joints [N m s / rad].
    """

    rotor: Array
    proximal_mass: Array
    proximal_com: Array
    proximal_inertia: Array
    distal_mass: Array
    distal_com: Array
    distal_inertia: Array
    platform_mass: Array
    platform_inertia: Array
    joint_damping: Array


class RobotParams(NamedTuple):
    """All parameters of one robot.

    Attributes:
      geometry: the `Geometry`.
      inertia: the `Inertia`.
      gravity: (2,) gravity acceleration in the plane [m / s^2].
    """

    geometry: Geometry
    inertia: Inertia
    gravity: Array


def uniform_rod_inertia(mass: Array, length: Array) -> Array:
    """Inertia of a uniform rod about its centre: `m L^2 / 12` [kg m^2]."""
    return mass * length**2 / 12.0


def make_params(
    base,
    platform,
    proximal_length,
    distal_length,
    working_modes=(1.0, 1.0, 1.0),
    rotor=(0.0, 0.0, 0.0),
    proximal_mass=(0.0, 0.0, 0.0),
    distal_mass=(0.0, 0.0, 0.0),
    platform_mass=0.0,
    platform_inertia=0.0,
    joint_damping=(0.0, 0.0, 0.0),
    proximal_com=(0.5, 0.5, 0.5),
    distal_com=(0.5, 0.5, 0.5),
    proximal_inertia=None,
    distal_inertia=None,
    gravity=(0.0, -9.81),
    dtype=None,
) -> RobotParams:
    """Builds `RobotParams` from Python numbers or arrays.

    Link inertias default to uniform rods (`m L^2 / 12` about the centre of
    mass). Shapes are those of `Geometry` and `Inertia`; values are not
    validated here (see `rrr3jax.config` for the checked route).
    """
    dtype = dtype or jnp.result_type(float)

    def arr(value):
        return jnp.asarray(value, dtype=dtype)

    proximal_length = arr(proximal_length)
    distal_length = arr(distal_length)
    proximal_mass = arr(proximal_mass)
    distal_mass = arr(distal_mass)
    if proximal_inertia is None:
        proximal_inertia = uniform_rod_inertia(proximal_mass, proximal_length)
    if distal_inertia is None:
        distal_inertia = uniform_rod_inertia(distal_mass, distal_length)
    geometry = Geometry(
        base=arr(base),
        platform=arr(platform),
        proximal_length=proximal_length,
        distal_length=distal_length,
        working_modes=arr(working_modes),
    )
    inertia = Inertia(
        rotor=arr(rotor),
        proximal_mass=proximal_mass,
        proximal_com=arr(proximal_com),
        proximal_inertia=arr(proximal_inertia),
        distal_mass=distal_mass,
        distal_com=arr(distal_com),
        distal_inertia=arr(distal_inertia),
        platform_mass=arr(platform_mass),
        platform_inertia=arr(platform_inertia),
        joint_damping=arr(joint_damping),
    )
    return RobotParams(geometry=geometry, inertia=inertia, gravity=arr(gravity))


def with_working_modes(params: RobotParams, working_modes) -> RobotParams:
    """Returns `params` with other elbow signs (3,) of +-1."""
    modes = jnp.asarray(working_modes, dtype=params.geometry.working_modes.dtype)
    return params._replace(geometry=params.geometry._replace(working_modes=modes))
