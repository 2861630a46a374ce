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

Canonical-1 released from home under gravity passes a type I singularity of chain 2
at t = 0.379386 s (working mode +1 -> -1), a type II singularity at 0.423106 s,
and more of both later (see `FREE_FALL_*`), all located by the SciPy model.

Every simulation of a configuration is compiled once (a module fixture): the
constrained model in one `simulate_batch` of three open-loop cases, the task
model in another, the PD case on its own.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model as reference
from helpers import canonical_params, canonical_path, home_pose

from rrr3jax.cli import main
from rrr3jax.controllers import PD, Gains, JointSetpoint, OpenLoop
from rrr3jax.dynamics import bodies, reduced
from rrr3jax.dynamics.base import OK, TYPE_I_SINGULAR
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.kinematics.jacobians import jacobian_q_diagonal, jacobian_x
from rrr3jax.params import make_params
from rrr3jax.phase import Phase
from rrr3jax.results import load_npz
from rrr3jax.simulate import ideal_actuation, simulate

DT = 1e-4  # [s] RK4 step of every simulation here but the CLI's (its config says 1e-3)
SAVE_EVERY = 100  # samples every 0.01 s
LONG_STEPS = 20_000  # 2 s, the constrained model
TASK_STEPS = 5_000  # 0.5 s, the task model stops before 0.38 s
PD_STEPS = 10_000  # 1 s
REFERENCE_SAMPLES = 101  # 0 .. 1 s every 0.01 s, compared with the SciPy model

ENERGY_TOLERANCE = 1e-8  # [J]
CLOSURE_TOLERANCE = 1e-10  # [m]
REFERENCE_TOLERANCE = 1e-7  # [rad], [m]
FORMULATION_TOLERANCE = 1e-9  # [rad], [m]

# Sinusoidal open-loop torques, sampled every 1 ms and interpolated linearly (both
# models play the same piecewise-linear torques; the kinks fall on RK4 step ends).
TORQUE_AMPLITUDE = np.array([0.6, -0.4, 0.5])  # [N m]
TORQUE_FREQUENCY = np.array([1.5, 2.0, 2.5])  # [Hz]
TORQUE_PHASE = np.array([0.0, 1.0, 2.0])  # [rad]
DAMPING = np.array([0.02, 0.03, 0.01])  # [N m s / rad]

PD_GAINS = (np.full(3, 30.0), np.full(3, 3.0))  # [N m / rad], [N m s / rad]
PD_STEP = np.array([0.1, -0.1, 0.05])  # target minus home angles [rad]

CASES = ("free fall", "sinusoid", "sinusoid + damping")


def _zeros():
    return jnp.zeros(3, jnp.float64)


def _with_damping(params, damping):
    return params._replace(inertia=params.inertia._replace(joint_damping=jnp.asarray(damping)))


def _torque_samples():
    times = np.linspace(0.0, 2.0, 2001)
    phase = 2.0 * np.pi * TORQUE_FREQUENCY * times[:, None] + TORQUE_PHASE
    return times, TORQUE_AMPLITUDE * np.sin(phase)


def _batch(*trees):
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *trees)


def _case(trajectories, index):
    return jax.tree_util.tree_map(lambda leaf: np.asarray(leaf[index]), trajectories)


def _open_loop_batch(model, num_steps):
    """`simulate_batch` of `CASES` from home at rest, one compile."""
    params = canonical_params()
    times, torques = _torque_samples()
    controllers = [
        OpenLoop(jnp.asarray(times), jnp.zeros_like(jnp.asarray(torques))),
        OpenLoop(jnp.asarray(times), jnp.asarray(torques)),
        OpenLoop(jnp.asarray(times), jnp.asarray(torques)),
    ]
    params_batch = _batch(params, params, _with_damping(params, DAMPING))
    # OpenLoop's samples are leaves; simulate_batch keeps the controller unbatched,
    # so vmap simulate over the controller as well.
    zero = _zeros()

    def run(params, controller):
        return simulate(
            model,
            controller,
            params,
            Gains(zero, zero),
            JointSetpoint(zero),
            home_pose(),
            zero,
            ideal_actuation(),
            DT,
            num_steps=num_steps,
            save_every=SAVE_EVERY,
        )

    trajectories = jax.jit(jax.vmap(run))(params_batch, _batch(*controllers))
    return {name: _case(trajectories, i) for i, name in enumerate(CASES)}


@pytest.fixture(scope="module")
def constrained_runs():
    return _open_loop_batch(ConstrainedModel(), LONG_STEPS)


@pytest.fixture(scope="module")
def task_runs():
    return _open_loop_batch(TaskModel(), TASK_STEPS)


def _pd_target():
    model = ConstrainedModel()
    params = canonical_params()
    home = model.observe(params, model.initial_state(params, home_pose(), _zeros())).theta
    return np.asarray(home) + PD_STEP


@pytest.fixture(scope="module")
def pd_run():
    zero = _zeros()
    trajectory = simulate(
        ConstrainedModel(),
        PD(),
        canonical_params(),
        Gains(*(jnp.asarray(g) for g in PD_GAINS)),
        JointSetpoint(jnp.asarray(_pd_target())),
        home_pose(),
        zero,
        ideal_actuation(),
        DT,
        num_steps=PD_STEPS,
        save_every=SAVE_EVERY,
    )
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
    target = _pd_target()
    return {
        "free fall": _reference_run(robot),
        "sinusoid + damping": _reference_run(robot, _interpolated_torque, DAMPING),
        "pd": _reference_run(robot, lambda t, th, thd: kp * (target - th) - kd * thd),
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
    assert drift < ENERGY_TOLERANCE, drift  # measured 4e-9 J, just before the stop


@pytest.mark.parametrize("formulation", ["constrained", "task"])
def test_energy_change_equals_actuator_work(formulation, constrained_runs, task_runs):
    run = (constrained_runs if formulation == "constrained" else task_runs)["sinusoid"]
    assert np.ptp(run.work) > 0.1  # [J] the torques do work worth checking
    balance = np.max(np.abs(run.energy - run.energy[0] - run.work))
    assert balance < ENERGY_TOLERANCE, balance


def test_energy_change_equals_pd_work(pd_run):
    assert np.all(pd_run.status == OK)
    assert np.ptp(pd_run.work) > 0.1  # [J]
    balance = np.max(np.abs(pd_run.energy - pd_run.energy[0] - pd_run.work))
    assert balance < ENERGY_TOLERANCE, balance


def test_damping_dissipates_as_in_the_reference_model(constrained_runs, reference_runs):
    run = constrained_runs["sinusoid + damping"]
    dissipated = -(run.energy - run.energy[0] - run.work)  # [J]
    assert dissipated[-1] > 0.05
    assert np.all(np.diff(dissipated) >= -ENERGY_TOLERANCE)  # a loss, never a gain
    loss = reference_runs["sinusoid + damping"]["damping_loss"]  # integrated by the SciPy model
    np.testing.assert_allclose(dissipated[:REFERENCE_SAMPLES], loss, rtol=0, atol=1e-8)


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
    n = REFERENCE_SAMPLES
    np.testing.assert_allclose(run.t[:n], expected["t"], atol=1e-12)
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
    """Assembled `(q, qdot, tau)` near home (regular), in working modes (1, 1, 1)."""
    rng = np.random.default_rng(seed)
    params = _lopsided_params()
    assemble = jax.jit(reduced.assemble)
    states = []
    for _ in range(count):
        pose = np.asarray(home_pose()) + rng.uniform(-1, 1, 3) * [0.08, 0.08, 0.3]
        a = assemble(params, jnp.asarray(pose), jnp.asarray(rng.normal(size=3)))
        states.append((np.asarray(a.q), np.asarray(a.qdot), rng.normal(size=3)))
    return states


REGULAR = _random_states(4, seed=0)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_mass_matrix_is_symmetric_positive_definite(q, qdot, tau):
    mass = np.asarray(bodies.mass_matrix(_lopsided_params(), jnp.asarray(q)))
    np.testing.assert_array_equal(mass, mass.T)
    assert np.linalg.eigvalsh(mass).min() > 1e-3  # [kg m^2]
    kinetic = bodies.kinetic_energy(_lopsided_params(), jnp.asarray(q), jnp.asarray(qdot))
    np.testing.assert_allclose(kinetic, 0.5 * qdot @ mass @ qdot, rtol=1e-14)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_velocity_forces_are_the_christoffel_form_of_the_mass_matrix(q, qdot, tau):
    params, q, qdot = _lopsided_params(), jnp.asarray(q), jnp.asarray(qdot)
    mass_rate = jax.jvp(lambda q: bodies.mass_matrix(params, q), (q,), (qdot,))[1]
    quadratic = jax.grad(lambda q: qdot @ bodies.mass_matrix(params, q) @ qdot)(q)
    expected = mass_rate @ qdot - 0.5 * quadratic
    np.testing.assert_allclose(bodies.velocity_forces(params, q, qdot), expected, atol=1e-13)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_gravity_is_minus_the_gradient_of_the_potential(q, qdot, tau):
    params, q = _lopsided_params(), jnp.asarray(q)
    gravity = bodies.applied_forces(params, q, jnp.zeros(9), jnp.zeros(3))
    expected = -jax.grad(lambda q: bodies.potential_energy(params, q))(q)
    np.testing.assert_allclose(gravity, expected, atol=1e-13)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_task_terms_against_autodiff_of_inverse_kinematics(q, qdot, tau):
    params, pose, pose_rate = _lopsided_params(), jnp.asarray(q[6:]), jnp.asarray(qdot[6:])
    terms = reduced.assemble(params, pose, pose_rate).terms
    # G = dq/dX of the assembled configuration, from autodiff of inverse kinematics
    g = jax.jacfwd(lambda x: reduced.assemble(params, x, pose_rate).q)(pose)
    mass = bodies.mass_matrix(params, jnp.asarray(q))
    np.testing.assert_allclose(terms.mass, g.T @ mass @ g, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(terms.jacobian, g[:3], rtol=1e-12, atol=1e-14)
    # ... and J = dtheta/dX = Jq^-1 Jx of the screw kinematics
    theta = jnp.asarray(q[:3])
    screw = (
        jacobian_x(params.geometry, pose, theta)
        / jacobian_q_diagonal(params.geometry, pose, theta)[:, None]
    )
    np.testing.assert_allclose(terms.jacobian, screw, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(g @ pose_rate, qdot, atol=1e-12)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_task_terms_are_lagranges_equations_of_the_reduced_lagrangian(q, qdot, tau):
    # T(X, Xdot) and V(X) through inverse kinematics, differentiated by autodiff:
    # M_X = d2T/dXdot2, b_X = d2T/dXdot dX Xdot - dT/dX + dV/dX + J^T (c thetadot).
    params, pose, pose_rate = _lopsided_params(), jnp.asarray(q[6:]), jnp.asarray(qdot[6:])

    def kinetic(x, xdot):
        a = reduced.assemble(params, x, xdot)
        return bodies.kinetic_energy(params, a.q, a.qdot)

    def potential(x):
        return bodies.potential_energy(params, reduced.assemble(params, x, pose_rate).q)

    momentum = jax.grad(kinetic, 1)
    mass = jax.jacfwd(momentum, 1)(pose, pose_rate)
    terms = reduced.assemble(params, pose, pose_rate).terms
    friction = terms.jacobian.T @ (params.inertia.joint_damping * qdot[:3])
    bias = (
        jax.jacfwd(momentum, 0)(pose, pose_rate) @ pose_rate
        - jax.grad(kinetic, 0)(pose, pose_rate)
        + jax.grad(potential)(pose)
        + friction
    )
    np.testing.assert_allclose(terms.mass, mass, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(terms.bias, bias, rtol=1e-11, atol=1e-12)


@pytest.mark.parametrize("q, qdot, tau", REGULAR)
def test_joint_space_terms_are_the_task_terms_mapped_by_j(q, qdot, tau):
    params = _lopsided_params()
    terms = reduced.assemble(params, jnp.asarray(q[6:]), jnp.asarray(qdot[6:])).terms
    mass, bias = reduced.joint_space_terms(terms)
    j_inv = np.linalg.inv(np.asarray(terms.jacobian))
    np.testing.assert_allclose(mass, j_inv.T @ np.asarray(terms.mass) @ j_inv, rtol=1e-12)
    # M_theta thetaddot + b_theta = tau for the thetaddot of the forward dynamics
    pose_accel = reduced.pose_acceleration(terms, jnp.asarray(tau))
    joint_accel = terms.jacobian @ pose_accel + terms.rate_bias[:, 0]
    np.testing.assert_allclose(mass @ joint_accel + bias, tau, rtol=1e-11, atol=1e-12)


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


def test_constrained_accelerations_match_reference_also_next_to_singularities(reference_runs):
    model = ConstrainedModel()
    rng = np.random.default_rng(2)
    field = jax.jit(model.vector_field)
    cases = [(_lopsided_params(), q, qd, tau) for q, qd, tau in REGULAR]
    cases += [
        (canonical_params(), q, qd, rng.normal(size=3))
        for q, qd in _singular_states(reference_runs)
    ]
    margins = []
    for params, q, qdot, tau in cases:
        accel = np.asarray(
            field(params, Phase(jnp.asarray(q), jnp.asarray(qdot)), jnp.asarray(tau))[1]
        )
        expected = _reference_accelerations(params, q, qdot, tau)
        np.testing.assert_allclose(accel, expected, rtol=1e-9, atol=1e-9 * np.max(np.abs(expected)))
        margins.append(np.min(np.abs(np.sin(q[3:6] - q[:3]))))
    assert min(margins) < 0.02  # one state within 0.02 of a type I singularity


def test_constrained_accelerations_satisfy_the_constraints_with_multipliers():
    model = ConstrainedModel()
    params = _lopsided_params()
    for q, qdot, tau in REGULAR:
        q, qdot, tau = jnp.asarray(q), jnp.asarray(qdot), jnp.asarray(tau)
        accel = model.vector_field(params, Phase(q, qdot), tau).velocity
        phi_q = bodies.dense_constraint_jacobian(bodies.constraint_jacobian(params, q))
        closure = phi_q @ accel + bodies.constraint_bias(params, q, qdot).reshape(6)
        assert np.max(np.abs(closure)) < 1e-11  # [m/s^2]
        # M qddot + h - Q is a constraint force Phi_q^T lambda
        force = (
            bodies.mass_matrix(params, q) @ accel
            + bodies.velocity_forces(params, q, qdot)
            - bodies.applied_forces(params, q, qdot, tau)
        )
        multipliers, *_ = np.linalg.lstsq(np.asarray(phi_q.T), np.asarray(force), rcond=None)
        np.testing.assert_allclose(phi_q.T @ multipliers, force, atol=1e-11)


@pytest.mark.parametrize("formulation", ["constrained", "task"])
def test_inverse_dynamics_recovers_the_torques_of_forward_dynamics(formulation):
    params = _lopsided_params()
    model = ConstrainedModel() if formulation == "constrained" else TaskModel()
    robust = ConstrainedModel()
    for q, qdot, tau in REGULAR:
        tau = jnp.asarray(tau)
        if formulation == "constrained":
            state = Phase(jnp.asarray(q), jnp.asarray(qdot))
        else:
            state = model.initial_state(params, jnp.asarray(q[6:]), jnp.asarray(qdot[6:]))
        rates = model.vector_field(params, state, tau)
        # thetaddot from the observation along the flow, (d/dt) observe(state).theta_rate
        observation, flow = jax.jvp(lambda s: model.observe(params, s), (state,), (rates,))
        pose_accel = flow.pose_rate
        joint_accel = flow.theta_rate
        np.testing.assert_allclose(
            model.inverse_dynamics(params, observation, joint_accel), tau, rtol=1e-10, atol=1e-10
        )
        np.testing.assert_allclose(
            model.inverse_dynamics_task(params, observation, pose_accel),
            tau,
            rtol=1e-10,
            atol=1e-10,
        )
        # the same pose acceleration in both formulations at the same state
        robust_state = Phase(jnp.asarray(q), jnp.asarray(qdot))
        np.testing.assert_allclose(
            pose_accel,
            robust.vector_field(params, robust_state, tau).velocity[6:],
            rtol=1e-10,
            atol=1e-10,
        )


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
    lines = printed.splitlines()
    mode_times = [float(s.split()[2]) for s in lines if "working modes" in s]
    assembly_times = [float(s.split()[2]) for s in lines if "assembly mode changed" in s]
    expected = reference_runs["free fall"]
    type_i = np.sort(np.concatenate(expected["type_i_times"]))
    # each printed time is the first sample (every 1 ms) after the event, to 4 digits
    np.testing.assert_allclose(mode_times, type_i, atol=1.5e-3)
    np.testing.assert_allclose(assembly_times, expected["type_ii_times"], atol=1.5e-3)
    assert "status: ok" in printed
