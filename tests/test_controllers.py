"""Controllers against torques computed by hand, and actuation (saturation, noise).

Independent checks: the gravity torque by finite differences of the potential
energy along the constraint manifold (positions from the reference model's
NumPy inverse kinematics); computed torque through each model's forward
dynamics, with joint accelerations from autodiff of the inverse kinematics;
references by finite differences; open loop against `numpy.interp`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model
from helpers import canonical_params, canonical_path, home_pose

from rrr3jax.controllers import (
    PD,
    CircleTrajectory,
    ComputedTorque,
    Gains,
    JointSetpoint,
    NoTorque,
    OpenLoop,
    PDGravity,
    PoseSetpoint,
    read_torque_csv,
)
from rrr3jax.dynamics import bodies
from rrr3jax.dynamics.base import Observation
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.kinematics import inverse_kinematics
from rrr3jax.simulation import Actuation, InitialState, Simulation, ideal_actuation, simulate

POSE = np.array([0.72, 0.45, 0.08])  # a regular pose away from home [m, m, rad]
TWIST = np.array([0.05, -0.03, 0.2])  # [m/s, m/s, rad/s]
GAINS = Gains(jnp.array([30.0, 40.0, 50.0]), jnp.array([5.0, 6.0, 7.0]))
CIRCLE = dict(center=np.array([0.75, 0.43]), radius=0.03, period=1.5, orientation=0.05)


@functools.cache
def robot():
    return reference_model.ReferenceRobot.from_toml(canonical_path())


def numpy_q(pose) -> np.ndarray:
    """`(theta, psi, X)` (9,) of the package's coordinates, from the reference model's IK."""
    q = reference_model.assemble(robot(), pose)
    return np.concatenate([q[:3], q[:3] + q[3:6], q[6:]])


def circle() -> CircleTrajectory:
    theta_start = numpy_q(_circle_pose(0.0))[:3]
    return CircleTrajectory(
        jnp.asarray(CIRCLE["center"]),
        jnp.asarray(CIRCLE["radius"]),
        jnp.asarray(CIRCLE["period"]),
        jnp.asarray(CIRCLE["orientation"]),
        jnp.asarray(theta_start),
    )


def _circle_pose(t):
    angle = 2 * np.pi * t / CIRCLE["period"]
    c, r = CIRCLE["center"], CIRCLE["radius"]
    return np.array([c[0] + r * np.cos(angle), c[1] + r * np.sin(angle), CIRCLE["orientation"]])


def observation_at(pose, twist) -> Observation:
    """Joint angles and rates for a pose and twist, from the reference model (NumPy)."""
    q = reference_model.assemble(robot(), pose)
    qd = reference_model.velocities(robot(), q, twist)
    return Observation(*(jnp.asarray(v) for v in (q[:3], qd[:3], pose, twist)))


# --- References ---------------------------------------------------------------------------


def test_circle_reference_by_closed_form_and_finite_differences():
    """Pose motion in closed form (1e-12); joint motion against central differences of the
    NumPy inverse kinematics, h = 1e-4 s (truncation ~1e-8, tolerance 1e-6)."""
    params, reference, t = canonical_params(), circle(), 0.4
    motion = jax.jit(lambda p, r, t: (r.pose(p, t), r.joints(p, t)))
    pose, joints = motion(params, reference, t)
    w, r = 2 * np.pi / CIRCLE["period"], CIRCLE["radius"]
    angle = w * t
    np.testing.assert_allclose(pose.value, _circle_pose(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        pose.rate, [-r * w * np.sin(angle), r * w * np.cos(angle), 0], atol=1e-12
    )
    np.testing.assert_allclose(
        pose.acceleration, [-r * w**2 * np.cos(angle), -r * w**2 * np.sin(angle), 0], atol=1e-12
    )
    h = 1e-4
    theta = [numpy_q(_circle_pose(t + k * h))[:3] for k in (-1, 0, 1)]
    np.testing.assert_allclose(joints.value, theta[1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(joints.rate, (theta[2] - theta[0]) / (2 * h), rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        joints.acceleration, (theta[2] - 2 * theta[1] + theta[0]) / h**2, rtol=0, atol=1e-6
    )


def test_joint_setpoint_has_no_pose_reference():
    with pytest.raises(ValueError, match="a joint set point has no pose reference"):
        JointSetpoint(jnp.zeros(3)).pose(canonical_params(), 0.0)


# --- PD -----------------------------------------------------------------------------------


def test_pd_torque_by_hand():
    """`Kp (theta_d - theta) + Kd (thetadot_d - thetadot)` for set points and a circle (1e-13)."""
    params = canonical_params()
    observation = observation_at(POSE, TWIST)
    theta, rate = np.asarray(observation.theta), np.asarray(observation.theta_rate)
    kp, kd = np.asarray(GAINS.kp), np.asarray(GAINS.kd)
    target = theta + np.array([0.01, -0.02, 0.03])
    t = 0.3

    @jax.jit
    def torques(params, observation, target, reference):
        def pd(ref):
            return PD().torque(GAINS, params, observation, ref, t)

        poses = PoseSetpoint(jnp.asarray(POSE), target)
        return pd(JointSetpoint(target)), pd(poses), pd(reference), reference.joints(params, t)

    joint, pose, moving, desired = torques(params, observation, jnp.asarray(target), circle())
    np.testing.assert_allclose(joint, kp * (target - theta) - kd * rate, rtol=1e-14)
    np.testing.assert_allclose(pose, kp * (target - theta) - kd * rate, rtol=1e-14)
    expected = kp * (desired.value - theta) + kd * (desired.rate - rate)
    np.testing.assert_allclose(moving, expected, rtol=1e-13)
    assert np.max(np.abs(desired.rate)) > 0.05  # the rate term is exercised


def test_no_torque_is_zero():
    observation = observation_at(POSE, TWIST)
    tau = NoTorque().torque(
        GAINS, canonical_params(), observation, JointSetpoint(jnp.zeros(3)), 0.0
    )
    np.testing.assert_array_equal(tau, np.zeros(3))


# --- Model-based controllers: PD with gravity compensation, computed torque ----------------
#
# One jitted function per model evaluates every model-based check, so each model compiles once.


_potential = jax.jit(bodies.potential_energy)


def gravity_torque_by_finite_differences(pose, h=1e-6) -> np.ndarray:
    """The torque holding the robot at rest: `J^T tau = dV/dX` with `J = dtheta/dX`, both
    by central differences along the manifold (V of `bodies.potential_energy`)."""
    params = canonical_params()
    grad, jac = np.zeros(3), np.zeros((3, 3))
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        plus, minus = numpy_q(pose + step), numpy_q(pose - step)
        grad[k] = (_potential(params, plus) - _potential(params, minus)) / (2 * h)
        jac[:, k] = (plus[:3] - minus[:3]) / (2 * h)
    return np.linalg.solve(jac.T, grad)


def _second_derivative_of_ik(params, pose, twist, pose_accel):
    """`thetaddot` of `theta(t) = IK(X(t))` for `X(0), Xdot(0), Xddot(0)`, by autodiff of IK."""

    def theta(s):
        return inverse_kinematics(params.geometry, pose + s * twist + 0.5 * s**2 * pose_accel).theta

    first = lambda s: jax.jvp(theta, (s,), (jnp.ones_like(s),))[1]  # noqa: E731
    return jax.jvp(first, (jnp.zeros(()),), (jnp.ones(()),))[1]


def _accelerations(model, params, state, tau, pose, twist):
    """`(joint, pose)` accelerations of `model` under `tau`."""
    accel = model.vector_field(params, state, tau).velocity
    if isinstance(model, TaskModel):  # the state is (X, Xdot)
        return _second_derivative_of_ik(params, pose, twist, accel), accel
    if isinstance(model, ConstrainedModel):  # the state is (q, qdot), q = (theta, psi, X)
        return accel[:3], accel[6:]
    return accel, model.linearization(params)[2] @ accel  # paper: Xddot = J qddot (eq. 21)


def _commanded(motion, value, rate):
    return motion.acceleration + GAINS.kd * (motion.rate - rate) + GAINS.kp * (motion.value - value)


@jax.jit
def model_checks(model, params, reference, t, pose, twist) -> dict:
    """Gravity compensation and computed torque of `model` at the state `(pose, twist)`."""
    state = model.initial_state(params, pose, twist)
    observation = model.observe(params, state)
    setpoint = JointSetpoint(observation.theta + jnp.array([0.01, 0.0, -0.01]))
    out = dict(
        gravity=PDGravity(model).torque(GAINS, params, observation, setpoint, t)
        - PD().torque(GAINS, params, observation, setpoint, t)
    )
    for space in ("joint", "task"):
        tau = ComputedTorque(model, space).torque(GAINS, params, observation, reference, t)
        joint, task = _accelerations(model, params, state, tau, pose, twist)
        if space == "joint":
            out["joint"] = joint
            out["joint_command"] = _commanded(
                reference.joints(params, t), observation.theta, observation.theta_rate
            )
        else:
            out["task"] = task
            out["task_command"] = _commanded(
                reference.pose(params, t), observation.pose, observation.pose_rate
            )
    return out


@jax.jit
def constrained_acceleration_at_rest(params, pose, tau):
    model = ConstrainedModel()
    state = model.initial_state(params, pose, jnp.zeros(3))
    return model.vector_field(params, state, tau).velocity


@functools.cache
def full_model_checks(name: str) -> dict:
    model = {"task": TaskModel(), "constrained": ConstrainedModel()}[name]
    out = model_checks(model, canonical_params(), circle(), 0.2, POSE, TWIST)
    return {k: np.asarray(v) for k, v in out.items()}


@functools.cache
def paper_model_checks(reading: str) -> dict:
    pose0 = home_pose()
    reference = PoseSetpoint(jnp.array([0.01, -0.02, 0.03]), jnp.array([0.02, 0.01, -0.03]))
    pose = pose0 + jnp.array([0.003, 0.002, -0.01])
    out = model_checks(
        PaperModel(pose0, reading=reading), canonical_params(), reference, 0.0, pose, TWIST
    )
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize("name", ["constrained", "task"])
def test_pd_gravity_adds_the_static_gravity_torque(name):
    """PDGravity - PD = dV/dtheta at the current pose, though the robot moves (1e-7 N m,
    the finite-difference error); that torque holds the constrained model at rest (1e-9)."""
    gravity = full_model_checks(name)["gravity"]
    expected = gravity_torque_by_finite_differences(POSE)
    np.testing.assert_allclose(gravity, expected, rtol=0, atol=1e-7)
    assert np.min(np.abs(expected)) > 0.01
    params = canonical_params()
    np.testing.assert_allclose(
        constrained_acceleration_at_rest(params, POSE, gravity), 0.0, atol=1e-9
    )
    assert np.max(np.abs(constrained_acceleration_at_rest(params, POSE, np.zeros(3)))) > 1.0


def test_pd_gravity_of_the_paper_model_is_eq31_gravity():
    """Paper model (eq. 31): the static torque is `-J^T [m_p g; 0]` (1e-13)."""
    q = reference_model.assemble(robot(), np.asarray(home_pose()))
    jq, jx = reference_model.reciprocal_jacobians(robot(), q)
    jac = np.linalg.solve(jx, np.diag(jq))
    expected = -jac.T @ np.array([0.0, 0.3 * -9.81, 0.0])
    np.testing.assert_allclose(paper_model_checks("eq31")["gravity"], expected, rtol=1e-13)


@pytest.mark.parametrize("space", ["joint", "task"])
@pytest.mark.parametrize("name", ["task", "constrained"])
def test_computed_torque_gives_the_commanded_acceleration(name, space):
    """The model's forward dynamics under the computed torque accelerate as commanded,
    tracking a circle from a state off it (1e-9, relative to the command); joint
    accelerations of the task model from autodiff of the inverse kinematics."""
    checks = full_model_checks(name)
    commanded, accel = checks[f"{space}_command"], checks[space]
    np.testing.assert_allclose(accel, commanded, rtol=0, atol=1e-9 * np.max(np.abs(commanded)))
    assert np.min(np.abs(commanded)) > 0.01


@pytest.mark.parametrize("space", ["joint", "task"])
@pytest.mark.parametrize("reading", ["eq31", "eq32_34"])
def test_computed_torque_on_the_paper_model(reading, space):
    """Same for the paper model, with set points in its deviation coordinates (1e-12)."""
    checks = paper_model_checks(reading)
    commanded, accel = checks[f"{space}_command"], checks[space]
    np.testing.assert_allclose(accel, commanded, rtol=0, atol=1e-12 * np.max(np.abs(commanded)))
    assert np.min(np.abs(commanded)) > 0.01


def test_computed_torque_rejects_an_unknown_space():
    with pytest.raises(ValueError, match="must be 'joint' or 'task', got 'pose'"):
        ComputedTorque(TaskModel(), space="pose")


# --- Open loop ------------------------------------------------------------------------------


def test_open_loop_interpolates_like_numpy():
    """Linear interpolation, held at both ends, equal to `numpy.interp` per joint (1e-15)."""
    times = np.array([0.0, 0.1, 0.25, 0.4, 1.0])
    torques = np.random.default_rng(0).normal(size=(5, 3))
    controller = OpenLoop(jnp.asarray(times), jnp.asarray(torques))
    query = np.array([-0.5, 0.0, 0.05, 0.1, 0.2, 0.33, 0.4, 0.99, 1.0, 2.0])
    observation = observation_at(POSE, TWIST)
    torque = jax.jit(
        jax.vmap(lambda t: controller.torque(GAINS, canonical_params(), observation, None, t))
    )(jnp.asarray(query))
    expected = np.stack([np.interp(query, times, torques[:, i]) for i in range(3)], 1)
    np.testing.assert_allclose(torque, expected, rtol=0, atol=1e-15)


def _write(path, text):
    path.write_text(text)
    return path


def test_read_torque_csv_reads_the_columns(tmp_path):
    """Columns in any order, with spaces around the names and values."""
    path = _write(tmp_path / "tau.csv", "tau3, t ,tau1,tau2\n3,0,1,2\n 6 ,0.5,4,5\n")
    times, torques = read_torque_csv(path, duration=0.5)
    np.testing.assert_array_equal(times, [0.0, 0.5])
    np.testing.assert_array_equal(torques, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize(
    "text, duration, message",
    [
        (
            "t,tau1,tau2\n0,0,0\n1,0,0\n",
            None,
            "missing column(s) tau3; the header must be t,tau1,tau2,tau3",
        ),
        ("time,tau1,tau2,tau3\n0,0,0,0\n", None, "missing column(s) t;"),
        (
            "t,tau1,tau2,tau3\n0,0,0,0\n0.1,0,0,0\n0.1,0,0,0\n",
            None,
            "row 4, column t: times must increase strictly",
        ),
        ("t,tau1,tau2,tau3\n0.2,0,0,0\n0.1,0,0,0\n", None, "row 3, column t: times must increase"),
        (
            "t,tau1,tau2,tau3\n0,0,0,0\n1,0,nan,0\n",
            None,
            "row 3, column tau2: 'nan' is not a finite",
        ),
        (
            "t,tau1,tau2,tau3\n0,0,0,0\n1,0,0,inf\n",
            None,
            "row 3, column tau3: 'inf' is not a finite",
        ),
        (
            "t,tau1,tau2,tau3\n0,abc,0,0\n1,0,0,0\n",
            None,
            "row 2, column tau1: 'abc' is not a finite",
        ),
        ("t,tau1,tau2,tau3\n0,0,0,0\n1,0,0\n", None, "row 3, column tau3: '' is not a finite"),
        ("t,tau1,tau2,tau3\n0,0,0,0\n", None, "needs at least 2 rows of samples, got 1"),
        (
            "t,tau1,tau2,tau3\n0,0,0,0\n0.5,0,0,0\n",
            1.0,
            "the series ends at t = 0.5 s, before the simulation's duration 1 s",
        ),
    ],
    ids=[
        "missing_tau3",
        "missing_t",
        "repeated_time",
        "decreasing_time",
        "nan",
        "inf",
        "text",
        "short_row",
        "one_row",
        "too_short",
    ],
)
def test_read_torque_csv_errors_name_the_row_and_column(tmp_path, text, duration, message):
    path = _write(tmp_path / "tau.csv", text)
    with pytest.raises(ValueError) as error:
        read_torque_csv(path, duration=duration)
    assert message in str(error.value)
    assert str(error.value).startswith(str(path))
    assert "\n" not in str(error.value)


# --- Actuation: saturation and sensor noise -----------------------------------------------

SAMPLED_STEPS = 200
DT = 1e-3


@functools.cache
def _paper_setup():
    pose0 = home_pose()
    model = PaperModel(pose0)
    params = canonical_params()
    jac = np.asarray(model.linearization(params)[2])
    return model, params, pose0, jac


def sampled_run(gains, step, actuation) -> dict:
    """The paper model (eq. 31) with the PD held over each step (`control="sampled"`) to
    the set point `theta0 + step` (saved as `target`); one compilation serves every call."""
    model, params, pose0, _ = _paper_setup()
    theta0 = model.linearization(params)[0]
    sim = Simulation(
        model,
        PD(),
        params,
        gains,
        JointSetpoint(theta0 + jnp.asarray(step)),
        InitialState(pose0, jnp.zeros(3)),
        actuation,
        jnp.asarray(DT),
        num_steps=SAMPLED_STEPS,
        control="sampled",
    )
    trajectory = simulate(sim)
    arrays = {k: np.asarray(v) for k, v in trajectory._asdict().items() if k != "final_state"}
    return dict(arrays, target=np.asarray(sim.reference.theta))


def assert_steps_are_driven_by_the_recorded_torque(result):
    """With the torque held, eq. (31) has a constant acceleration over each step, which
    RK4 integrates exactly: the saved samples follow from the recorded torque (1e-13)."""
    _, params, _, jac = _paper_setup()
    gravity = jac.T @ np.array([0.0, 0.3 * np.asarray(params.gravity)[1], 0.0])
    accel = (result["tau"][:-1] + gravity) / 0.1
    q, qd = result["theta"], result["theta_rate"]
    np.testing.assert_allclose(
        q[1:], q[:-1] + DT * qd[:-1] + 0.5 * DT**2 * accel, rtol=0, atol=1e-13
    )
    np.testing.assert_allclose(qd[1:], qd[:-1] + DT * accel, rtol=0, atol=1e-13)


def test_torque_limit_saturates_the_applied_torque():
    """Recorded torques are `clip(PD, -limit, limit)` (1e-15), the limit is reached, and
    the motion is the one of the clipped torque."""
    gains = Gains(jnp.asarray(np.full(3, 50.0)), jnp.asarray(np.ones(3)))
    step = np.array([0.05, -0.04, 0.03])
    limit = np.array([0.5, 0.8, 1.2])
    actuation = ideal_actuation()._replace(torque_limit=jnp.asarray(limit))
    result = sampled_run(gains, step, actuation)
    pd = 50.0 * (result["target"] - result["theta"]) - 1.0 * result["theta_rate"]
    np.testing.assert_allclose(result["tau"], np.clip(pd, -limit, limit), rtol=0, atol=1e-15)
    saturated = np.abs(pd) > limit
    assert np.all(np.any(saturated, axis=0)) and not np.all(saturated)
    assert_steps_are_driven_by_the_recorded_torque(result)


NOISE_STD = np.array([1e-3, 2e-3, 0.0])


def noisy(seed: int) -> dict:
    key = jax.random.key_data(jax.random.key(seed))
    actuation = Actuation(jnp.asarray(np.full(3, np.inf)), jnp.asarray(NOISE_STD), key)
    return sampled_run(Gains(jnp.ones(3), jnp.zeros(3)), np.zeros(3), actuation)


def test_sensor_noise_is_reproducible_from_the_key_and_zero_mean():
    """With `Kp = 1`, `Kd = 0` the torque is `target - (theta + noise)`: the noise read back from
    the recorded torque has zero mean (5 sigma / sqrt(N)) and the configured standard
    deviation (within 25%, 5 standard errors for N = 201), none on joint 3; the same key
    gives the same run bit for bit, another key another run."""
    first, again, other = noisy(7), noisy(7), noisy(8)
    for name in ("theta", "theta_rate", "tau"):
        np.testing.assert_array_equal(first[name], again[name])
    assert np.max(np.abs(first["tau"] - other["tau"])) > 1e-4
    noise = (first["target"] - first["theta"]) - first["tau"]
    count = noise.shape[0]
    np.testing.assert_array_equal(noise[:, 2], 0.0)
    for joint in (0, 1):
        std = NOISE_STD[joint]
        assert abs(np.mean(noise[:, joint])) < 5 * std / np.sqrt(count)
        assert abs(np.std(noise[:, joint]) / std - 1.0) < 0.25
    assert abs(np.corrcoef(noise[:, 0], noise[:, 1])[0, 1]) < 5 / np.sqrt(count)
    assert abs(np.corrcoef(noise[1:, 0], noise[:-1, 0])[0, 1]) < 5 / np.sqrt(count)  # white
    assert_steps_are_driven_by_the_recorded_torque(first)
