"""IO layer: export of a configured 3RRR to MuJoCo's MJCF, for cross-checking the full model.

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

MuJoCo's equality constraints are soft: the solver drives the constraint
acceleration towards `aref = -b Jv - k r` (a spring-damper of time constant
`timeconst`) with impedance `d`, leaking a fraction `1 - d` of the free
acceleration. With RK4 at timestep 1e-4 s on canonical-1 (see
`tests/test_mujoco.py`) the difference from the rigid model grows as
`timeconst^2` above about 2 timesteps and grows again below, where RK4 no longer
resolves the constraint's own fast mode (it goes unstable under about 0.4
timestep); `d` is best at MuJoCo's largest value, 0.9999. Hence the defaults:
`timeconst = 2 timestep` (MuJoCo's own refsafe floor), critical damping, constant
`d = 0.9999`. The solver settings matter not: with equality constraints only,
Newton solves the quadratic problem in one iteration. Over 1 s of canonical-1
falling through type I and type II singularities the actuated angles then stay
within 1.5e-8 rad of `ConstrainedModel`.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from rrr3jax.kinematics.ik import REACHED, inverse_kinematics
from rrr3jax.kinematics.jacobians import distal_rate, joint_rate
from rrr3jax.robots.params import RobotParams

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
TIMECONST_PER_STEP = 2.0
"""Default constraint time constant in timesteps (see the module docstring)."""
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
_STATE_FROM_QPOS = np.zeros((9, 9))
for _i in range(3):
    _STATE_FROM_QPOS[_i, 2 * _i] = 1.0
    _STATE_FROM_QPOS[3 + _i, 2 * _i] = 1.0  # psi = theta + elbow
    _STATE_FROM_QPOS[3 + _i, 2 * _i + 1] = 1.0
_STATE_FROM_QPOS[6:, 6:] = np.eye(3)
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


@jax.jit
def _assembly(geometry, pose, pose_rate):
    ik = inverse_kinematics(geometry, pose)
    theta_rate = joint_rate(geometry, pose, ik.theta, pose_rate)
    psi_rate = distal_rate(geometry, pose, ik.theta, pose_rate)
    q = jnp.concatenate([ik.theta, ik.distal_angle, pose])
    return q, jnp.concatenate([theta_rate, psi_rate, pose_rate]), ik.status


def assembled_state(
    params: RobotParams, pose: ArrayLike, pose_rate: ArrayLike = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """`(q (9,), qdot (9,))` in `(theta, psi, X)` ordering of the configuration at a pose.

    Args:
      params: the robot; its geometry's working modes pick the chains.
      pose: (3,) platform pose (x [m], y [m], phi [rad]).
      pose_rate: (3,) platform twist `(xdot [m/s], ydot [m/s], phidot [rad/s])`.

    Raises:
      ValueError: where a platform joint is out of reach of its chain.
    """
    pose = np.asarray(pose, dtype=float)
    q, qdot, status = _assembly(params.geometry, pose, np.asarray(pose_rate, dtype=float))
    if np.any(np.asarray(status) != REACHED):
        raise ValueError(f"pose {pose} is out of reach (IK status per chain {status})")
    return np.asarray(q), np.asarray(qdot)


def _chain_xml(params: RobotParams, i: int, radius: float) -> str:
    """Proximal body hinged at `A_i`, distal body hinged at `B_i`, tip site at `C_i`."""
    g, m = params.geometry, params.inertia
    l1, l2 = float(g.proximal_length[i]), float(g.distal_length[i])
    r1, r2 = float(m.proximal_com[i]) * l1, float(m.distal_com[i]) * l2
    return f"""
    <body name="proximal_{i}" pos="{_vec([*np.asarray(g.base[i]), 0.0])}">
      <joint name="theta_{i}" type="hinge" axis="0 0 1" armature="{_num(m.rotor[i])}"
             damping="{_num(m.joint_damping[i])}"/>
      <inertial pos="{_vec([r1, 0, 0])}" mass="{_num(m.proximal_mass[i])}"
                diaginertia="{_rod_inertia(m.proximal_inertia[i])}"/>
      <geom type="capsule" fromto="0 0 0 {_vec([l1, 0, 0])}" size="{_num(radius)}"
            rgba="0.2 0.4 0.8 1"/>
      <body name="distal_{i}" pos="{_vec([l1, 0, 0])}">
        <joint name="elbow_{i}" type="hinge" axis="0 0 1"/>
        <inertial pos="{_vec([r2, 0, 0])}" mass="{_num(m.distal_mass[i])}"
                  diaginertia="{_rod_inertia(m.distal_inertia[i])}"/>
        <geom type="capsule" fromto="0 0 0 {_vec([l2, 0, 0])}" size="{_num(radius)}"
              rgba="0.8 0.5 0.2 1"/>
        <site name="tip_{i}" pos="{_vec([l2, 0, 0])}"/>
      </body>
    </body>"""


def _platform_xml(params: RobotParams, radius: float) -> str:
    """Platform on slide x, slide y, hinge z (qpos = pose), sites at `c_i`."""
    local = np.asarray(params.geometry.platform, dtype=float)
    izz = float(params.inertia.platform_inertia)
    corners = [_vec([*local[i], 0.0, *local[(i + 1) % 3], 0.0]) for i in range(3)]
    edges = "".join(
        f'\n      <geom type="capsule" fromto="{c}" size="{_num(radius)}" rgba="0.3 0.7 0.3 1"/>'
        for c in corners
    )
    sites = "".join(
        f'\n      <site name="platform_{i}" pos="{_vec([*local[i], 0.0])}"/>' for i in range(3)
    )
    # A flat plate: the in-plane principal inertias are half of izz.
    return f"""
    <body name="platform">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="phi" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{_num(params.inertia.platform_mass)}"
                diaginertia="{_vec([izz / 2, izz / 2, izz])}"/>{edges}{sites}
    </body>"""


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
      integrator: one of `INTEGRATORS`. Only "RK4" follows the rigid model closely
        (the others are first order: about 3e-4 rad after 1 s of canonical-1's fall).
      constraint_solref: solref of the loop-closure constraints, `(timeconst,
        dampratio)` [s, -] or MuJoCo's direct form `(-stiffness, -damping)`;
        default `default_solref(timestep)`. MuJoCo's refsafe flag stays on: a
        positive timeconst under `2 timestep` is raised to it.
      constraint_solimp: solimp of the loop-closure constraints (5 numbers).
      pose_rate: (3,) `(xdot, ydot, phidot)` of the keyframe [m/s, m/s, rad/s].
      solver_iterations: iterations of MuJoCo's Newton constraint solver (with
        equality constraints only its problem is quadratic: one iteration solves it).
      solver_tolerance: its tolerance.

    Returns:
      The MJCF document. qpos ordering: see the module docstring. One motor per
      actuated hinge, in chain order, `gear = 1`, no control limits: ctrl is the
      torque `tau_i` [N m]. Contacts are disabled.

    Raises:
      ValueError: for an unknown integrator, a malformed solref/solimp, or an
        unreachable `pose`.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    solref = default_solref(timestep) if constraint_solref is None else tuple(constraint_solref)
    solimp = tuple(constraint_solimp)
    if len(solref) != 2 or len(solimp) != 5:
        raise ValueError(
            "constraint_solref needs 2 numbers and constraint_solimp 5 "
            f"(MuJoCo's formats), got {solref} and {solimp}"
        )
    q, qdot = assembled_state(params, pose, pose_rate)
    lengths = np.concatenate([params.geometry.proximal_length, params.geometry.distal_length])
    radius = 0.01 * float(np.max(lengths))  # drawing only: geoms carry no mass, no contact
    chains = "".join(_chain_xml(params, i, radius) for i in range(3))
    equality = "".join(
        f'\n    <connect name="closure_{i}" site1="tip_{i}" site2="platform_{i}"'
        f' solref="{_vec(solref)}" solimp="{_vec(solimp)}"/>'
        for i in range(3)
    )
    motors = "".join(
        f'\n    <motor name="motor_{i}" joint="theta_{i}" gear="1"/>' for i in range(3)
    )
    gravity = _vec([*np.asarray(params.gravity, dtype=float), 0.0])
    iterations = int(solver_iterations)
    return f"""<mujoco model="rrr3">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{_num(timestep)}" integrator="{integrator}" gravity="{gravity}"
          solver="Newton" jacobian="dense" iterations="{iterations}"
          ls_iterations="{iterations}" tolerance="{_num(solver_tolerance)}">
    <flag contact="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" mass="0"/>
  </default>
  <worldbody>{chains}{_platform_xml(params, radius)}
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
