"""Robot layer: robot parameters of the planar 3RRR as pytrees of array leaves.

Every length, position, inertia and the gravity vector is a leaf, so any of
them can be swept with `jax.vmap` or differentiated with `jax.grad`.
Conventions (those of the packaged robots, `rrr3jax/robots/canonical-1.toml`):
SI units, the robot in the world xy plane, pose `X = (x, y, phi)` of the
platform reference point and orientation, `theta_i` the absolute angle of the
proximal link `A_i -> B_i` from the x axis, `psi_i` that of the distal link
`B_i -> C_i`.

Examples:
  >>> from rrr3jax import robots
  >>> params = robots.load("canonical-1").params
  >>> params.geometry.base.shape, params.geometry.proximal_length.tolist()
  ((3, 2), [0.4, 0.4, 0.4])
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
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
    """Inertia of a uniform rod about its centre: `m L^2 / 12` [kg m^2].

    Args:
      mass: rod mass(es) [kg], any shape.
      length: rod length(s) [m], broadcasting with `mass`.

    Examples:
      >>> from rrr3jax.robots.params import uniform_rod_inertia
      >>> round(float(uniform_rod_inertia(0.2, 0.4)), 6)
      0.002667
    """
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

    Link inertias default to uniform rods (`m L^2 / 12` about the centre of mass).
    Values are checked by the rules of the config keys they correspond to
    (`check_params`) unless they are traced (inside `jax.jit` or `jax.vmap`).

    Args:
      base: (3, 2) base joints `A_i` [m].
      platform: (3, 2) platform joints `c_i` in the platform frame [m].
      proximal_length, distal_length: (3,) `l1_i`, `l2_i` [m].
      working_modes: (3,) elbow signs, +1 or -1.
      rotor: (3,) actuator inertias `D_q` [kg m^2].
      proximal_mass, distal_mass: (3,) link masses [kg].
      platform_mass: () `m_p` [kg].
      platform_inertia: () `I_zz` about the reference point [kg m^2].
      joint_damping: (3,) viscous friction at the actuated joints [N m s / rad].
      proximal_com, distal_com: (3,) centres of mass as fractions of the link lengths [-].
      proximal_inertia, distal_inertia: (3,) link inertias about their centres of mass
        [kg m^2], or None for uniform rods.
      gravity: (2,) [m / s^2].
      dtype: float dtype of every leaf (default: JAX's default float).

    Returns:
      The `RobotParams`, every leaf an array of `dtype`.

    Raises:
      ValueError: a value that is not finite or breaks its config key's rule (a length
        that is not positive, a negative mass, an elbow sign other than 1 or -1).

    Examples:
      >>> from rrr3jax.robots.params import make_params
      >>> params = make_params(
      ...     base=[[0.0, 0.0], [1.5, 0.0], [0.75, 1.2990381]],
      ...     platform=[[-0.3, -0.17320508], [0.3, -0.17320508], [0.0, 0.34641016]],
      ...     proximal_length=[0.4, 0.4, 0.4],
      ...     distal_length=[0.4, 0.4, 0.4],
      ...     proximal_mass=[0.2, 0.2, 0.2],
      ... )
      >>> [round(float(i), 6) for i in params.inertia.proximal_inertia]
      [0.002667, 0.002667, 0.002667]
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
    params = RobotParams(geometry=geometry, inertia=inertia, gravity=arr(gravity))
    check_params(params)
    return params


def check_params(params: RobotParams, rules: bool = True) -> None:
    """Raises `ValueError` for the first leaf of `params` that is not finite or, with
    `rules`, breaks the rule of its config key (`rrr3jax.robots.config_schema.PARAM_KEYS`);
    only concrete leaves are checked (`is_concrete`).
    """
    from rrr3jax.robots.config_schema import PARAM_KEYS, violations

    concrete = {path: leaf for path, leaf in _dotted_leaves(params) if is_concrete(leaf)}
    for path, value in jax.device_get(concrete).items():  # one transfer for all
        value = np.asarray(value)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"{path} = {value.tolist()}: give finite numbers")
        found = violations(PARAM_KEYS[path], value[None]) if rules and path in PARAM_KEYS else None
        if found is not None and found[0][0]:
            raise ValueError(
                f"{path} = {value.tolist()}: make every value {found[1]} (as "
                f"{PARAM_KEYS[path]} in a config)"
            )


def is_concrete(value) -> bool:
    """Whether `value` is an array whose values can be checked: not traced (inside
    `jax.jit`, `jax.vmap` or a derivative), and not the axis spec of a `vmap`."""
    if isinstance(value, np.ndarray):
        return True
    return (
        isinstance(value, jax.Array)
        and not isinstance(value, jax.core.Tracer)
        and value.is_fully_addressable  # a global array of several processes is not
    )


def _dotted_leaves(params: RobotParams):
    """`(dotted path, leaf)` of every leaf: `geometry.base`, ..., `gravity`."""
    for group in (params.geometry, params.inertia):
        prefix = "geometry" if group is params.geometry else "inertia"
        for name, leaf in group._asdict().items():
            yield f"{prefix}.{name}", leaf
    yield "gravity", params.gravity


def with_working_modes(params: RobotParams, working_modes) -> RobotParams:
    """`params` with other elbow signs.

    Args:
      params: the robot.
      working_modes: (3,) elbow sign of each chain, +1 or -1 (see `Geometry`).

    Returns:
      A copy of `params` whose `geometry.working_modes` are `working_modes`.
    """
    modes = jnp.asarray(working_modes, dtype=params.geometry.working_modes.dtype)
    return params._replace(geometry=params.geometry._replace(working_modes=modes))
