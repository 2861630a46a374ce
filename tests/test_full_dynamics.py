"""The full closed-chain model (`TaskModel`, `ConstrainedModel`) against independent checks.

- energy: with zero torque and no friction `E` is constant; with torques `E - E0`
  equals the actuator work; with joint damping the difference is a loss (<= 0,
  monotone), equal to the SciPy model's;
- the SciPy model of `reference_model.py` (relative coordinates, body Jacobians,
  DOP853 at 1e-12): trajectories, event times of the singularities, accelerations;
- the two formulations against each other where the task one runs;
- the rigid-body terms against autodiff of the mass matrix, of the potential and of
  the inverse kinematics (Christoffel symbols, `-grad V`, `G^T M G`, Lagrange's
  equations in the pose), and inverse dynamics against forward dynamics;
- `rrr3jax simulate` on canonical-1 through the singularities.

Canonical-1 released from home under gravity passes a type I singularity of the
chain of the top base joint (index 2) at t = 0.379386 s, a type II singularity at
0.423106 s, type I ones at 0.7647 s (index 0) and 0.9707 s (index 2 again) and a
type II one at 0.7961 s, all located by the SciPy model.

Each simulated configuration compiles once (module fixtures): the constrained
model under open-loop torques (zero, sinusoidal, sinusoidal with damping), the
task model likewise, the constrained model under PD, and the CLI's run.
"""

from __future__ import annotations

import dataclasses
import functools
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model as reference
from helpers import canonical_params, canonical_path, home_pose

# The PD case is the held case of test_gradients, same arguments: one compile for both.
from test_gradients import DT as PD_DT
from test_gradients import HELD_GAINS as PD_GAINS
from test_gradients import NUM_STEPS as PD_STEPS
from test_gradients import TARGET_STEP as PD_STEP
from test_gradients import home_theta, pd_simulation

from rrr3jax.algebra.phase import Phase
from rrr3jax.cli import main
from rrr3jax.controllers import Gains, JointSetpoint, OpenLoop
from rrr3jax.dynamics import bodies, reduced
from rrr3jax.dynamics.base import CONSTRAINT_SINGULAR, OK, TYPE_I_SINGULAR
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.io.results import load_npz
from rrr3jax.kinematics.jacobians import jacobian_q_diagonal, jacobian_x
from rrr3jax.robots.params import make_params
from rrr3jax.simulation import InitialState, Simulation, ideal_actuation, simulate

DT = 1e-4  # [s] RK4 step of every simulation here but the CLI's (its config says 1e-3)
SAVE_EVERY = 100  # samples every 0.01 s
LONG_STEPS = 20_000  # 2 s, the constrained model
TASK_STEPS = 5_000  # 0.5 s, the task model stops before 0.38 s
REFERENCE_SAMPLES = 101  # 0 .. 1 s every 0.01 s, compared with the SciPy model

ENERGY_TOLERANCE = 1e-8  # [J]
CLOSURE_TOLERANCE = 1e-10  # [m]
REFERENCE_TOLERANCE = 1e-7  # [rad], [m]
FORMULATION_TOLERANCE = 1e-9  # [rad], [m]

# Sinusoidal open-loop torques sampled every 50 ms (8 to 13 samples a period) and
# interpolated linearly: both models play the same piecewise-linear torques, whose
# kinks fall on RK4 step ends (and cost DOP853 little at this spacing).
TORQUE_AMPLITUDE = np.array([0.6, -0.4, 0.5])  # [N m]
TORQUE_FREQUENCY = np.array([1.5, 2.0, 2.5])  # [Hz]
TORQUE_PHASE = np.array([0.0, 1.0, 2.0])  # [rad]
DAMPING = np.array([0.02, 0.03, 0.01])  # [N m s / rad]


CASES = ("free fall", "sinusoid", "sinusoid + damping")


def _zeros():
    return jnp.zeros(3, jnp.float64)


def _with_damping(params, damping):
    return params._replace(inertia=params.inertia._replace(joint_damping=jnp.asarray(damping)))


def _torque_samples():
    times = np.linspace(0.0, 2.0, 41)
    phase = 2.0 * np.pi * TORQUE_FREQUENCY * times[:, None] + TORQUE_PHASE
    return times, TORQUE_AMPLITUDE * np.sin(phase)


def _open_loop_runs(model, num_steps):
    """`CASES` from home at rest: one compiled `simulate` (OpenLoop's samples and the
    parameters are leaves), run three times (a vmapped batch would compile slower)."""
    times, torques = _torque_samples()
    times, torques = jnp.asarray(times), jnp.asarray(torques)
    params = canonical_params()
    cases = {
        "free fall": (params, jnp.zeros_like(torques)),
        "sinusoid": (params, torques),
        "sinusoid + damping": (_with_damping(params, DAMPING), torques),
    }
    zero = _zeros()
    runs = {}
    for name, (case_params, case_torques) in cases.items():
        sim = Simulation(
            model,
            OpenLoop(times, case_torques),
            case_params,
            Gains(zero, zero),
            JointSetpoint(zero),
            InitialState(home_pose(), zero),
            ideal_actuation(),
            jnp.asarray(DT),
            num_steps=num_steps,
            save_every=SAVE_EVERY,
        )
        trajectory = simulate(sim)
        runs[name] = jax.tree_util.tree_map(np.asarray, trajectory)
    return runs


@pytest.fixture(scope="module")
def constrained_runs():
    return _open_loop_runs(ConstrainedModel(), LONG_STEPS)


@pytest.fixture(scope="module")
def task_runs():
    return _open_loop_runs(TaskModel(), TASK_STEPS)


@pytest.fixture(scope="module")
def pd_run():
    """PD from home to a step target, 0.45 s at dt = 1e-3 s (`test_gradients`' compile)."""
    gains = Gains(*(jnp.asarray(g) for g in PD_GAINS))
    target = jnp.asarray(home_theta() + PD_STEP)
    trajectory = simulate(pd_simulation(canonical_params(), gains, target))
    return jax.tree_util.tree_map(np.asarray, trajectory)


# --- The SciPy model ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def robot():
    return reference.ReferenceRobot.from_toml(canonical_path())


def _reference_run(robot, torque=None, damping=None):
    if damping is not None:
        robot = dataclasses.replace(robot, joint_damping=damping)
    q0 = reference.assemble(robot, np.asarray(home_pose()))
    t_eval = np.linspace(0.0, 1.0, REFERENCE_SAMPLES)
    return reference.simulate(robot, q0, np.zeros(9), t_eval, torque)


def _interpolated_torque(t, theta, theta_rate):
    times, torques = _torque_samples()
    return np.array([np.interp(t, times, torques[:, i]) for i in range(3)])


@pytest.fixture(scope="module")
def reference_runs(robot):
    kp, kd = PD_GAINS
    target = home_theta() + PD_STEP
    pd_times = np.linspace(0.0, PD_STEPS * PD_DT, PD_STEPS + 1)
    pd_start = reference.assemble(robot, np.asarray(home_pose()))
    return {
        "free fall": _reference_run(robot),
        "sinusoid + damping": _reference_run(robot, _interpolated_torque, DAMPING),
        "pd": reference.simulate(
            robot, pd_start, np.zeros(9), pd_times, lambda t, th, thd: kp * (target - th) - kd * thd
        ),
    }


# --- 1. Energy ------------------------------------------------------------------------------


def test_constrained_free_fall_conserves_energy_over_2_s(constrained_runs):
    run = constrained_runs["free fall"]
    assert run.t[-1] == pytest.approx(2.0)
    assert np.all(run.status == OK)
    drift = np.max(np.abs(run.energy - run.energy[0]))
    assert drift < ENERGY_TOLERANCE, drift  # measured 2e-12 J
    np.testing.assert_array_equal(run.work, 0.0)


def test_task_free_fall_conserves_energy_until_it_stops(task_runs):
    run = task_runs["free fall"]
    assert np.any(run.status != OK)
    drift = np.max(np.abs(run.energy - run.energy[0]))  # frozen after the stop
    assert drift < ENERGY_TOLERANCE, drift  # measured 3.6e-9 J, reached just before the stop


@pytest.mark.parametrize("formulation", ["constrained", "task"])
def test_energy_change_equals_actuator_work(formulation, constrained_runs, task_runs):
    run = (constrained_runs if formulation == "constrained" else task_runs)["sinusoid"]
    assert np.ptp(run.work) > 0.1  # [J] the torques do work worth checking
    balance = np.max(np.abs(run.energy - run.energy[0] - run.work))
    assert balance < ENERGY_TOLERANCE, balance  # measured 3.6e-12 J, 4.2e-9 J (task)


def test_energy_change_equals_pd_work(pd_run):
    assert np.all(pd_run.status == OK)
    assert np.ptp(pd_run.work) > 0.05  # [J]
    balance = np.max(np.abs(pd_run.energy - pd_run.energy[0] - pd_run.work))
    assert balance < ENERGY_TOLERANCE, balance  # measured 8.5e-11 J at dt = 1e-3 s


def test_damping_dissipates_as_in_the_reference_model(constrained_runs, reference_runs):
    run = constrained_runs["sinusoid + damping"]
    dissipated = -(run.energy - run.energy[0] - run.work)  # [J]
    assert dissipated[-1] > 0.05
    assert np.all(np.diff(dissipated) >= -ENERGY_TOLERANCE)  # a loss, never a gain
    loss = reference_runs["sinusoid + damping"]["damping_loss"]  # integrated by the SciPy model
    np.testing.assert_allclose(dissipated[:REFERENCE_SAMPLES], loss, rtol=0, atol=1e-8)  # 7e-11


# --- 2. Loop closure ------------------------------------------------------------------------


def test_loops_stay_closed_along_every_trajectory(constrained_runs, task_runs, pd_run):
    runs = [*constrained_runs.values(), *task_runs.values(), pd_run]
    for run in runs:
        assert np.all(np.isfinite(run.theta))
        assert np.max(run.closure) < CLOSURE_TOLERANCE, np.max(run.closure)


# --- 3. The SciPy model ---------------------------------------------------------------------


@pytest.mark.parametrize("case", ["free fall", "sinusoid + damping", "pd"])
def test_constrained_model_matches_reference(case, constrained_runs, pd_run, reference_runs):
    run = pd_run if case == "pd" else constrained_runs[case]
    expected = reference_runs[case]
    n = len(expected["t"])
    np.testing.assert_allclose(run.t[:n], expected["t"], atol=1e-12)
    # measured 1.3e-12 (free fall), 5.6e-10 (sinusoid + damping), 1.1e-11 rad (PD)
    assert np.max(np.abs(run.theta[:n] - expected["theta"])) < REFERENCE_TOLERANCE
    assert np.max(np.abs(run.pose[:n] - expected["pose"])) < REFERENCE_TOLERANCE
    assert np.max(np.abs(run.theta_rate[:n] - expected["thetadot"])) < 1e-6  # [rad/s]
    assert np.max(np.abs(run.energy[:n] - expected["energy"])) < 1e-8  # [J]


def _changes(t, values):
    """Intervals `(t_k, t_k+1]` (as `t_k+1`) where `values` (N,) changes."""
    return t[1:][np.diff(values) != 0]


def test_constrained_free_fall_reports_mode_changes_at_reference_events(
    constrained_runs, reference_runs
):
    run = constrained_runs["free fall"]
    expected = reference_runs["free fall"]
    n = REFERENCE_SAMPLES
    t = run.t[:n]
    step = t[1] - t[0]
    crossings = []
    for chain in range(3):
        ours = _changes(t, run.working_modes[:n, chain])
        theirs = expected["type_i_times"][chain]
        assert len(ours) == len(theirs), (chain, ours, theirs)
        assert np.all((ours - step < theirs) & (theirs <= ours)), (chain, ours, theirs)
        crossings.extend(theirs)
    np.testing.assert_allclose(sorted(crossings), [0.379386, 0.765, 0.971], atol=2e-3)
    ours = _changes(t, run.assembly_sign[:n])
    theirs = expected["type_ii_times"]
    assert len(ours) == len(theirs) and np.all((ours - step < theirs) & (theirs <= ours))
    np.testing.assert_allclose(theirs, [0.423106, 0.797], atol=2e-3)


# --- 4. The two formulations ----------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
def test_formulations_agree_where_the_task_model_runs(case, constrained_runs, task_runs):
    fast, robust = task_runs[case], constrained_runs[case]
    running = fast.status == OK
    assert running.sum() > 20  # samples, 0.2 s at least
    n = len(fast.t)
    for field in ("theta", "pose", "theta_rate", "pose_rate"):
        error = np.max(np.abs(getattr(fast, field)[running] - getattr(robust, field)[:n][running]))
        # measured 6e-12 rad, 3e-13 m, 1.7e-9 rad/s, 1.2e-10 m/s (free fall)
        assert error < FORMULATION_TOLERANCE * (10 if "rate" in field else 1), (field, error)


def test_task_model_stops_at_type_i_before_the_first_crossing(task_runs, reference_runs):
    run = task_runs["free fall"]
    first_crossing = min(t[0] for t in reference_runs["free fall"]["type_i_times"] if len(t))
    stop = np.flatnonzero(run.status != OK)[0]  # the first sample after the stop
    assert run.status[stop] == TYPE_I_SINGULAR
    assert np.all(run.status[stop:] == TYPE_I_SINGULAR)
    assert run.t[stop - 1] < first_crossing < run.t[stop] + 0.01
    # the state is held where the model stopped: finite, short of the singularity
    assert np.all(np.isfinite(run.final_state.position))
    assert np.all(np.isfinite(run.final_state.velocity))
    np.testing.assert_array_equal(run.final_state.position, run.pose[-1])
    threshold = TaskModel().type_i_threshold
    assert np.all(run.type_i_margin[stop:] >= threshold)
    assert np.all(run.type_i_margin[stop:] < 1.2 * threshold)
    np.testing.assert_array_equal(run.working_modes, 1.0)  # never crossed


# --- 5. Structure of the terms --------------------------------------------------------------


def _lopsided_params():
    """Canonical geometry with unequal chains and offset centres of mass, damping on."""
    g = canonical_params().geometry
    return make_params(
        base=g.base,
        platform=g.platform,
        proximal_length=[0.4, 0.42, 0.38],
        distal_length=[0.41, 0.4, 0.39],
        rotor=[0.1, 0.07, 0.12],
        proximal_mass=[0.2, 0.25, 0.15],
        distal_mass=[0.18, 0.22, 0.2],
        proximal_com=[0.5, 0.3, 0.6],
        distal_com=[0.45, 0.55, 0.7],
        proximal_inertia=[0.003, 0.002, 0.004],
        distal_inertia=[0.0025, 0.003, 0.002],
        platform_mass=0.3,
        platform_inertia=0.1,
        joint_damping=DAMPING,
        gravity=[0.3, -9.81],
        dtype=jnp.float64,
    )


def _reference_robot(params):
    g, i = params.geometry, params.inertia
    return reference.ReferenceRobot(
        base=g.base,
        platform=g.platform,
        proximal_length=g.proximal_length,
        distal_length=g.distal_length,
        working_modes=g.working_modes,
        rotor=i.rotor,
        proximal_mass=i.proximal_mass,
        distal_mass=i.distal_mass,
        platform_mass=i.platform_mass,
        platform_inertia=i.platform_inertia,
        joint_damping=i.joint_damping,
        gravity=params.gravity,
        proximal_com=i.proximal_com,
        distal_com=i.distal_com,
        proximal_inertia=i.proximal_inertia,
        distal_inertia=i.distal_inertia,
    )


def _random_states(count, seed):
    """Poses near home (regular, working modes (1, 1, 1)), twists and torques."""
    rng = np.random.default_rng(seed)
    poses = np.asarray(home_pose()) + rng.uniform(-1, 1, (count, 3)) * [0.08, 0.08, 0.3]
    return poses, rng.normal(size=(count, 3)), rng.normal(size=(count, 3))


def _feedback(observation):
    """Torques (3,) that depend on every part of an observation."""
    theta, theta_rate, pose, pose_rate = observation
    return jnp.tanh(theta) - 0.3 * theta_rate + 0.2 * pose - 0.1 * pose_rate


def _terms_at(params, pose, pose_rate, tau):
    """Everything the structure tests compare at one state, by two routes each."""
    a = reduced.assemble(params, pose, pose_rate)
    q, qdot, terms = a.q, a.qdot, a.terms
    out = dict(q=q, qdot=qdot, tau=tau)
    # rigid bodies
    mass = bodies.mass_matrix(params, q)
    mass_rate = jax.jvp(lambda q: bodies.mass_matrix(params, q), (q,), (qdot,))[1]
    quadratic = jax.grad(lambda q: qdot @ bodies.mass_matrix(params, q) @ qdot)(q)
    out.update(
        mass=mass,
        kinetic=bodies.kinetic_energy(params, q, qdot),
        velocity_forces=bodies.velocity_forces(params, q, qdot),
        christoffel=mass_rate @ qdot - 0.5 * quadratic,
        gravity=bodies.applied_forces(params, q, jnp.zeros(9), jnp.zeros(3)),
        minus_grad_potential=-jax.grad(lambda q: bodies.potential_energy(params, q))(q),
    )
    # task space: G = dq/dX by autodiff of inverse kinematics, J of the screw kinematics
    g = jax.jacfwd(lambda x: reduced.assemble(params, x, pose_rate).q)(pose)
    theta = q[:3]
    jq = jacobian_q_diagonal(params.geometry, pose, theta)
    out.update(
        task_mass=terms.mass,
        task_bias=terms.bias,
        jacobian=terms.jacobian,
        ik_jacobian=g,
        screw_jacobian=jacobian_x(params.geometry, pose, theta) / jq[:, None],
    )

    # Lagrange's equations of T(X, Xdot), V(X) through inverse kinematics:
    # M_X = d2T/dXdot2, b_X = d2T/dXdot dX Xdot - dT/dX + dV/dX + J^T (c thetadot).
    def kinetic(x, xdot):
        b = reduced.assemble(params, x, xdot)
        return bodies.kinetic_energy(params, b.q, b.qdot)

    def potential(x):
        return bodies.potential_energy(params, reduced.assemble(params, x, pose_rate).q)

    momentum = jax.grad(kinetic, 1)
    out.update(
        lagrange_mass=jax.jacfwd(momentum, 1)(pose, pose_rate),
        lagrange_bias=jax.jacfwd(momentum, 0)(pose, pose_rate) @ pose_rate
        - jax.grad(kinetic, 0)(pose, pose_rate)
        + jax.grad(potential)(pose)
        + terms.jacobian.T @ (params.inertia.joint_damping * qdot[:3]),
    )
    # joint space
    joint_mass, joint_bias = reduced.joint_space_terms(terms)
    pose_accel = reduced.pose_acceleration(terms, tau)
    out.update(
        joint_mass=joint_mass,
        joint_bias=joint_bias,
        joint_accel_task=terms.jacobian @ pose_accel + terms.rate_bias[:, 0],
    )
    # forward then inverse dynamics in both formulations; thetaddot and Xddot from the
    # observation along the flow, (d/dt) observe(state)
    for name, model, state in (
        ("constrained", ConstrainedModel(), Phase(q, qdot)),
        ("task", TaskModel(), Phase(pose, pose_rate)),
    ):
        rates = model.vector_field(params, state, tau)
        observation, flow = jax.jvp(functools.partial(model.observe, params), (state,), (rates,))
        out[f"{name}_controlled"] = model.controlled_rates(params, state, _feedback)
        out[f"{name}_apart"] = (
            model.vector_field(params, state, _feedback(observation)),
            observation,
            _feedback(observation),
        )
        out[f"{name}_pose_accel"] = flow.pose_rate
        out[f"{name}_joint_accel"] = flow.theta_rate
        out[f"{name}_tau_joint"] = model.inverse_dynamics(params, observation, flow.theta_rate)
        out[f"{name}_tau_task"] = model.inverse_dynamics_task(params, observation, flow.pose_rate)
        if name == "constrained":
            accel = rates.velocity
            phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
            out.update(
                accel=accel,
                phi_q=phi_q,
                closure_accel=phi_q @ accel + bodies.constraint_bias(params, q, qdot).reshape(6),
                constraint_force=mass @ accel
                + bodies.velocity_forces(params, q, qdot)
                - bodies.applied_forces(params, q, qdot, tau),
            )
    return out


@pytest.fixture(scope="module")
def regular():
    """`_terms_at` of 4 regular states of the lopsided robot (one compile; vmap compiles
    slower), a list of dicts of arrays."""
    terms_at = jax.jit(_terms_at)
    params = _lopsided_params()
    states = zip(*_random_states(4, seed=0), strict=True)
    return [
        jax.tree_util.tree_map(np.asarray, terms_at(params, *map(jnp.asarray, state)))
        for state in states
    ]


def test_mass_matrix_is_symmetric_positive_definite(regular):
    for s in regular:
        np.testing.assert_array_equal(s["mass"], s["mass"].T)
        assert np.linalg.eigvalsh(s["mass"]).min() > 1e-3  # [kg m^2]
        np.testing.assert_allclose(
            s["kinetic"], 0.5 * s["qdot"] @ s["mass"] @ s["qdot"], rtol=1e-14
        )


def test_velocity_forces_are_the_christoffel_form_of_the_mass_matrix(regular):
    for s in regular:
        assert np.max(np.abs(s["velocity_forces"])) > 1e-3  # not trivially zero
        np.testing.assert_allclose(s["velocity_forces"], s["christoffel"], rtol=1e-13, atol=1e-14)


def test_gravity_is_minus_the_gradient_of_the_potential(regular):
    for s in regular:
        np.testing.assert_allclose(s["gravity"], s["minus_grad_potential"], rtol=1e-14, atol=1e-14)


def test_task_terms_against_autodiff_of_inverse_kinematics(regular):
    for s in regular:
        g = s["ik_jacobian"]  # dq/dX
        np.testing.assert_allclose(s["task_mass"], g.T @ s["mass"] @ g, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s["jacobian"], g[:3], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s["jacobian"], s["screw_jacobian"], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(g @ s["qdot"][6:], s["qdot"], rtol=1e-12, atol=1e-14)


def test_task_terms_are_lagranges_equations_of_the_reduced_lagrangian(regular):
    for s in regular:
        np.testing.assert_allclose(s["task_mass"], s["lagrange_mass"], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s["task_bias"], s["lagrange_bias"], rtol=1e-11, atol=1e-12)


def test_joint_space_terms_are_the_task_terms_mapped_by_j(regular):
    for s in regular:
        j_inv = np.linalg.inv(s["jacobian"])
        np.testing.assert_allclose(s["joint_mass"], j_inv.T @ s["task_mass"] @ j_inv, rtol=1e-12)
        # M_theta thetaddot + b_theta = tau for the thetaddot of the forward dynamics
        balance = s["joint_mass"] @ s["joint_accel_task"] + s["joint_bias"]
        np.testing.assert_allclose(balance, s["tau"], rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("formulation", ["constrained", "task"])
def test_inverse_dynamics_recovers_the_torques_of_forward_dynamics(regular, formulation):
    for s in regular:
        for space in ("joint", "task"):
            torque = s[f"{formulation}_tau_{space}"]
            np.testing.assert_allclose(torque, s["tau"], rtol=1e-10, atol=1e-11)
        # the same accelerations in both formulations at the same state
        for kind in ("pose", "joint"):
            np.testing.assert_allclose(
                s[f"{formulation}_{kind}_accel"],
                s[f"constrained_{kind}_accel"],
                rtol=1e-11,
                atol=1e-11,
            )


@pytest.mark.parametrize("formulation", ["constrained", "task"])
def test_controlled_rates_are_the_observation_torque_and_vector_field_apart(regular, formulation):
    """`controlled_rates` (one evaluation of the kinematics for the task model) against
    `observe`, the controller and `vector_field` called one after another."""
    for s in regular:
        jax.tree_util.tree_map(
            lambda shared, apart: np.testing.assert_allclose(shared, apart, rtol=1e-13, atol=1e-13),
            s[f"{formulation}_controlled"],
            s[f"{formulation}_apart"],
        )


def test_constrained_accelerations_satisfy_the_constraints_with_multipliers(regular):
    for s in regular:
        assert np.max(np.abs(s["closure_accel"])) < 1e-11  # [m/s^2]
        # M qddot + h - Q is a constraint force Phi_q^T lambda
        multipliers, *_ = np.linalg.lstsq(s["phi_q"].T, s["constraint_force"], rcond=None)
        np.testing.assert_allclose(s["phi_q"].T @ multipliers, s["constraint_force"], atol=1e-11)


def _dense_accelerations(params, q, qdot, tau, baumgarte=(0.0, 0.0)):
    """`qddot` (9,) of the dense 18x18 KKT system, `Phi_q` and its bias by autodiff of the
    constraints, solved by `jnp.linalg.solve` (differentiated by JAX's own rule)."""

    def phi_q(q):
        return jax.jacobian(lambda q: bodies.constraints(params, q).ravel())(q)

    alpha, beta = baumgarte
    jac = phi_q(q)
    closure = (
        -jax.jvp(lambda q: phi_q(q) @ qdot, (q,), (qdot,))[1]
        - 2.0 * alpha * jac @ qdot
        - beta**2 * bodies.constraints(params, q).ravel()
    )
    forces = bodies.applied_forces(params, q, qdot, tau) - bodies.velocity_forces(params, q, qdot)
    kkt = jnp.block([[bodies.mass_matrix(params, q), jac.T], [jac, jnp.zeros((6, 6))]])
    return jnp.linalg.solve(kkt, jnp.concatenate([forces, closure]))[:9]


@pytest.mark.parametrize("baumgarte", [(0.0, 0.0), (20.0, 30.0)])
def test_constrained_accelerations_and_derivatives_match_the_dense_kkt_solve(regular, baumgarte):
    """The accelerations (with and without Baumgarte terms) and their implicit tangent
    (forward mode, and its transpose: reverse mode) against a dense solve and its
    derivative, in every input of one drifted state and in the platform mass."""
    params = _lopsided_params()
    s = regular[0]
    model = ConstrainedModel(baumgarte=baumgarte)

    def ours(platform_mass, q, qdot, tau):
        p = params._replace(inertia=params.inertia._replace(platform_mass=platform_mass))
        return model.vector_field(p, Phase(q, qdot), tau).velocity

    def dense(platform_mass, q, qdot, tau):
        p = params._replace(inertia=params.inertia._replace(platform_mass=platform_mass))
        return _dense_accelerations(p, q, qdot, tau, baumgarte)

    # off the constraint manifold, so that the Baumgarte terms act
    q = jnp.asarray(s["q"]) + 1e-3 * jnp.arange(9)
    qdot = jnp.asarray(s["qdot"]) + 1e-2 * jnp.arange(9)
    args = (params.inertia.platform_mass, q, qdot, jnp.asarray(s["tau"]))
    expected = jax.jit(dense)(*args)
    np.testing.assert_allclose(
        jax.jit(ours)(*args), expected, rtol=0, atol=1e-10 * np.max(np.abs(expected))
    )
    argnums = tuple(range(4))
    expected = jax.jit(jax.jacfwd(dense, argnums))(*args)
    for derivative in (jax.jacfwd, jax.jacrev):
        got = jax.jit(derivative(ours, argnums))(*args)
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_allclose(g, e, rtol=1e-9, atol=1e-9 * np.max(np.abs(e)))


def _reference_accelerations(params, q, qdot, tau):
    """`(theta, psi, X)` accelerations (9,) of the SciPy model at one of our states."""
    relative = np.concatenate([q[:3], q[3:6] - q[:3], q[6:]])
    relative_rate = np.concatenate([qdot[:3], qdot[3:6] - qdot[:3], qdot[6:]])
    accel, _ = reference.accelerations(_reference_robot(params), relative, relative_rate, tau)
    return np.concatenate([accel[:3], accel[3:6] + accel[:3], accel[6:]])


def _singular_states(reference_runs):
    """States of the SciPy free fall (canonical-1) next to its singularities."""
    run = reference_runs["free fall"]
    states = []
    for time in (0.38, 0.42, 0.77, 0.8, 0.97):
        k = int(np.argmin(np.abs(run["t"] - time)))
        q, qd = run["q"][k], run["qd"][k]
        ours = np.concatenate([q[:3], q[3:6] + q[:3], q[6:]])
        ours_rate = np.concatenate([qd[:3], qd[3:6] + qd[:3], qd[6:]])
        states.append((ours, ours_rate))
    return states


def test_constrained_accelerations_match_reference_also_next_to_singularities(
    regular, reference_runs
):
    field = jax.jit(ConstrainedModel().vector_field)
    rng = np.random.default_rng(2)
    cases = [(_lopsided_params(), s["q"], s["qdot"], s["tau"]) for s in regular]
    singular = _singular_states(reference_runs)
    cases += [(canonical_params(), q, qd, rng.normal(size=3)) for q, qd in singular]
    for params, q, qdot, tau in cases:
        state = Phase(jnp.asarray(q), jnp.asarray(qdot))
        accel = np.asarray(field(params, state, jnp.asarray(tau)).velocity)
        expected = _reference_accelerations(params, q, qdot, tau)
        scale = np.max(np.abs(expected))
        np.testing.assert_allclose(accel, expected, rtol=1e-9, atol=1e-10 * scale)
    type_i = [np.min(np.abs(np.sin(q[3:6] - q[:3]))) for q, _ in singular]
    assert min(type_i) < 0.02  # a state within 0.02 of a type I singularity


# --- 6. The command line --------------------------------------------------------------------


def test_cli_simulates_canonical_1_through_the_singularities(tmp_path, capsys, reference_runs):
    out = tmp_path / "free_fall.npz"
    assert main(["simulate", str(canonical_path()), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    arrays, metadata = load_npz(out)
    assert metadata["formulation"] == "constrained" and metadata["status"] == OK
    assert arrays["t"][-1] == pytest.approx(1.0)
    assert np.all(arrays["status"] == OK)
    for name in ("theta", "theta_rate", "pose", "pose_rate", "energy"):
        assert np.all(np.isfinite(arrays[name])), name
    assert np.max(arrays["closure"]) < CLOSURE_TOLERANCE
    assert np.max(np.abs(arrays["energy"] - arrays["energy"][0])) < 1e-6  # [J] at dt = 1e-3
    # "t = 0.38 s: type I singularity crossed: chain 3 +1 -> -1", at the first sample
    # (every 1 ms) after the event, to 4 digits; the chains counted from 1
    type_i = [
        (float(m[1]), int(m[2]) - 1)
        for m in re.finditer(r"t = (\S+) s: type I singularity crossed: chain (\d) ", printed)
    ]
    type_ii = [
        float(m[1])
        for m in re.finditer(r"t = (\S+) s: type II singularity crossed: assembly mode", printed)
    ]
    expected = reference_runs["free fall"]
    events = sorted((t, c) for c, times in enumerate(expected["type_i_times"]) for t in times)
    assert [c for _, c in type_i] == [c for _, c in events], (type_i, events)
    np.testing.assert_allclose([t for t, _ in type_i], [t for t, _ in events], atol=1.5e-3)
    np.testing.assert_allclose(type_ii, expected["type_ii_times"], atol=1.5e-3)
    assert "status: ok" in printed


def test_constrained_projection_tangent_matches_central_differences_of_its_iterations():
    """`settle`'s implicit tangent (forward and reverse mode) against central differences
    of the Gauss-Newton iterations themselves, from a drifted state of the lopsided robot,
    in a random direction of the state, of the link lengths, the base and the inertias.
    The tangent leaves out terms in the residuals the projection removes: their share is
    linear in the drift (1.6e-9 of the tangent at a drift of 1e-9, 1.6e-7 at 1e-7, 1.6e-5
    at 1e-5; a step of RK4 at dt = 1 ms drifts by about 4e-14)."""
    params, model = _lopsided_params(), ConstrainedModel()
    start = model.initial_state(params, jnp.asarray(home_pose()) + 0.02, jnp.ones(3))
    rng = np.random.default_rng(3)
    drifted = Phase(start.position + 1e-7 * rng.normal(size=9), start.velocity)
    zeros = jax.tree_util.tree_map(jnp.zeros_like, params)
    direction = (
        zeros._replace(
            geometry=zeros.geometry._replace(
                proximal_length=jnp.asarray(rng.normal(size=3)),
                distal_length=jnp.asarray(rng.normal(size=3)),
                base=jnp.asarray(rng.normal(size=(3, 2))),
            ),
            inertia=zeros.inertia._replace(
                platform_mass=jnp.asarray(rng.normal()),
                proximal_mass=jnp.asarray(rng.normal(size=3)),
            ),
        ),
        Phase(jnp.asarray(rng.normal(size=9)), jnp.asarray(rng.normal(size=9))),
    )

    def project(params, state):
        return jnp.concatenate(model.project(params, state))

    h = 1e-6
    shifted = [
        jax.tree_util.tree_map(lambda x, d, s=s: x + s * h * d, (params, drifted), direction)
        for s in (1, -1)
    ]
    central = (jax.jit(project)(*shifted[0]) - jax.jit(project)(*shifted[1])) / (2 * h)
    forward = jax.jit(lambda: jax.jvp(project, (params, drifted), direction)[1])()
    np.testing.assert_allclose(forward, central, rtol=0, atol=4e-7 * np.max(np.abs(central)))
    # reverse mode: <w, J d> from the cotangent equals the forward-mode projection
    w = jnp.asarray(rng.normal(size=18))
    cotangent = jax.jit(jax.grad(lambda p, s: w @ project(p, s), argnums=(0, 1)))(params, drifted)
    pairing = sum(
        jnp.vdot(c, d)
        for c, d in zip(jax.tree.leaves(cotangent), jax.tree.leaves(direction), strict=True)
    )
    assert float(pairing) == pytest.approx(float(w @ forward), rel=1e-10)


def test_constrained_settle_is_project_then_status_with_the_dense_cholesky_pivot():
    """`settle` shares the projection's factor with the status: the same state as `project`,
    and the status of the smallest pivot of a dense Cholesky of `Phi_q M^-1 Phi_q^T`
    (Phi_q by autodiff of the constraints), thresholds just below and above it."""
    params = canonical_params()
    model = ConstrainedModel()
    start = model.initial_state(params, jnp.asarray(home_pose()) + 0.02, jnp.ones(3))
    drifted = Phase(start.position + 1e-4 * jnp.arange(9), start.velocity)
    settled, status = jax.jit(model.settle)(params, drifted)
    projected = jax.jit(model.project)(params, drifted)
    np.testing.assert_array_equal(np.asarray(settled.position), np.asarray(projected.position))
    np.testing.assert_array_equal(np.asarray(settled.velocity), np.asarray(projected.velocity))
    assert int(status) == OK
    q = np.asarray(settled.position)
    phi_q = np.asarray(jax.jacobian(lambda q: bodies.constraints(params, q).ravel())(q))
    schur = phi_q @ np.linalg.solve(np.asarray(bodies.mass_matrix(params, q)), phi_q.T)
    pivot = np.min(np.diag(np.linalg.cholesky(schur)))
    for threshold, expected in ((0.999 * pivot, OK), (1.001 * pivot, CONSTRAINT_SINGULAR)):
        strict = dataclasses.replace(model, pivot_threshold=float(threshold))
        assert int(strict.settle(params, drifted)[1]) == expected
        assert int(strict.status(params, settled)) == expected


@pytest.mark.parametrize("iterations", [0, 1.5])
def test_constrained_model_rejects_projection_iterations_other_than_a_positive_integer(iterations):
    with pytest.raises(ValueError, match=rf"projection_iterations={iterations}: give an integer"):
        ConstrainedModel(projection_iterations=iterations)
