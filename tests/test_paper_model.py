"""The paper's model (eqs. 31, 32-34) under PD control against its closed-form solution.

With the Jacobians held constant the paper's model is linear, and so is the
closed loop with the paper's PD: `z' = A z + c` for `z = (q, qdot)`. Its exact
solution is the matrix exponential of the augmented matrix `[[A, c], [0, 0]]`
(SciPy), built here from each reading's documented formula with NumPy and the
Jacobians of the independent reference model (`tests/reference_model.py`). The
model saves absolute angles and poses, `theta0 + q` and `X0 + J q`; the closed forms
are in the deviations.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model
import scipy.integrate
import scipy.linalg
from helpers import canonical_params, canonical_path, home_pose

from rrr3jax.controllers import PD, Gains, JointSetpoint
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.kinematics import inverse_kinematics, jacobian_q_diagonal, jacobian_x
from rrr3jax.simulation import InitialState, Simulation, ideal_actuation, simulate

DT = 1e-3  # [s]
NUM_STEPS = 800  # 0.8 s: the Appendix C step response is slow (time constants 1.1 s and 8.9 s)
STEP = np.full(3, 0.005)  # the paper's step reference [rad]
APPENDIX_C = (np.full(3, 0.01), np.full(3, 0.1))  # Kp [N m / rad], Kd [N m s / rad]
UNDERDAMPED = (np.array([1.0, 2.0, 0.5]), np.array([0.05, 0.02, 0.03]))
# Relative and absolute tolerance of RK4 (dt = 1 ms) against the exact solution: the
# local error is O(dt^5 |lambda|^5) with |lambda| <= 15 1/s here, far below 1e-9.
TOLERANCE = 1e-9


@functools.cache
def reference_robot():
    return reference_model.ReferenceRobot.from_toml(canonical_path())


def numpy_jacobian(pose) -> np.ndarray:
    """`J = Jx^-1 Jq` (3, 3) at `pose`, from the reference model's NumPy kinematics."""
    robot = reference_robot()
    jq, jx = reference_model.reciprocal_jacobians(robot, reference_model.assemble(robot, pose))
    return np.linalg.solve(jx, np.diag(jq))


def numpy_joint_angles(pose) -> np.ndarray:
    """`theta0` (3,) [rad] at `pose`, from the reference model's NumPy kinematics."""
    robot = reference_robot()
    return reference_model.assemble(robot, pose)[reference_model.THETA]


def closed_loop(reading: str, kp, kd, pose0) -> tuple[np.ndarray, np.ndarray]:
    """`(A (6, 6), c (6,))` of `z' = A z + c`, `z = (q, qdot)`, under
    `tau = Kp (q_d - q) - Kd qdot`, from the model's documented formula."""
    params = canonical_params()
    rotor = np.asarray(params.inertia.rotor)  # D_q (diagonal)
    mass = float(params.inertia.platform_mass)
    platform = np.array([mass, mass, float(params.inertia.platform_inertia)])  # D, planar block
    gravity = np.concatenate([mass * np.asarray(params.gravity), [0.0]])  # m_p g (force, 0)
    jac = numpy_jacobian(pose0)
    if reading == "eq31":  # D_q qdd - J^T [m_p g; 0] = tau
        gain = np.diag(1.0 / rotor)
        forcing = jac.T @ gravity / rotor
    else:  # qdd = J^-1 D^-1 (tau_x + [m_p g; 0]), tau_x = J D_q^-1 tau (eqs. 32, 34)
        gain = np.linalg.solve(jac, np.diag(1.0 / platform) @ jac @ np.diag(1.0 / rotor))
        forcing = np.linalg.solve(jac, gravity / platform)
    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, :3] = -gain @ np.diag(kp)
    a[3:, 3:] = -gain @ np.diag(kd)
    c = np.concatenate([np.zeros(3), gain @ (kp * STEP) + forcing])
    return a, c


def exact_solution(reading: str, kp, kd, times) -> np.ndarray:
    """`z(t)` (N, 6) from rest at the linearization pose, by `expm` of the augmented
    matrix; `times` equally spaced from 0, so one `expm` of a step, applied repeatedly."""
    a, c = closed_loop(reading, kp, kd, np.asarray(home_pose()))
    augmented = np.zeros((7, 7))
    augmented[:6, :6], augmented[:6, 6] = a, c
    np.testing.assert_allclose(np.diff(times), times[1] - times[0], rtol=1e-9)
    step = scipy.linalg.expm(augmented * (times[1] - times[0]))
    z = [np.concatenate([np.zeros(6), [1.0]])]
    for _ in times[1:]:
        z.append(step @ z[-1])
    return np.stack(z)[:, :6]


@functools.cache
def run(reading: str, gains: tuple) -> dict:
    """The jitted PD step response (one compilation per reading), as NumPy arrays, with
    the deviations `q = theta - theta0` and `x = X - X0` and the target `theta0 + STEP`."""
    kp, kd = gains
    pose = home_pose()
    zero = jnp.zeros(3)
    theta0 = numpy_joint_angles(np.asarray(pose))
    sim = Simulation(
        PaperModel(pose, reading=reading),
        PD(),
        canonical_params(),
        Gains(jnp.asarray(kp), jnp.asarray(kd)),
        JointSetpoint(jnp.asarray(theta0 + STEP)),
        InitialState(pose, zero),
        ideal_actuation(),
        jnp.asarray(DT),
        num_steps=NUM_STEPS,
        integrator="rk4",
        control="continuous",
    )
    trajectory = simulate(sim)
    arrays = {k: np.asarray(v) for k, v in trajectory._asdict().items() if k != "final_state"}
    q, x = arrays["theta"] - theta0, arrays["pose"] - np.asarray(pose)
    return dict(arrays, q=q, x=x, theta0=theta0, target=np.asarray(sim.reference.theta))


GAIN_CASES = {"appendix_c": APPENDIX_C, "underdamped": UNDERDAMPED}


def _key(gains):
    return tuple(tuple(np.asarray(g).tolist()) for g in gains)


def test_numpy_jacobian_matches_the_model_linearization():
    """The NumPy `J` used below equals the model's and the package kinematics' (1e-12)."""
    params, pose = canonical_params(), home_pose()

    @jax.jit
    def both(params, pose):
        theta = inverse_kinematics(params.geometry, pose).theta
        jx, jq = (
            jacobian_x(params.geometry, pose, theta),
            jacobian_q_diagonal(params.geometry, pose, theta),
        )
        return PaperModel(pose).linearization(params), theta, jnp.linalg.solve(jx, jnp.diag(jq))

    (theta0, pose0, jac), theta, package = both(params, pose)
    np.testing.assert_allclose(jac, numpy_jacobian(pose), rtol=0, atol=1e-12)
    np.testing.assert_allclose(package, numpy_jacobian(pose), rtol=0, atol=1e-12)
    np.testing.assert_allclose(theta0, theta, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(pose0, pose)


def test_closed_loop_is_what_the_docstring_says_for_the_appendix_c_values():
    """Appendix C under eq. (31): every joint obeys `s^2 + s + 0.1 = 0` (Kd/D_q = 1 1/s,
    Kp/D_q = 0.1 1/s^2), overdamped with poles (-1 +- sqrt(0.6)) / 2 (1e-12)."""
    a, _ = closed_loop("eq31", *APPENDIX_C, np.asarray(home_pose()))
    poles = np.sort(np.linalg.eigvals(a).real)
    expected = np.repeat([(-1 - np.sqrt(0.6)) / 2, (-1 + np.sqrt(0.6)) / 2], 3)
    np.testing.assert_allclose(poles, expected, rtol=0, atol=1e-12)
    assert np.allclose(np.linalg.eigvals(a).imag, 0.0)


@pytest.mark.parametrize("reading", ["eq31", "eq32_34"])
@pytest.mark.parametrize("case", list(GAIN_CASES))
def test_pd_step_response_matches_the_matrix_exponential(reading, case):
    """RK4 (continuous control) against `expm`: q and qdot within 1e-9 (relative to the
    largest value of each, and absolute for values below 1)."""
    kp, kd = GAIN_CASES[case]
    result = run(reading, _key(GAIN_CASES[case]))
    exact = exact_solution(reading, kp, kd, result["t"])
    for simulated, expected in (
        (result["q"], exact[:, :3]),
        (result["theta_rate"], exact[:, 3:]),
    ):
        scale = max(1.0, np.max(np.abs(expected)))
        np.testing.assert_allclose(simulated, expected, rtol=0, atol=TOLERANCE * scale)
    # Saved absolute: the start is the linearization configuration itself.
    np.testing.assert_allclose(result["theta"][0], result["theta0"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result["pose"][0], np.asarray(home_pose()))
    # The observed pose is the linear map of eq. (19), X - X0 = J q.
    jac = numpy_jacobian(np.asarray(home_pose()))
    np.testing.assert_allclose(result["x"], result["q"] @ jac.T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        result["tau"],
        kp * (result["target"] - result["theta"]) - kd * result["theta_rate"],
        rtol=0,
        atol=1e-15,
    )
    if case == "underdamped":  # the case is what its name says: complex poles in both readings
        a, _ = closed_loop(reading, kp, kd, np.asarray(home_pose()))
        assert np.min(np.abs(np.linalg.eigvals(a).imag)) > 1.0


def test_the_two_readings_differ_for_the_appendix_c_values():
    """Eq. (31) and eqs. (32)+(34) are different dynamics for Appendix C.

    Measured (canonical-1 at home): after 0.8 s eq. (31) gives q = (-0.64, 1.89, -1.25) rad
    and eqs. (32)+(34) q = (-1.28, 3.76, -2.48) rad, 1.99 times as much, a difference of
    1.87 rad at most: gravity dominates both (Kp q_d = 5e-5 N m against m_p g J ~ 1 N m),
    with forcing `J^T m_p g / D_q` in eq. (31) and `J^-1 D^-1 m_p g` in eq. (32). Both are
    far from the 0.005 rad step of the paper.
    """
    eq31 = run("eq31", _key(APPENDIX_C))["q"]
    eq32 = run("eq32_34", _key(APPENDIX_C))["q"]
    difference = np.max(np.abs(eq31[-1] - eq32[-1]))
    assert difference > 0.4 * max(np.max(np.abs(eq31[-1])), np.max(np.abs(eq32[-1])))
    assert difference > 100 * STEP[0]
    # And the forcing terms differ as closed forms (independent of the simulation).
    _, c31 = closed_loop("eq31", *APPENDIX_C, np.asarray(home_pose()))
    _, c32 = closed_loop("eq32_34", *APPENDIX_C, np.asarray(home_pose()))
    assert np.max(np.abs(c31 - c32)) > 0.1 * np.max(np.abs(c31))


@pytest.mark.parametrize("case", list(GAIN_CASES))
def test_eq31_energy_plus_pd_dissipation_is_conserved(case):
    """Eq. (31) is a Lagrangian system (eq. 29), so with the PD as a spring to q_d and a
    damper, `E + Kp |q - q_d|^2 / 2 + int Kd qdot^2 dt` is constant; the integral by
    Simpson's rule on the saved samples (error O(dt^4)). Tolerance 1e-9 J relative to the
    largest energy; the simulator's own work integral agrees with E - E0 to 1e-10."""
    kp, kd = GAIN_CASES[case]
    result = run("eq31", _key(GAIN_CASES[case]))
    energy, q, rate, t = result["energy"], result["q"], result["theta_rate"], result["t"]
    spring = 0.5 * np.sum(kp * (q - STEP) ** 2, axis=1)
    dissipation = scipy.integrate.cumulative_simpson(np.sum(kd * rate**2, axis=1), x=t, initial=0)
    total = energy + spring + dissipation
    scale = max(1.0, np.max(np.abs(energy)))
    np.testing.assert_allclose(total, total[0], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(energy - energy[0], result["work"], rtol=0, atol=1e-10 * scale)
    assert np.max(np.abs(energy - energy[0])) > 1e-3  # the balance has something to balance


def test_eq31_energy_is_the_documented_closed_form():
    """`qdot^T D_q qdot / 2 - m_p g . (X0 + J q)_xy` at an arbitrary state (1e-14):
    zero potential at y = 0, as for the full model."""
    params, pose = canonical_params(), home_pose()
    q, qdot = np.array([0.01, -0.02, 0.03]), np.array([0.4, -0.1, 0.2])
    jac = numpy_jacobian(np.asarray(pose))

    @jax.jit
    def state_and_energy(params, pose, pose_rate):
        model = PaperModel(home_pose())
        state = model.initial_state(params, pose, pose_rate)
        return state, model.energy(params, state)

    state, energy = state_and_energy(params, pose + jac @ q, jac @ qdot)
    np.testing.assert_allclose(state.position, q, rtol=0, atol=1e-14)
    np.testing.assert_allclose(state.velocity, qdot, rtol=0, atol=1e-14)
    mass = float(params.inertia.platform_mass)
    height = (np.asarray(pose) + jac @ q)[:2]
    expected = 0.5 * 0.1 * np.sum(qdot**2) - mass * np.asarray(params.gravity) @ height
    np.testing.assert_allclose(energy, expected, rtol=1e-13)


@pytest.mark.parametrize("reading", ["eq31", "eq32_34"])
def test_inverse_dynamics_inverts_the_vector_field(reading):
    """`vector_field(inverse_dynamics(qdd))` gives back `qdd`, in joint and task space (1e-12)."""
    params, pose = canonical_params(), home_pose()
    model = PaperModel(pose, reading=reading)
    accel = jnp.array([0.7, -1.3, 2.1])

    @jax.jit
    def accelerations(model, params):
        state = model.initial_state(
            params, pose + jnp.array([0.01, -0.02, 0.05]), jnp.array([0.1, 0.2, -0.3])
        )
        observation = model.observe(params, state)
        joint = model.inverse_dynamics(params, observation, accel)
        task = model.inverse_dynamics_task(params, observation, accel)
        field = functools.partial(model.vector_field, params, state)
        return field(joint).velocity, field(task).velocity

    joint, task = accelerations(model, params)
    np.testing.assert_allclose(joint, accel, rtol=0, atol=1e-12)
    np.testing.assert_allclose(numpy_jacobian(np.asarray(pose)) @ task, accel, rtol=0, atol=1e-12)


def test_eq31_platform_wrench_has_the_power_of_the_torques():
    """eq31's `tau_x = J^-T tau` does the work of `tau`: `tau_x . Xdot = tau . qdot` (1e-14)."""
    params, pose = canonical_params(), home_pose()
    tau = jnp.array([0.3, -0.2, 0.5])

    @jax.jit
    def powers(params):
        model = PaperModel(pose)
        state = model.initial_state(params, pose, jnp.array([0.1, 0.2, -0.3]))
        observation = model.observe(params, state)
        wrench = model.platform_wrench(params, observation, tau)
        return wrench @ observation.pose_rate, tau @ observation.theta_rate

    platform, joints = powers(params)
    np.testing.assert_allclose(platform, joints, rtol=1e-13)
    assert abs(joints) > 0.01


def test_unknown_reading_is_a_value_error():
    with pytest.raises(ValueError, match="unknown paper-model reading 'eq33'"):
        PaperModel(home_pose(), reading="eq33")


def test_linearization_pose_is_a_leaf():
    """Sweeping the linearization pose under vmap works (it is an array leaf)."""
    params = canonical_params()
    poses = home_pose() + jnp.array([[0.0, 0.0, 0.0], [0.02, -0.01, 0.05]])
    jacobians = jax.jit(jax.vmap(lambda p: PaperModel(p).linearization(params)[2]))(poses)
    for pose, jac in zip(np.asarray(poses), np.asarray(jacobians), strict=True):
        np.testing.assert_allclose(jac, numpy_jacobian(pose), atol=1e-12)


def test_for_params_computes_the_linearization_once_and_changes_nothing():
    """`for_params` stores `(theta0, J)` of that robot: the specialized model's
    linearization, observation and rates equal the model's bit for bit, and it is
    still a `PaperModel` (the full models return themselves)."""
    params, pose = canonical_params(), home_pose()
    model = PaperModel(pose, reading="eq32_34")
    state = model.initial_state(params, pose + jnp.array([0.01, -0.02, 0.05]), jnp.ones(3))
    tau = jnp.array([0.3, -0.2, 0.5])

    @jax.jit
    def both(model, params):
        fixed = model.for_params(params)
        return [
            (m.linearization(params), m.observe(params, state), m.vector_field(params, state, tau))
            for m in (model, fixed)
        ]

    plain, fixed = both(model, params)
    leaves = jax.tree_util.tree_leaves
    for a, b in zip(leaves(plain), leaves(fixed), strict=True):
        np.testing.assert_array_equal(a, b)
    specialized = model.for_params(params)
    assert isinstance(specialized, PaperModel) and specialized.reading == "eq32_34"
    assert specialized.for_params(params) is specialized
    assert TaskModel().for_params(params) == TaskModel()
