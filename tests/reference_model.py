"""Independent reference model of the planar 3RRR closed-chain dynamics (NumPy/SciPy).

This module is a test oracle for `rrr3jax`: it never imports it and is written
in other coordinates, so that agreement between the two means something.

Coordinates: relative joint angles plus the platform pose, 9 in all,

    q = (theta_0, theta_1, theta_2, elbow_0, elbow_1, elbow_2, x, y, phi),

with `theta_i` the absolute angle of the proximal link `A_i -> B_i` and
`elbow_i` the angle of the distal link `B_i -> C_i` relative to the proximal
link (absolute distal angle `psi_i = theta_i + elbow_i`). Each chain must meet
the platform, 6 loop-closure equations

    Phi_i(q) = A_i + l1_i u(theta_i) + l2_i u(psi_i) - (p + R(phi) c_i) = 0.

The mass matrix is assembled from body Jacobians, `M = sum m Jv^T Jv + J Jw^T Jw`
(rotors, proximal links, distal links, platform), and the velocity-product
vector from the analytic bias acceleration of each centre of mass: a point at
`a l1 u(theta) + b l2 u(psi)` of a chain accelerates as `Jv qdd - a l1 thetadot^2
u(theta) - b l2 psidot^2 u(psi)`, so `h = sum m Jv^T (Jvdot qd)` exactly, with no
finite differences. Angular velocities are linear in `qd` with constant
coefficients (planar), so they add nothing to `h`.

The index-reduced DAE is solved for `(qdd, lambda)` at every time,

    [M      Phi_q^T] [qdd]   [Q - h                                    ]
    [Phi_q  0      ] [lam] = [-Phidot_q qd - 2 alpha Phidot - beta^2 Phi],

and integrated with `scipy.integrate.solve_ivp` (DOP853, rtol = atol = 1e-12 by
default). Baumgarte stabilization (alpha, beta) is optional and off by default:
at this tolerance the drift stays far below a nanometre over a second.

Relative coordinates make the type I (serial) singularities harmless: when a
chain is stretched or folded its own 2x2 block of `Phi_q` loses rank, but the
platform columns keep `Phi_q` full rank (the missing row is row i of `Jx`), as
long as several chains do not degenerate together with `Jx`. Type II (parallel)
singularities are no singularity of this DAE either, since the links carry mass.

Conventions are those of the documentation (Concepts, conventions and units): pose `X = (x, y, phi)`
ordered linear part first, elbow sign `+1` where `cross(C_i - A_i, B_i - A_i) > 0`
(that is where `sin(elbow_i) < 0`), `V = -sum m g . r_com`.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

THETA = slice(0, 3)  # absolute actuated angles theta_i [rad]
ELBOW = slice(3, 6)  # distal angle relative to the proximal link [rad]
POSE = slice(6, 9)  # platform pose (x, y, phi) [m, m, rad]
N_COORDINATES = 9
N_CONSTRAINTS = 6
_CHAIN = np.arange(3)

TorqueFn = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


def _unit(angle):
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


def _perp(v):
    """Rotates planar vectors (..., 2) by +90 degrees: `z x v`."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _cross(a, b):
    """z component of the cross product of planar vectors (..., 2)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _per_chain(value, name):
    array = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array}")
    return array


@dataclasses.dataclass(frozen=True)
class ReferenceRobot:
    """Parameters of one planar 3RRR (SI units, plain NumPy arrays).

    Attributes:
      base: (3, 2) actuated base joints `A_i`, world frame [m].
      platform: (3, 2) platform joints `c_i`, platform frame [m].
      proximal_length: (3,) `l1_i` [m].
      distal_length: (3,) `l2_i` [m].
      working_modes: (3,) elbow signs used by `assemble` by default [-].
      rotor: (3,) actuator inertia about `A_i` [kg m^2].
      proximal_mass, distal_mass: (3,) link masses [kg].
      platform_mass: platform mass, centre of mass at `p` [kg].
      platform_inertia: platform inertia about z through `p` [kg m^2].
      joint_damping: (3,) viscous friction at the actuated joints [N m s / rad].
      gravity: (2,) gravity acceleration [m / s^2].
      proximal_com, distal_com: (3,) centre of mass as a fraction of the link
        length from its first joint; default 0.5 [-].
      proximal_inertia, distal_inertia: (3,) inertia about z through the centre
        of mass; default `m L^2 / 12` [kg m^2].
    """

    base: np.ndarray
    platform: np.ndarray
    proximal_length: np.ndarray
    distal_length: np.ndarray
    working_modes: np.ndarray = (1.0, 1.0, 1.0)
    rotor: np.ndarray = (0.0, 0.0, 0.0)
    proximal_mass: np.ndarray = (0.0, 0.0, 0.0)
    distal_mass: np.ndarray = (0.0, 0.0, 0.0)
    platform_mass: float = 0.0
    platform_inertia: float = 0.0
    joint_damping: np.ndarray = (0.0, 0.0, 0.0)
    gravity: np.ndarray = (0.0, -9.81)
    proximal_com: np.ndarray = (0.5, 0.5, 0.5)
    distal_com: np.ndarray = (0.5, 0.5, 0.5)
    proximal_inertia: np.ndarray | None = None
    distal_inertia: np.ndarray | None = None

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        for name in ("base", "platform"):
            array = np.asarray(getattr(self, name), dtype=float)
            if array.shape != (3, 2):
                raise ValueError(f"{name} must have shape (3, 2), got {array.shape}")
            put(name, array.copy())
        gravity = np.asarray(self.gravity, dtype=float)
        if gravity.shape != (2,):
            raise ValueError(f"gravity must have shape (2,), got {gravity.shape}")
        put("gravity", gravity.copy())
        for name in (
            "proximal_length",
            "distal_length",
            "working_modes",
            "rotor",
            "proximal_mass",
            "distal_mass",
            "joint_damping",
            "proximal_com",
            "distal_com",
        ):
            put(name, _per_chain(getattr(self, name), name))
        if np.any(self.proximal_length <= 0) or np.any(self.distal_length <= 0):
            raise ValueError("link lengths must be positive")
        for name, mass, length in (
            ("proximal_inertia", self.proximal_mass, self.proximal_length),
            ("distal_inertia", self.distal_mass, self.distal_length),
        ):
            value = getattr(self, name)
            put(name, mass * length**2 / 12.0 if value is None else _per_chain(value, name))
        put("platform_mass", float(self.platform_mass))
        put("platform_inertia", float(self.platform_inertia))

    @classmethod
    def from_toml(cls, path: str | Path) -> ReferenceRobot:
        """Reads a robot in the project's configuration format (canonical-1.toml)."""
        with open(path, "rb") as file:
            config = tomllib.load(file)
        geometry = config["geometry"]
        inertia = config.get("inertia", {})
        environment = config.get("environment", {})
        optional = {
            key: inertia[key]
            for key in ("proximal_com", "distal_com", "proximal_inertia", "distal_inertia")
            if key in inertia
        }
        return cls(
            base=geometry["base"],
            platform=geometry["platform"],
            proximal_length=geometry["proximal"],
            distal_length=geometry["distal"],
            working_modes=geometry.get("working_modes", (1.0, 1.0, 1.0)),
            rotor=inertia.get("rotor", 0.0),
            proximal_mass=inertia.get("proximal_mass", 0.0),
            distal_mass=inertia.get("distal_mass", 0.0),
            platform_mass=inertia.get("platform_mass", 0.0),
            platform_inertia=inertia.get("platform_inertia", 0.0),
            joint_damping=inertia.get("joint_damping", 0.0),
            gravity=environment.get("gravity", (0.0, -9.81)),
            **optional,
        )


def read_initial_state(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Returns the `[initial]` pose (3,) and pose rate (3,) of a configuration file."""
    with open(path, "rb") as file:
        initial = tomllib.load(file).get("initial", {})
    if "pose" not in initial:
        raise ValueError(f"{path} has no [initial] pose")
    pose = np.asarray(initial["pose"], dtype=float)
    rate = np.asarray(initial.get("velocity", (0.0, 0.0, 0.0)), dtype=float)
    return pose, rate


# --- Kinematics of points -----------------------------------------------------------------


def _chain_point(robot, q, qd, along_proximal, along_distal):
    """A point `A_i + a l1 u(theta_i) + b l2 u(psi_i)` of each chain.

    Returns its position (3, 2), Jacobian `d r / d q` (3, 2, 9) and bias
    acceleration `Jvdot qd` (3, 2).
    """
    theta, elbow = q[THETA], q[ELBOW]
    psi = theta + elbow
    u_proximal, u_distal = _unit(theta), _unit(psi)
    arm_proximal = (along_proximal * robot.proximal_length)[:, None]
    arm_distal = (along_distal * robot.distal_length)[:, None]
    position = robot.base + arm_proximal * u_proximal + arm_distal * u_distal
    jacobian = np.zeros((3, 2, N_COORDINATES))
    jacobian[_CHAIN, :, _CHAIN] = arm_proximal * _perp(u_proximal) + arm_distal * _perp(u_distal)
    jacobian[_CHAIN, :, 3 + _CHAIN] = arm_distal * _perp(u_distal)
    if qd is None:
        return position, jacobian, None
    thetadot = qd[THETA]
    psidot = thetadot + qd[ELBOW]
    bias = -(
        arm_proximal * thetadot[:, None] ** 2 * u_proximal
        + arm_distal * psidot[:, None] ** 2 * u_distal
    )
    return position, jacobian, bias


def _platform_points(q, qd, local):
    """Points `p + R(phi) c` of the platform, `local` (k, 2) in its frame.

    Returns positions (k, 2), Jacobians (k, 2, 9) and bias accelerations (k, 2).
    """
    phi = q[8]
    rotation = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    arm = local @ rotation.T
    position = q[6:8] + arm
    jacobian = np.zeros((len(local), 2, N_COORDINATES))
    jacobian[:, 0, 6] = 1.0
    jacobian[:, 1, 7] = 1.0
    jacobian[:, :, 8] = _perp(arm)
    bias = None if qd is None else -(qd[8] ** 2) * arm
    return position, jacobian, bias


def joint_positions(robot: ReferenceRobot, q: np.ndarray) -> dict[str, np.ndarray]:
    """Returns `A`, `B`, `C_chain` (C_i reached along chain i) and `C_platform`, each (3, 2) [m]."""
    elbows, _, _ = _chain_point(robot, q, None, 1.0, 0.0)
    chain_ends, _, _ = _chain_point(robot, q, None, 1.0, 1.0)
    platform_joints, _, _ = _platform_points(q, None, robot.platform)
    return {"A": robot.base, "B": elbows, "C_chain": chain_ends, "C_platform": platform_joints}


def constraints(robot: ReferenceRobot, q: np.ndarray) -> np.ndarray:
    """Loop closure `Phi(q)` (6,): chain end minus platform joint, chain by chain [m]."""
    joints = joint_positions(robot, q)
    return (joints["C_chain"] - joints["C_platform"]).reshape(-1)


def constraint_terms(robot, q, qd):
    """Returns `Phi` (6,), `Phi_q` (6, 9) and `Phidot_q qd` (6,)."""
    chain_end, chain_jacobian, chain_bias = _chain_point(robot, q, qd, 1.0, 1.0)
    joint, joint_jacobian, joint_bias = _platform_points(q, qd, robot.platform)
    phi = (chain_end - joint).reshape(-1)
    phi_q = (chain_jacobian - joint_jacobian).reshape(N_CONSTRAINTS, N_COORDINATES)
    return phi, phi_q, (chain_bias - joint_bias).reshape(-1)


# --- Rigid bodies --------------------------------------------------------------------------


def _bodies(robot, q, qd):
    """Stacks the 10 rigid bodies: 3 rotors, 3 proximal links, 3 distal links, the platform.

    Returns masses (10,), inertias about the centres of mass (10,), centre of
    mass positions (10, 2), linear Jacobians (10, 2, 9), angular Jacobians
    (10, 9) and bias accelerations of the centres of mass (10, 2).
    """
    zeros = np.zeros(3)
    proximal = _chain_point(robot, q, qd, robot.proximal_com, zeros)
    distal = _chain_point(robot, q, qd, np.ones(3), robot.distal_com)
    platform = _platform_points(q, qd, np.zeros((1, 2)))
    rotor_position = robot.base, np.zeros((3, 2, N_COORDINATES)), np.zeros((3, 2))
    parts = (rotor_position, proximal, distal, platform)
    position = np.concatenate([part[0] for part in parts])
    linear = np.concatenate([part[1] for part in parts])
    bias = None if qd is None else np.concatenate([part[2] for part in parts])

    angular = np.zeros((10, N_COORDINATES))
    angular[_CHAIN, _CHAIN] = 1.0  # rotor turns with theta_i
    angular[3 + _CHAIN, _CHAIN] = 1.0  # proximal link: omega = thetadot_i
    angular[6 + _CHAIN, _CHAIN] = 1.0  # distal link: omega = thetadot_i + elbowdot_i
    angular[6 + _CHAIN, 3 + _CHAIN] = 1.0
    angular[9, 8] = 1.0  # platform: omega = phidot
    mass = np.concatenate([zeros, robot.proximal_mass, robot.distal_mass, [robot.platform_mass]])
    inertia = np.concatenate(
        [robot.rotor, robot.proximal_inertia, robot.distal_inertia, [robot.platform_inertia]]
    )
    return mass, inertia, position, linear, angular, bias


def mass_matrix(robot: ReferenceRobot, q: np.ndarray) -> np.ndarray:
    """Mass matrix `M(q)` (9, 9) in the relative coordinates [kg, kg m, kg m^2]."""
    mass, inertia, _, linear, angular, _ = _bodies(robot, q, None)
    return np.einsum("b,bki,bkj->ij", mass, linear, linear) + np.einsum(
        "b,bi,bj->ij", inertia, angular, angular
    )


def velocity_product(robot: ReferenceRobot, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal terms `h(q, qd) = sum m Jv^T (Jvdot qd)` (9,)."""
    mass, _, _, linear, _, bias = _bodies(robot, q, qd)
    return np.einsum("b,bki,bk->i", mass, linear, bias)


def gravity_force(robot: ReferenceRobot, q: np.ndarray) -> np.ndarray:
    """Generalized gravity force `sum m Jv^T g` (9,)."""
    mass, _, _, linear, _, _ = _bodies(robot, q, None)
    return np.einsum("b,bki,k->i", mass, linear, robot.gravity)


def energy(robot: ReferenceRobot, q: np.ndarray, qd: np.ndarray) -> float:
    """Total energy `T + V` [J], `V = -sum m g . r_com` (zero level through the origin)."""
    mass, _, position, _, _, _ = _bodies(robot, q, None)
    kinetic = 0.5 * qd @ mass_matrix(robot, q) @ qd
    potential = -np.sum(mass * (position @ robot.gravity))
    return float(kinetic + potential)


def accelerations(
    robot: ReferenceRobot,
    q: np.ndarray,
    qd: np.ndarray,
    tau: np.ndarray,
    stabilization: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Solves the index-reduced DAE for `qdd` (9,) and the multipliers (6,).

    Args:
      tau: (3,) actuator torques at `A_i` [N m]; damping is added here.
      stabilization: Baumgarte `(alpha, beta)` [1/s], or None for none.

    Returns:
      `qdd` and `lam`, with `Phi_q^T lam` the constraint force on the coordinates.
    """
    phi, phi_q, phidot_q_qd = constraint_terms(robot, q, qd)
    force = gravity_force(robot, q) - velocity_product(robot, q, qd)
    force[THETA] += tau - robot.joint_damping * qd[THETA]
    rhs_constraint = -phidot_q_qd
    if stabilization is not None:
        alpha, beta = stabilization
        rhs_constraint = rhs_constraint - 2.0 * alpha * (phi_q @ qd) - beta**2 * phi
    system = np.zeros((N_COORDINATES + N_CONSTRAINTS,) * 2)
    system[:N_COORDINATES, :N_COORDINATES] = mass_matrix(robot, q)
    system[:N_COORDINATES, N_COORDINATES:] = phi_q.T
    system[N_COORDINATES:, :N_COORDINATES] = phi_q
    solution = np.linalg.solve(system, np.concatenate([force, rhs_constraint]))
    return solution[:N_COORDINATES], -solution[N_COORDINATES:]


# --- Assembly, velocity kinematics, singularities -------------------------------------------


def assemble(robot: ReferenceRobot, pose, working_modes=None) -> np.ndarray:
    """Closed-form inverse kinematics: the coordinates `q` (9,) of a pose.

    Args:
      pose: (3,) platform pose `(x, y, phi)` [m, m, rad].
      working_modes: (3,) elbow signs, +1 where `cross(C_i - A_i, B_i - A_i) > 0`;
        default `robot.working_modes`.

    Raises:
      ValueError: where a platform joint is out of reach of its chain.
    """
    pose = np.asarray(pose, dtype=float)
    modes = robot.working_modes if working_modes is None else _per_chain(working_modes, "modes")
    q = np.zeros(N_COORDINATES)
    q[POSE] = pose
    joints, _, _ = _platform_points(q, None, robot.platform)
    reach = joints - robot.base
    distance = np.linalg.norm(reach, axis=1)
    l1, l2 = robot.proximal_length, robot.distal_length
    cos_spread = (l1**2 + distance**2 - l2**2) / (2.0 * l1 * distance)
    if np.any(np.abs(cos_spread) > 1.0):
        raise ValueError(f"pose {pose} is out of reach (cos of the spread {cos_spread})")
    # The proximal link turns away from A->C by +spread for mode +1 (cross > 0).
    theta = np.arctan2(reach[:, 1], reach[:, 0]) + modes * np.arccos(cos_spread)
    elbow_point = robot.base + l1[:, None] * _unit(theta)
    distal = joints - elbow_point
    psi = np.arctan2(distal[:, 1], distal[:, 0])
    q[THETA] = theta
    q[ELBOW] = np.angle(np.exp(1j * (psi - theta)))
    return q


def velocities(robot: ReferenceRobot, q: np.ndarray, pose_rate) -> np.ndarray:
    """Joint rates `qd` (9,) that keep the loops closed for a platform twist.

    Args:
      pose_rate: (3,) `(xdot, ydot, phidot)` [m/s, m/s, rad/s].

    Raises:
      ValueError: at a type I singularity, where the chain rates are not unique.
    """
    _, phi_q, _ = constraint_terms(robot, q, np.zeros(N_COORDINATES))
    qd = np.zeros(N_COORDINATES)
    qd[POSE] = pose_rate
    for i in range(3):
        rows = slice(2 * i, 2 * i + 2)
        block = phi_q[rows][:, [i, 3 + i]]
        if abs(np.linalg.det(block)) < 1e-12:
            raise ValueError(f"chain {i} is at a type I singularity: joint rates are not unique")
        qd[[i, 3 + i]] = np.linalg.solve(block, -phi_q[rows, 6:] @ qd[POSE])
    return qd


def reciprocal_jacobians(robot: ReferenceRobot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`Jq` (3,) diagonal and `Jx` (3, 3) of `Jx Xdot = Jq thetadot`, Xdot = (xdot, ydot, phidot).

    Row i of `Jx` is `[n_ix, n_iy, ((C_i - p) x n_i)_z]` and `Jq_ii = ((B_i - A_i) x n_i)_z`,
    with `n_i = (C_i - B_i) / l2_i` taken along the chain.
    """
    joints = joint_positions(robot, q)
    along = (joints["C_chain"] - joints["B"]) / robot.distal_length[:, None]
    jq = _cross(joints["B"] - joints["A"], along)
    jx = np.column_stack([along, _cross(joints["C_platform"] - q[6:8], along)])
    return jq, jx


def det_jq(robot: ReferenceRobot, q: np.ndarray) -> float:
    """Type I indicator `det Jq = prod_i ((B_i - A_i) x n_i)_z` [m^3]."""
    return float(np.prod(reciprocal_jacobians(robot, q)[0]))


def det_jx(robot: ReferenceRobot, q: np.ndarray) -> float:
    """Type II indicator `det Jx` [m]."""
    return float(np.linalg.det(reciprocal_jacobians(robot, q)[1]))


def working_modes(robot: ReferenceRobot, q: np.ndarray) -> np.ndarray:
    """Current elbow signs (3,): sign of `cross(C_i - A_i, B_i - A_i)`."""
    joints = joint_positions(robot, q)
    return np.sign(_cross(joints["C_chain"] - joints["A"], joints["B"] - joints["A"]))


# --- Simulation ------------------------------------------------------------------------------


def _zero_torque(t, theta, thetadot):
    return np.zeros(3)


def simulate(
    robot: ReferenceRobot,
    q0: np.ndarray,
    qd0: np.ndarray,
    t_eval,
    torque: TorqueFn | None = None,
    *,
    stabilization: tuple[float, float] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> dict[str, np.ndarray]:
    """Integrates the closed-chain dynamics with `solve_ivp` (DOP853).

    The state carries two extra integrals: the actuator work `int tau . thetadot dt`
    and the damping loss `int c thetadot^2 dt`, so that `E(t) - E(0) = work - loss`.
    Sign changes of each chain's `Jq_ii` (type I) and of `det Jx` (type II) are
    located as solver events.

    Args:
      q0, qd0: (9,) initial coordinates and rates (see `assemble`, `velocities`).
      t_eval: (N,) increasing output times, starting at the initial time [s].
      torque: `torque(t, theta (3,), thetadot (3,)) -> (3,)` [N m]; default zero.
      stabilization: Baumgarte `(alpha, beta)` [1/s], default None (none).

    Returns:
      A dict of arrays: `t` (N,), `q`, `qd` (N, 9), `theta`, `thetadot` (N, 3)
      absolute actuated angles and rates, `pose`, `pose_rate` (N, 3), `torque`
      (N, 3), `energy` (N,) `T + V` [J], `actuator_work`, `damping_loss` (N,) [J],
      `constraint_error` (N,) max |Phi| [m], `det_jq`, `det_jx` (N,),
      `working_modes` (N, 3), `type_i_times` (a list of 3 arrays, one a chain) and
      `type_ii_times` [s].
    """
    torque = _zero_torque if torque is None else torque
    t_eval = np.asarray(t_eval, dtype=float)

    def rhs(t, state):
        q, qd = state[:N_COORDINATES], state[N_COORDINATES : 2 * N_COORDINATES]
        tau = np.asarray(torque(t, q[THETA], qd[THETA]), dtype=float)
        qdd, _ = accelerations(robot, q, qd, tau, stabilization)
        power = tau @ qd[THETA]
        loss = robot.joint_damping @ qd[THETA] ** 2
        return np.concatenate([qd, qdd, [power, loss]])

    def type_i_event(chain):
        return lambda t, state: reciprocal_jacobians(robot, state[:N_COORDINATES])[0][chain]

    events = [type_i_event(i) for i in range(3)]
    events.append(lambda t, state: det_jx(robot, state[:N_COORDINATES]))
    state0 = np.concatenate([q0, qd0, [0.0, 0.0]])
    result = solve_ivp(
        rhs,
        (t_eval[0], t_eval[-1]),
        state0,
        method="DOP853",
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
        events=events,
    )
    if not result.success:
        raise RuntimeError(f"solve_ivp failed: {result.message}")

    q, qd = result.y[:N_COORDINATES].T, result.y[N_COORDINATES : 2 * N_COORDINATES].T
    samples = list(zip(result.t, q, qd, strict=True))
    jacobians = [reciprocal_jacobians(robot, qi) for _, qi, _ in samples]
    return {
        "t": result.t,
        "q": q,
        "qd": qd,
        "theta": q[:, THETA],
        "thetadot": qd[:, THETA],
        "pose": q[:, POSE],
        "pose_rate": qd[:, POSE],
        "torque": np.array([torque(t, qi[THETA], qdi[THETA]) for t, qi, qdi in samples]),
        "energy": np.array([energy(robot, qi, qdi) for _, qi, qdi in samples]),
        "actuator_work": result.y[-2],
        "damping_loss": result.y[-1],
        "constraint_error": np.array([np.max(np.abs(constraints(robot, qi))) for qi in q]),
        "det_jq": np.array([np.prod(jq) for jq, _ in jacobians]),
        "det_jx": np.array([np.linalg.det(jx) for _, jx in jacobians]),
        "working_modes": np.array([working_modes(robot, qi) for qi in q]),
        "type_i_times": list(result.t_events[:3]),
        "type_ii_times": result.t_events[3],
        "nfev": result.nfev,
    }
