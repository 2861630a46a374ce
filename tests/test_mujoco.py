"""MuJoCo on the same robot: the exported MJCF against `ConstrainedModel` and the SciPy model.

MuJoCo closes the loops with soft `connect` constraints, so it can only follow
the rigid model approximately. With the exporter's defaults (RK4, timestep
1e-4 s, timeconst 2e-4 s critically damped, impedance 0.9999) the largest
differences measured over 1 s (MuJoCo 4.0.1), actuated angles / their rates:

- (a) free fall from home under gravity, through type I (0.38 s) and type II
  (0.42 s) singularities: 1.4e-8 rad / 3.5e-5 rad/s; 5.2e-10 rad up to 0.3 s,
  1.8e-9 rad up to 0.35 s, 1.1e-8 rad up to 0.5 s;
- (b) sinusoidal open-loop torque (singularities at 0.42 s and 0.48 s):
  1.2e-8 rad / 1.7e-5 rad/s;
- (c) joint PD holding a set point: 3.8e-11 rad / 1.0e-7 rad/s.

The angle differences scale as timeconst^2 (halving timestep and timeconst
divides them by 4); the tolerances below sit 5 to 7 times above the
measurements, far inside the 1e-5 rad target.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model as ref
from helpers import canonical_params, canonical_path, home_pose

from rrr3jax.dynamics import bodies
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.integrators import integrate, rk4
from rrr3jax.io import mjcf
from rrr3jax.kinematics import inverse_kinematics

mujoco = pytest.importorskip("mujoco")

TIMESTEP = 1e-4  # [s], MuJoCo and our RK4 alike
DURATION = 1.0  # [s]
SAVE_EVERY = 10  # steps between compared samples (1 ms)
ACTUATED = [0, 2, 4]  # qpos indices of theta_i


class TorqueLaw(NamedTuple):
    """`tau = amplitude sin(frequency t + phase) + kp (set_point - theta) - kd thetadot`,
    every field (3,); one law for all cases, so our model compiles once."""

    amplitude: np.ndarray  # [N m]
    frequency: np.ndarray  # [rad / s]
    phase: np.ndarray  # [rad]
    kp: np.ndarray  # [N m / rad]
    kd: np.ndarray  # [N m s / rad]
    set_point: np.ndarray  # [rad]


def torque(law: TorqueLaw, t, theta, theta_rate, xp):
    """Actuator torques (3,) [N m]; `xp` is `np` or `jnp`."""
    return (
        law.amplitude * xp.sin(law.frequency * t + law.phase)
        + law.kp * (law.set_point - theta)
        - law.kd * theta_rate
    )


def law_of(case: str) -> TorqueLaw:
    zero = np.zeros(3)
    if case == "free_fall":  # (a) zero torque under gravity, through singularities
        return TorqueLaw(zero, zero, zero, zero, zero, zero)
    if case == "sinusoidal":  # (b) open loop
        return TorqueLaw(
            np.array([1.5, -1.0, 0.8]),
            2.0 * np.pi * np.array([1.0, 1.5, 2.0]),
            np.array([0.0, 0.5, 1.0]),
            zero,
            zero,
            zero,
        )
    # (c) joint PD holding the angles of a pose beside home
    pose = home_pose() + jnp.array([0.05, 0.03, 0.1])
    set_point = np.asarray(inverse_kinematics(canonical_params().geometry, pose).theta)
    return TorqueLaw(zero, zero, zero, np.full(3, 20.0), np.full(3, 2.0), set_point)


# Largest differences allowed over 1 s: actuated angles [rad] and their rates [rad/s];
# measured in the module docstring.
TOLERANCE = {"free_fall": (1e-7, 2e-4), "sinusoidal": (1e-7, 1e-4), "pd_hold": (2e-10, 5e-7)}


@functools.cache
def exported_xml(pose_rate=(0.0, 0.0, 0.0)) -> str:
    return mjcf.export_mjcf(canonical_params(), home_pose(), timestep=TIMESTEP, pose_rate=pose_rate)


def load(xml: str):
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("initial").id)
    mujoco.mj_forward(model, data)
    return model, data


def simulate_mujoco(law: TorqueLaw, num_steps: int, save_every: int):
    """`(q, qdot)` (n, 9) in `(theta, psi, X)` ordering after every `save_every` steps,
    and the largest out-of-plane coordinate of any site [m]."""
    model, data = load(exported_xml())

    def control(model, data):
        # Called at every RK4 stage, so the torque is a function of the stage's state
        # and time, as in the vector field of our model (a zero-order hold is not).
        data.ctrl[:] = torque(law, data.time, data.qpos[ACTUATED], data.qvel[ACTUATED], np)

    q, qdot, out_of_plane = [], [], 0.0
    mujoco.set_mjcb_control(control)
    try:
        for step in range(1, num_steps + 1):
            mujoco.mj_step(model, data)
            if step % save_every == 0:
                q.append(mjcf.state_from_qpos(data.qpos))
                qdot.append(mjcf.rate_from_qvel(data.qvel))
                out_of_plane = max(out_of_plane, float(np.max(np.abs(data.site_xpos[:, 2]))))
    finally:
        mujoco.set_mjcb_control(None)
    return np.array(q), np.array(qdot), out_of_plane


@functools.cache
def ours_rollout():
    """Jitted `law -> (times, q, qdot)` of `ConstrainedModel` over `DURATION`."""
    params, model = canonical_params(), ConstrainedModel()
    state = model.initial_state(params, home_pose(), jnp.zeros(3))
    num_steps = int(round(DURATION / TIMESTEP))

    @jax.jit
    def run(law):
        def field(t, s):
            tau = torque(law, t, s.position[:3], s.velocity[:3], jnp)
            return model.vector_field(params, s, tau)

        project = lambda s: model.project(params, s)  # noqa: E731
        _, saved, times = integrate(
            rk4, field, state, 0.0, TIMESTEP, num_steps, SAVE_EVERY, project
        )
        return times, saved.position, saved.velocity

    return run


def simulate_reference(law: TorqueLaw, times):
    robot = ref.ReferenceRobot.from_toml(canonical_path())
    q0 = ref.assemble(robot, np.asarray(home_pose()))
    out = ref.simulate(
        robot,
        q0,
        np.zeros(9),
        np.concatenate([[0.0], times]),
        lambda t, theta, theta_rate: torque(law, t, theta, theta_rate, np),
    )
    events = np.concatenate([*out["type_i_times"], out["type_ii_times"]])
    return out["theta"][1:], out["pose"][1:], events


def test_export_loads_with_documented_layout():
    model, _ = load(exported_xml())
    assert (model.nq, model.nv, model.nu, model.neq) == (9, 9, 3, 3)
    names = [model.joint(j).name for j in range(model.njnt)]
    assert names == ["theta_0", "elbow_0", "theta_1", "elbow_1", "theta_2", "elbow_2"] + [
        "x",
        "y",
        "phi",
    ]
    assert [int(model.actuator_trnid[a, 0]) for a in range(3)] == ACTUATED
    np.testing.assert_array_equal(model.actuator_gear[:, 0], 1.0)
    assert model.opt.timestep == TIMESTEP
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_array_equal(model.opt.gravity, [*np.asarray(canonical_params().gravity), 0])
    np.testing.assert_allclose(model.dof_armature[ACTUATED], canonical_params().inertia.rotor)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_coordinate_maps_round_trip():
    q = np.random.default_rng(0).normal(size=9)
    qpos = mjcf.qpos_from_state(q)
    np.testing.assert_allclose(qpos[1], q[3] - q[0], atol=1e-15)  # elbow = psi - theta
    np.testing.assert_allclose(mjcf.state_from_qpos(qpos), q, atol=1e-15)
    np.testing.assert_allclose(mjcf.rate_from_qvel(mjcf.qvel_from_rate(q)), q, atol=1e-15)
    np.testing.assert_array_equal(mjcf.coordinate_map() @ q, qpos)


@pytest.mark.parametrize("pose_rate", [(0.0, 0.0, 0.0), (0.2, -0.1, 0.5)])
def test_keyframe_is_assembled(pose_rate):
    model, data = load(exported_xml(pose_rate))
    # Closure to rounding: constraint residuals and the joint sites themselves.
    assert np.max(np.abs(data.efc_pos)) < 1e-12
    assert np.max(np.abs(data.efc_vel)) < 1e-12  # J qvel = 0: the rates are consistent
    for i in range(3):
        tip, joint = data.site(f"tip_{i}").xpos, data.site(f"platform_{i}").xpos
        np.testing.assert_allclose(tip, joint, atol=1e-12)
    # The same state as our model's assembly.
    params = canonical_params()
    assemble = jax.jit(ConstrainedModel().initial_state)  # one compile, not op by op
    state = assemble(params, home_pose(), jnp.asarray(pose_rate))
    np.testing.assert_allclose(mjcf.state_from_qpos(data.qpos), state.position, atol=1e-12)
    np.testing.assert_allclose(mjcf.rate_from_qvel(data.qvel), state.velocity, atol=1e-12)
    # Planar by construction: the out-of-plane rows of each connect have zero Jacobian.
    jacobian = data.efc_J.reshape(data.nefc, model.nv)
    np.testing.assert_array_equal(jacobian[2::3], 0.0)


@pytest.mark.parametrize("assembled", [True, False])
def test_mass_matrix_matches_ours(assembled):
    model, data = load(exported_xml())
    if not assembled:  # the mass matrix needs no closure: test the coupling at other angles
        data.qpos[:] = np.random.default_rng(1).uniform(-np.pi, np.pi, 9)
        mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    t = mjcf.coordinate_map()
    q = mjcf.state_from_qpos(data.qpos)
    expected = np.asarray(bodies.mass_matrix(canonical_params(), jnp.asarray(q)))
    np.testing.assert_allclose(t.T @ full @ t, expected, rtol=0, atol=1e-10)


@pytest.mark.parametrize("case", list(TOLERANCE))
def test_trajectory_matches_constrained_model_and_reference(case):
    law, (tolerance, rate_tolerance) = law_of(case), TOLERANCE[case]
    times, q_ours, qdot_ours = (np.asarray(a) for a in ours_rollout()(law))
    q_mj, qdot_mj, out_of_plane = simulate_mujoco(law, int(round(DURATION / TIMESTEP)), SAVE_EVERY)
    theta_ref, pose_ref, events = simulate_reference(law, times)

    assert out_of_plane == 0.0
    # Our model and the SciPy one agree to integration error (the oracle is sound).
    np.testing.assert_allclose(q_ours[:, :3], theta_ref, rtol=0, atol=1e-10)
    theta_error = np.max(np.abs(q_mj[:, :3] - q_ours[:, :3]), axis=1)
    assert np.max(theta_error) < tolerance, np.max(theta_error)
    assert np.max(np.abs(q_mj[:, :3] - theta_ref)) < tolerance
    assert np.max(np.abs(q_mj[:, 6:] - pose_ref)) < tolerance
    # The rates carry a small ringing of the soft constraints (period ~ timeconst).
    assert np.max(np.abs(qdot_mj[:, :3] - qdot_ours[:, :3])) < rate_tolerance
    if case == "free_fall":
        # It does reach a type I and a type II singularity; until the first one
        # MuJoCo's error is 30x smaller still.
        assert events.size and np.min(events) < 0.45
        before = times < np.min(events)
        assert np.max(theta_error[before]) < 5e-9, np.max(theta_error[before])


def test_export_rejects_bad_arguments():
    params, pose = canonical_params(), home_pose()
    with pytest.raises(ValueError, match="integrator"):
        mjcf.export_mjcf(params, pose, integrator="rk4")
    with pytest.raises(ValueError, match="solref"):
        mjcf.export_mjcf(params, pose, constraint_solref=(1e-3,))
    with pytest.raises(ValueError, match="out of reach"):
        mjcf.export_mjcf(params, jnp.array([5.0, 5.0, 0.0]))
