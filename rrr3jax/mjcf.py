"""Export of a configured 3RRR to MuJoCo's MJCF, for cross-checking the full model.

The robot lies in the world xy plane with every hinge axis along z. Three serial
chains hang from the world: a proximal body hinged at `A_i` (actuated, qpos is
the absolute angle `theta_i`: the body frame is the world frame at zero), and a
distal body hinged at `B_i` (qpos is the elbow angle `psi_i - theta_i`), with a
site at the link tip `C_i`. The platform is a body on slide x, slide y and hinge
z joints, so that its qpos is the pose `(x, y, phi)` itself, with a site at each
platform joint `c_i`. The loops are closed by three site-based `connect`
equality constraints (tip site to platform site).

MuJoCo's tree order gives

    qpos = (theta_0, elbow_0, theta_1, elbow_1, theta_2, elbow_2, x, y, phi),

and `qpos_from_state` / `state_from_qpos` map to and from the project's
`q = (theta (3), psi (3), X (3))` (`rrr3jax.dynamics.bodies`); the same linear
map takes `qdot` to `qvel` (`qvel_from_rate`, `rate_from_qvel`).

MuJoCo's equality constraints are soft: the constraint acceleration is driven
to `aref = -b Jv - k r` by a stiff spring-damper rather than to the exact
closure acceleration `-(dJ/dt) v`, so the loops open by about
`timeconst^2 |(dJ/dt) v|`. The defaults below make that spring as stiff as RK4
at `timestep` keeps stable (`timeconst = timestep / 2`, critically damped,
with MuJoCo's `refsafe` clamp to `2 timestep` disabled) and the impedance as
high as MuJoCo allows (0.9999). `tests/test_mujoco.py` measures how closely
the result follows `ConstrainedModel`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from jax.typing import ArrayLike

from rrr3jax.kinematics.ik import REACHED, inverse_kinematics
from rrr3jax.kinematics.jacobians import distal_rate, joint_rate
from rrr3jax.params import RobotParams

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
TIMECONST_PER_STEP = 0.5
"""Default constraint time constant in timesteps: the stiffest RK4 keeps stable
(a critically damped mode at `-1/timeconst` needs `timestep / timeconst < 2.78`)."""
DEFAULT_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)
"""Constant impedance at MuJoCo's largest value `mjMAXIMP = 0.9999`."""
# A body rotating about a principal axis of inertia feels no gyroscopic torque, so the
# in-plane inertias below cannot couple out of the plane; they only have to be positive.
_OUT_OF_PLANE = 1e-6

# qpos = _QPOS_FROM_STATE @ q, q = (theta (3), psi (3), X (3)).
_QPOS_FROM_STATE = np.zeros((9, 9))
for _i in range(3):
    _QPOS_FROM_STATE[2 * _i, _i] = 1.0
    _QPOS_FROM_STATE[2 * _i + 1, 3 + _i] = 1.0
    _QPOS_FROM_STATE[2 * _i + 1, _i] = -1.0
_QPOS_FROM_STATE[6:, 6:] = np.eye(3)
_STATE_FROM_QPOS = np.linalg.inv(_QPOS_FROM_STATE)
_QPOS_FROM_STATE.setflags(write=False)
_STATE_FROM_QPOS.setflags(write=False)


def coordinate_map() -> np.ndarray:
    """`T` (9, 9) with `qpos = T q` and `qvel = T qdot`, q in `(theta, psi, X)` ordering.

    Kinetic energy is invariant, so MuJoCo's mass matrix `M_mj` (from `mj_fullM`)
    is `T^T M_mj T` in the project's coordinates.
    """
    return _QPOS_FROM_STATE.copy()


def qpos_from_state(q: ArrayLike) -> np.ndarray:
    """MuJoCo qpos (9,) from `q = (theta (3), psi (3), X (3))` (9,) [rad, m]."""
    return _QPOS_FROM_STATE @ np.asarray(q, dtype=float)


def state_from_qpos(qpos: ArrayLike) -> np.ndarray:
    """`q = (theta (3), psi (3), X (3))` (9,) from MuJoCo qpos (9,) [rad, m]."""
    return _STATE_FROM_QPOS @ np.asarray(qpos, dtype=float)


def qvel_from_rate(qdot: ArrayLike) -> np.ndarray:
    """MuJoCo qvel (9,) from `qdot = (thetadot, psidot, Xdot)` (9,) [rad/s, m/s]."""
    return qpos_from_state(qdot)


def rate_from_qvel(qvel: ArrayLike) -> np.ndarray:
    """`qdot = (thetadot, psidot, Xdot)` (9,) from MuJoCo qvel (9,) [rad/s, m/s]."""
    return state_from_qpos(qvel)


def default_solref(timestep: float) -> tuple[float, float]:
    """`(timeconst, dampratio)` = `(TIMECONST_PER_STEP * timestep, 1)` [s, -]."""
    return (TIMECONST_PER_STEP * timestep, 1.0)


def _num(value) -> str:
    return repr(float(value))


def _vec(values) -> str:
    return " ".join(_num(v) for v in np.ravel(values))


def _rod_inertia(izz: float) -> str:
    """Principal inertias of a thin rod along the body x axis: `izz` about y and z."""
    return _vec([_OUT_OF_PLANE * izz, izz, izz])


def assembled_state(params: RobotParams, pose: ArrayLike, pose_rate: ArrayLike):
    """`(q, qdot)` (9,), (9,) of the configuration at `pose` (3,) moving at `pose_rate` (3,)
    in the working modes of `params.geometry`, `(theta, psi, X)` ordering.

    Raises:
      ValueError: where a platform joint is out of reach of its chain.
    """
    geometry = params.geometry
    pose = np.asarray(pose, dtype=float)
    pose_rate = np.asarray(pose_rate, dtype=float)
    ik = inverse_kinematics(geometry, pose)
    if np.any(np.asarray(ik.status) != REACHED):
        raise ValueError(f"pose {pose} is out of reach (IK status per chain {ik.status})")
    theta, psi = np.asarray(ik.theta), np.asarray(ik.distal_angle)
    theta_rate = np.asarray(joint_rate(geometry, pose, theta, pose_rate))
    psi_rate = np.asarray(distal_rate(geometry, pose, theta, pose_rate))
    return np.concatenate([theta, psi, pose]), np.concatenate([theta_rate, psi_rate, pose_rate])


def export_mjcf(
    params: RobotParams,
    pose: ArrayLike,
    timestep: float = 1e-4,
    integrator: str = "RK4",
    constraint_solref: Sequence[float] | None = None,
    constraint_solimp: Sequence[float] = DEFAULT_SOLIMP,
    pose_rate: ArrayLike = (0.0, 0.0, 0.0),
    solver_iterations: int = 50,
    solver_tolerance: float = 1e-14,
) -> str:
    """MJCF XML of the robot, with a keyframe "initial" assembled at `pose`.

    Args:
      params: the robot; every mass and inertia must be positive (MuJoCo's
        requirement for moving bodies).
      pose: (3,) `(x, y, phi)` of the keyframe [m, m, rad], reachable in the working
        modes of `params.geometry`.
      timestep: MuJoCo's step [s].
      integrator: one of `INTEGRATORS`.
      constraint_solref: solref of the loop-closure constraints, `(timeconst,
        dampratio)` [s, -] or MuJoCo's direct form `(-stiffness, -damping)`;
        default `default_solref(timestep)`. The refsafe clamp is disabled, so a
        timeconst under `2 timestep` is used as given.
      constraint_solimp: solimp of the loop-closure constraints (5 numbers).
      pose_rate: (3,) `(xdot, ydot, phidot)` of the keyframe [m/s, m/s, rad/s].
      solver_iterations: Newton iterations of MuJoCo's constraint solver.
      solver_tolerance: its tolerance.

    Returns:
      The MJCF document. qpos ordering: see the module docstring. One motor per
      actuated hinge, in chain order, `gear = 1`, no control limits: ctrl is the
      torque `tau_i` [N m].

    Raises:
      ValueError: for an unknown integrator, a malformed solref/solimp, or an
        unreachable `pose`.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    solref = default_solref(timestep) if constraint_solref is None else constraint_solref
    if len(solref) != 2 or len(constraint_solimp) != 5:
        raise ValueError(
            "constraint_solref needs 2 numbers and constraint_solimp 5 "
            f"(MuJoCo's formats), got {solref} and {constraint_solimp}"
        )
    geometry, inertia = params.geometry, params.inertia
    base = np.asarray(geometry.base, dtype=float)
    platform = np.asarray(geometry.platform, dtype=float)
    l1 = np.asarray(geometry.proximal_length, dtype=float)
    l2 = np.asarray(geometry.distal_length, dtype=float)
    r1 = np.asarray(inertia.proximal_com, dtype=float) * l1
    r2 = np.asarray(inertia.distal_com, dtype=float) * l2
    gravity = np.asarray(params.gravity, dtype=float)
    q, qdot = assembled_state(params, pose, pose_rate)

    def per_chain(name):
        return np.asarray(getattr(inertia, name), dtype=float)

    m1, m2 = per_chain("proximal_mass"), per_chain("distal_mass")
    i1, i2 = per_chain("proximal_inertia"), per_chain("distal_inertia")
    rotor, damping = per_chain("rotor"), per_chain("joint_damping")
    platform_mass = float(inertia.platform_mass)
    platform_inertia = float(inertia.platform_inertia)
    radius = 0.01 * float(np.max(np.concatenate([l1, l2])))

    chains = []
    for i in range(3):
        chains.append(f"""
    <body name="proximal_{i}" pos="{_vec([*base[i], 0.0])}">
      <joint name="theta_{i}" type="hinge" axis="0 0 1" armature="{_num(rotor[i])}"
             damping="{_num(damping[i])}"/>
      <inertial pos="{_vec([r1[i], 0, 0])}" mass="{_num(m1[i])}"
                diaginertia="{_rod_inertia(i1[i])}"/>
      <geom type="capsule" fromto="0 0 0 {_vec([l1[i], 0, 0])}" size="{_num(radius)}"
            rgba="0.2 0.4 0.8 1"/>
      <body name="distal_{i}" pos="{_vec([l1[i], 0, 0])}">
        <joint name="elbow_{i}" type="hinge" axis="0 0 1"/>
        <inertial pos="{_vec([r2[i], 0, 0])}" mass="{_num(m2[i])}"
                  diaginertia="{_rod_inertia(i2[i])}"/>
        <geom type="capsule" fromto="0 0 0 {_vec([l2[i], 0, 0])}" size="{_num(radius)}"
              rgba="0.8 0.5 0.2 1"/>
        <site name="tip_{i}" pos="{_vec([l2[i], 0, 0])}"/>
      </body>
    </body>""")
    platform_sites = "".join(
        f'\n      <site name="platform_{i}" pos="{_vec([*platform[i], 0.0])}"/>' for i in range(3)
    )
    platform_geoms = "".join(
        f'\n      <geom type="capsule" fromto="{_vec([*platform[i], 0.0, *platform[(i + 1) % 3], 0.0])}"'
        f' size="{_num(radius)}" rgba="0.3 0.7 0.3 1"/>'
        for i in range(3)
    )
    equality = "".join(
        f'\n    <connect name="closure_{i}" site1="tip_{i}" site2="platform_{i}"'
        f' solref="{_vec(solref)}" solimp="{_vec(constraint_solimp)}"/>'
        for i in range(3)
    )
    motors = "".join(
        f'\n    <motor name="motor_{i}" joint="theta_{i}" gear="1"/>' for i in range(3)
    )
    return f"""<mujoco model="rrr3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_num(timestep)}" integrator="{integrator}" gravity="{_vec([*gravity, 0.0])}"
          solver="Newton" jacobian="dense" iterations="{int(solver_iterations)}"
          ls_iterations="{int(solver_iterations)}" tolerance="{_num(solver_tolerance)}">
    <flag contact="disable" refsafe="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>{"".join(chains)}
    <body name="platform">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="phi" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{_num(platform_mass)}"
                diaginertia="{_vec([platform_inertia / 2, platform_inertia / 2, platform_inertia])}"/>{platform_geoms}{platform_sites}
    </body>
  </worldbody>
  <equality>{equality}
  </equality>
  <actuator>{motors}
  </actuator>
  <keyframe>
    <key name="initial" qpos="{_vec(qpos_from_state(q))}" qvel="{_vec(qvel_from_rate(qdot))}"/>
  </keyframe>
</mujoco>
"""
