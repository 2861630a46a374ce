"""The other simulators of the benchmark, on the scenario of `common`.

- MuJoCo: the MJCF that `rrr3jax.io.mjcf.export_mjcf` writes (RK4, soft `connect`
  loop closures with the exporter's defaults for the timestep), with its three
  torque motors replaced by position actuators `<position kp="20" kv="2">`, i.e.
  `tau = kp (ctrl - theta) - kv thetadot` evaluated at every RK4 stage, the
  control being the set point. Stepped with `mujoco.rollout` (one thread per
  MjData given; nthread = 2), in chunks of at most `MUJOCO_CHUNK` robots so the
  per-step state output stays small.
- NumPy: the task-space model (the equations of `rrr3jax.dynamics.reduced`,
  ported) with a fixed-step RK4 in a Python loop, either one
  robot at a time (`numpy_loop`) or vectorized over the batch (`numpy_vectorized`);
  and `tests/reference_model.py`'s accelerations (9 coordinates, a 15x15 solve)
  with the same fixed-step RK4 (`numpy_reference_rk4`).
- SciPy: `solve_ivp` (RK45, rtol 1e-8, atol 1e-10) on the reference model.
"""

from __future__ import annotations

import sys

import mujoco
import numpy as np
from common import KD, KP, REPO, ROBOT
from mujoco import rollout as mj_rollout
from scipy.integrate import solve_ivp

from rrr3jax import robots

sys.path.insert(0, str(REPO / "tests"))
import reference_model  # noqa: E402

MUJOCO_CHUNK = 2048
ACTUATED = [0, 2, 4]  # qpos indices of theta_i


# --- MuJoCo ---------------------------------------------------------------------------------


def mujoco_xml(params, home, timestep: float, kp: float = KP, kd: float = KD) -> str:
    """The exported MJCF with PD position actuators in place of the motors."""
    from rrr3jax.io import mjcf

    xml = mjcf.export_mjcf(params, np.asarray(home, float), timestep=timestep, integrator="RK4")
    for i in range(3):
        motor = f'<motor name="motor_{i}" joint="theta_{i}" gear="1"/>'
        if motor not in xml:
            raise RuntimeError(f"export_mjcf changed: {motor} not found")
        xml = xml.replace(motor, f'<position name="pd_{i}" joint="theta_{i}" kp="{kp}" kv="{kd}"/>')
    return xml


class Mujoco:
    """MuJoCo rollouts of the scenario: `final_theta`, `trajectory`, `losses`."""

    STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def __init__(self, params, home, timestep: float, nthread: int = 2):
        self.xml = mujoco_xml(params, home, timestep)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, data, self.model.key("initial").id)
        mujoco.mj_forward(self.model, data)
        self.initial = np.zeros(mujoco.mj_stateSize(self.model, self.STATE))
        mujoco.mj_getState(self.model, data, self.initial, self.STATE)
        self.nthread = nthread
        self.datas = [mujoco.MjData(self.model) for _ in range(max(nthread, 1))]
        self.pool = mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        self._buffer = None

    def close(self):
        self.pool.close()

    def _run(self, models, set_points: np.ndarray, num_steps: int) -> np.ndarray:
        """States (B, num_steps, nstate) of robots with set points (B, 3)."""
        batch = len(set_points)
        shape = (batch, num_steps, self.initial.size)
        if self._buffer is None or self._buffer.shape != shape:
            self._buffer = np.zeros(shape)
        control = np.asarray(set_points, float)[:, None, :]
        initial = np.broadcast_to(self.initial, (batch, self.initial.size))
        self.pool.rollout(models, self.datas, initial, control, nstep=num_steps, state=self._buffer)
        return self._buffer

    def final_theta(self, set_points: np.ndarray, num_steps: int) -> np.ndarray:
        """Actuated angles (B, 3) after `num_steps` steps, in chunks of `MUJOCO_CHUNK`."""
        out = []
        for start in range(0, len(set_points), MUJOCO_CHUNK):
            chunk = set_points[start : start + MUJOCO_CHUNK]
            states = self._run(self.model, chunk, num_steps)
            out.append(states[:, -1, 1:10][:, ACTUATED].copy())
        return np.concatenate(out)

    def trajectory(self, set_point: np.ndarray, num_steps: int) -> np.ndarray:
        """Actuated angles (num_steps + 1, 3) of one robot, initial state first."""
        states = self._run(self.model, np.asarray(set_point)[None], num_steps)[0]
        theta0 = self.initial[1:10][ACTUATED]
        return np.concatenate([theta0[None], states[:, 1:10][:, ACTUATED]])

    # Finite differences over 13 parameters: kp (3), kd (3), rotor (3), proximal mass (3),
    # platform mass (1), the leaves of `rrr3jax` that `gradient_leaves` names.
    def perturbed_models(self, values: np.ndarray) -> list:
        """One MjModel per row of `values` (n, 13)."""
        models = []
        dof = [self.model.joint(f"theta_{i}").dofadr[0] for i in range(3)]
        proximal = [self.model.body(f"proximal_{i}").id for i in range(3)]
        platform = self.model.body("platform").id
        for row in values:
            m = mujoco.MjModel.from_xml_string(self.xml)
            kp, kd, rotor, mass, platform_mass = row[:3], row[3:6], row[6:9], row[9:12], row[12]
            m.actuator_gainprm[:, 0] = kp
            m.actuator_biasprm[:, 1] = -kp
            m.actuator_biasprm[:, 2] = -kd
            m.dof_armature[dof] = rotor
            m.body_mass[proximal] = mass
            m.body_mass[platform] = platform_mass
            mujoco.mj_setConst(m, mujoco.MjData(m))
            models.append(m)
        return models

    def final_states(self, models, set_point: np.ndarray, num_steps: int) -> np.ndarray:
        """Final `(theta (3), thetadot (3))` (n, 6) of one robot per model."""
        states = self._run(models, np.broadcast_to(set_point, (len(models), 3)), num_steps)
        qpos, qvel = states[:, -1, 1:10], states[:, -1, 10:19]
        return np.concatenate([qpos[:, ACTUATED], qvel[:, ACTUATED]], 1)


# --- NumPy: the task-space model --------------------------------------------------------------


class TaskNumpy:
    """The task-space model and PD in NumPy, batched over a leading axis (B, ...)."""

    def __init__(self, params, set_points: np.ndarray, kp: float = KP, kd: float = KD):
        g, i = params.geometry, params.inertia
        f = lambda a: np.asarray(a, float)  # noqa: E731
        self.base, self.platform = f(g.base), f(g.platform)
        self.l1, self.l2, self.mode = f(g.proximal_length), f(g.distal_length), f(g.working_modes)
        r1, r2 = f(i.proximal_com) * self.l1, f(i.distal_com) * self.l2
        self.a = (
            f(i.rotor)
            + f(i.proximal_inertia)
            + f(i.proximal_mass) * r1**2
            + f(i.distal_mass) * self.l1**2
        )
        self.b = f(i.distal_inertia) + f(i.distal_mass) * r2**2
        self.c = f(i.distal_mass) * self.l1 * r2
        self.pm = f(i.proximal_mass) * r1 + f(i.distal_mass) * self.l1
        self.dm = f(i.distal_mass) * r2
        self.damping = f(i.joint_damping)
        self.gravity = f(params.gravity)
        self.mp, self.izz = float(i.platform_mass), float(i.platform_inertia)
        to_center = self.base.mean(0) - self.base
        self.center = np.arctan2(to_center[:, 1], to_center[:, 0])
        self.set_points = np.asarray(set_points, float)  # (B, 3)
        self.kp, self.kd = kp, kd

    def theta(self, pose: np.ndarray) -> np.ndarray:
        """Actuated angles (B, 3) of poses (B, 3), on rrr3jax's branch."""
        return self._ik(pose)[-1]

    def _ik(self, pose):
        x, y, phi = pose[:, :1], pose[:, 1:2], pose[:, 2:3]
        c, s = np.cos(phi), np.sin(phi)
        ox = c * self.platform[:, 0] - s * self.platform[:, 1]
        oy = s * self.platform[:, 0] + c * self.platform[:, 1]
        dx, dy = x + ox - self.base[:, 0], y + oy - self.base[:, 1]
        reach = np.sqrt(dx * dx + dy * dy)
        cos_g = (self.l1**2 + reach**2 - self.l2**2) / (2.0 * self.l1 * reach)
        sin_g = np.sqrt(np.maximum(1.0 - cos_g**2, 0.0))
        cos_g = np.clip(cos_g, -1.0, 1.0)
        ct = (dx * cos_g - self.mode * dy * sin_g) / reach
        st = (dy * cos_g + self.mode * dx * sin_g) / reach
        ux, uy = (dx - self.l1 * ct) / self.l2, (dy - self.l1 * st) / self.l2
        heading = np.arctan2(dy, dx)
        shift = 2.0 * np.pi * np.round((self.center - heading) / (2.0 * np.pi))
        theta = heading + shift + self.mode * np.arctan2(sin_g, cos_g)
        return ox, oy, ct, st, ux, uy, theta

    def acceleration(self, pose: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """Pose accelerations (B, 3) of the closed loop."""
        ox, oy, ct, st, ux, uy, theta = self._ik(pose)
        l1, l2 = self.l1, self.l2
        k00, k10, k01, k11 = -l1 * st, l1 * ct, -l2 * uy, l2 * ux
        det = k00 * k11 - k01 * k10
        g0 = np.stack([k11, -k01, -(k11 * oy + k01 * ox)], -1) / det[..., None]  # (B, 3, 3)
        g1 = np.stack([-k10, k00, k10 * oy + k00 * ox], -1) / det[..., None]
        theta_rate = np.einsum("bca,ba->bc", g0, rate)
        psi_rate = np.einsum("bca,ba->bc", g1, rate)
        phid2 = rate[:, 2:3] ** 2
        bias_x = -l1 * ct * theta_rate**2 - l2 * ux * psi_rate**2 + ox * phid2
        bias_y = -l1 * st * theta_rate**2 - l2 * uy * psi_rate**2 + oy * phid2
        gamma_t = -(k11 * bias_x - k01 * bias_y) / det
        gamma_p = -(-k10 * bias_x + k00 * bias_y) / det
        coupling = self.c * (ct * ux + st * uy)
        s = self.c * (st * ux - ct * uy)
        gx, gy = self.gravity
        free_t = self.pm * (-st * gx + ct * gy) - self.damping * theta_rate - s * psi_rate**2
        free_p = self.dm * (-uy * gx + ux * gy) + s * theta_rate**2
        rhs_t = free_t - (self.a * gamma_t + coupling * gamma_p)
        rhs_p = free_p - (coupling * gamma_t + self.b * gamma_p)
        tau = self.kp * (self.set_points - theta) - self.kd * theta_rate
        mg0 = self.a[..., None] * g0 + coupling[..., None] * g1
        mg1 = coupling[..., None] * g0 + self.b[..., None] * g1
        mass = np.einsum("bca,bcd->bad", mg0, g0) + np.einsum("bca,bcd->bad", mg1, g1)
        mass += np.diag([self.mp, self.mp, self.izz])
        rhs = np.einsum("bca,bc->ba", g0, rhs_t + tau) + np.einsum("bca,bc->ba", g1, rhs_p)
        rhs += self.mp * np.array([gx, gy, 0.0])
        return np.linalg.solve(mass, rhs[..., None])[..., 0]


def rk4(field, state: np.ndarray, dt: float, num_steps: int, save: bool = False):
    """Fixed-step RK4 of `d state/dt = field(state)`; the final state, or all (num_steps + 1)."""
    states = [state] if save else None
    for _ in range(num_steps):
        k1 = field(state)
        k2 = field(state + 0.5 * dt * k1)
        k3 = field(state + 0.5 * dt * k2)
        k4 = field(state + dt * k3)
        state = state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if save:
            states.append(state)
    return np.stack(states) if save else state


def task_numpy_run(model: TaskNumpy, home, dt: float, num_steps: int, save: bool = False):
    """RK4 of the NumPy task model for the batch of `model` (all robots at once)."""
    batch = len(model.set_points)

    def field(state):
        pose, rate = state[:, :3], state[:, 3:]
        return np.concatenate([rate, model.acceleration(pose, rate)], 1)

    state = np.concatenate([np.broadcast_to(home, (batch, 3)), np.zeros((batch, 3))], 1)
    return rk4(field, state, dt, num_steps, save)


def numpy_loop(params, home, set_points, dt, num_steps) -> np.ndarray:
    """Final actuated angles (B, 3), one robot at a time in a Python loop."""
    out = []
    for set_point in set_points:
        model = TaskNumpy(params, set_point[None])
        final = task_numpy_run(model, home, dt, num_steps)
        out.append(model.theta(final[:, :3])[0])
    return np.array(out)


def numpy_vectorized(params, home, set_points, dt, num_steps) -> np.ndarray:
    """Final actuated angles (B, 3), the batch as NumPy arrays."""
    model = TaskNumpy(params, set_points)
    return model.theta(task_numpy_run(model, home, dt, num_steps)[:, :3])


def numpy_trajectory(params, home, set_point, dt, num_steps) -> np.ndarray:
    """Actuated angles (num_steps + 1, 3) of one robot."""
    model = TaskNumpy(params, np.asarray(set_point)[None])
    states = task_numpy_run(model, home, dt, num_steps, save=True)[:, 0]
    return model.theta(states[:, :3])


# --- The reference model (tests/reference_model.py) -------------------------------------------


def reference_robot():
    """canonical-1 in `tests/reference_model.py`'s terms."""
    return reference_model.ReferenceRobot.from_toml(robots.path(ROBOT))


def _reference_field(robot, set_point, kp=KP, kd=KD):
    theta = reference_model.THETA

    def field(state):
        q, qd = state[:9], state[9:]
        tau = kp * (set_point - q[theta]) - kd * qd[theta]
        qdd, _ = reference_model.accelerations(robot, q, qd, tau)
        return np.concatenate([qd, qdd])

    return field


def _reference_start(robot, home, theta_home):
    """Initial coordinates and the 2 pi multiples (3,) between the reference model's
    angles and rrr3jax's (`theta_home`, rrr3jax's angles at home)."""
    q0 = reference_model.assemble(robot, np.asarray(home, float))
    offset = 2.0 * np.pi * np.round((q0[:3] - np.asarray(theta_home)) / (2.0 * np.pi))
    return np.concatenate([q0, np.zeros(9)]), offset


def reference_rk4(robot, home, theta_home, set_points, dt, num_steps, save=False):
    """Final actuated angles (B, 3) (or, with save, the angles (num_steps + 1, 3) of robot 0),
    on rrr3jax's branch."""
    state0, offset = _reference_start(robot, home, theta_home)
    out = []
    for set_point in set_points:
        field = _reference_field(robot, np.asarray(set_point, float) + offset)
        states = rk4(field, state0, dt, num_steps, save)
        if save:
            return states[:, :3] - offset
        out.append(states[:3] - offset)
    return np.array(out)


def scipy_rk45(
    robot, home, theta_home, set_points, duration, t_eval=None, rtol=1e-8, atol=1e-10, method="RK45"
):
    """`solve_ivp` of the reference model: final angles (B, 3), or the angles at `t_eval`
    of robot 0 (len(t_eval), 3); also the number of vector field evaluations per robot."""
    state0, offset = _reference_start(robot, home, theta_home)
    out, nfev = [], []
    for set_point in set_points:
        field = _reference_field(robot, np.asarray(set_point, float) + offset)
        result = solve_ivp(
            lambda t, s, f=field: f(s),
            (0.0, duration),
            state0,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_eval,
        )
        if not result.success:
            raise RuntimeError(f"solve_ivp failed: {result.message}")
        nfev.append(int(result.nfev))
        if t_eval is not None:
            return result.y[:3].T - offset, nfev
        out.append(result.y[:3, -1] - offset)
    return np.array(out), nfev
