"""Checks of the NumPy/SciPy reference model (`tests/reference_model.py`) on its own.

Canonical-1 released at rest from home under gravity with zero torque (found by
this model, events located by `solve_ivp` to the integrator's accuracy):

- t = 0.379386 s: chain 2 (base joint A_2 at the top) stretches out, a type I
  singularity (`Jq_22 = 0`, elbow_2 = 0), and its working mode goes +1 -> -1;
- t = 0.423106 s: the platform crosses a type II singularity (`det Jx = 0`).

Over those 0.5 s the energy drifts by about 4e-12 J and the loops stay closed
to about 1e-12 m without any stabilization.
"""

import dataclasses
import itertools
import tomllib

import numpy as np
import pytest
import reference_model as reference
from helpers import canonical_path

FREE_FALL_TYPE_I_TIME = 0.379386  # chain 2 stretched [s]
FREE_FALL_TYPE_II_TIME = 0.423106  # [s]
EVENT_TIME_TOLERANCE = 1e-6  # [s]: the events are located far better; this allows other BLAS


@pytest.fixture(scope="module")
def robot():
    return reference.ReferenceRobot.from_toml(canonical_path())


@pytest.fixture(scope="module")
def home(robot):
    pose, pose_rate = reference.read_initial_state(canonical_path())
    q0 = reference.assemble(robot, pose)
    return q0, reference.velocities(robot, q0, pose_rate)


@pytest.fixture(scope="module")
def free_fall(robot, home):
    q0, qd0 = home
    return reference.simulate(robot, q0, qd0, np.linspace(0.0, 0.5, 501))


def _random_coordinates(rng):
    q = rng.uniform(-np.pi, np.pi, reference.N_COORDINATES)
    q[6:8] = rng.uniform(0.3, 1.2, 2)
    return q


# --- Configuration and kinematics -----------------------------------------------------------


def test_from_toml_reads_canonical_1_with_rod_defaults(robot):
    assert robot.base.shape == (3, 2) and robot.platform.shape == (3, 2)
    np.testing.assert_allclose(robot.proximal_inertia, 0.2 * 0.4**2 / 12, rtol=1e-15)
    np.testing.assert_allclose(robot.distal_com, 0.5)
    np.testing.assert_allclose(robot.gravity, [0.0, -9.81])
    assert robot.platform_mass == 0.3 and robot.platform_inertia == 0.1


def test_from_toml_optional_inertia_keys_override_defaults(tmp_path):
    text = canonical_path().read_text()
    assert "proximal_com" not in tomllib.loads(text)["inertia"]
    extra = (
        "proximal_com = [0.3, 0.4, 0.5]\ndistal_com = 0.6\n"
        "proximal_inertia = [0.01, 0.02, 0.03]\ndistal_inertia = [0.004, 0.005, 0.006]\n"
    )
    path = tmp_path / "custom.toml"
    path.write_text(text.replace("[inertia]\n", "[inertia]\n" + extra))
    custom = reference.ReferenceRobot.from_toml(path)
    np.testing.assert_array_equal(custom.proximal_com, [0.3, 0.4, 0.5])
    np.testing.assert_array_equal(custom.distal_com, [0.6, 0.6, 0.6])
    np.testing.assert_array_equal(custom.proximal_inertia, [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(custom.distal_inertia, [0.004, 0.005, 0.006])


def test_home_matches_the_documented_jacobians(robot, home):
    # canonical-1 as documented (docs, Concepts): Jq = -0.39509 I and det Jx = 0.684 at home.
    q0, qd0 = home
    jq, jx = reference.reciprocal_jacobians(robot, q0)
    np.testing.assert_allclose(jq, -0.39509, atol=1e-5)
    np.testing.assert_allclose(np.linalg.det(jx), 0.684, atol=1e-3)
    np.testing.assert_array_equal(reference.working_modes(robot, q0), [1, 1, 1])
    np.testing.assert_array_equal(qd0, 0.0)


@pytest.mark.parametrize("modes", list(itertools.product([1, -1], repeat=3)))
def test_assemble_closes_loops_in_every_working_mode(robot, modes):
    pose = np.array([0.78, 0.45, 0.2])
    q = reference.assemble(robot, pose, modes)
    assert np.max(np.abs(reference.constraints(robot, q))) < 1e-14  # [m]
    np.testing.assert_array_equal(reference.working_modes(robot, q), modes)
    np.testing.assert_array_equal(q[reference.POSE], pose)


def test_assemble_rejects_unreachable_pose(robot):
    with pytest.raises(ValueError, match="out of reach"):
        reference.assemble(robot, [3.0, 3.0, 0.0])


def test_velocities_keep_loops_closed_and_match_reciprocal_screws(robot):
    # Phi_q qd = 0 in the relative coordinates, against Jx Xdot = Jq thetadot
    # of the documented conventions: two derivations of the same kinematics.
    rng = np.random.default_rng(0)
    for modes in itertools.product([1, -1], repeat=3):
        q = reference.assemble(robot, [0.74, 0.42, -0.1], modes)
        pose_rate = rng.normal(size=3)
        qd = reference.velocities(robot, q, pose_rate)
        _, phi_q, _ = reference.constraint_terms(robot, q, qd)
        jq, jx = reference.reciprocal_jacobians(robot, q)
        assert np.max(np.abs(phi_q @ qd)) < 1e-13  # [m/s]
        np.testing.assert_allclose(jx @ pose_rate, jq * qd[reference.THETA], atol=1e-13)


# --- Dynamics terms -------------------------------------------------------------------------


def test_mass_matrix_is_symmetric_positive_definite(robot):
    rng = np.random.default_rng(1)
    for _ in range(20):
        mass = reference.mass_matrix(robot, _random_coordinates(rng))
        np.testing.assert_allclose(mass, mass.T, rtol=0, atol=1e-15)  # round-off of the sums
        assert np.linalg.eigvalsh(mass).min() > 1e-3  # [kg m^2]; 0.0102 for canonical-1


@pytest.mark.parametrize("lopsided", [False, True], ids=["canonical_1", "lopsided_links"])
def test_velocity_product_matches_christoffel_symbols_of_the_mass_matrix(robot, lopsided):
    # h_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k with dM by central differences.
    if lopsided:  # heavier links, centres of mass off the middle, other inertias
        robot = dataclasses.replace(
            robot,
            proximal_mass=[1.0, 2.0, 1.5],
            distal_mass=[0.7, 1.3, 2.1],
            proximal_com=[0.2, 0.7, 0.45],
            distal_com=[0.8, 0.3, 0.6],
            proximal_inertia=[0.02, 0.05, 0.01],
            distal_inertia=[0.03, 0.01, 0.04],
        )
    rng = np.random.default_rng(2)
    step = 1e-6
    for _ in range(5):
        q, qd = _random_coordinates(rng), rng.normal(scale=3.0, size=reference.N_COORDINATES)
        grad_mass = np.zeros((reference.N_COORDINATES,) * 3)  # [i, j, k] = dM_ij / dq_k
        for k in range(reference.N_COORDINATES):
            shift = np.zeros(reference.N_COORDINATES)
            shift[k] = step
            grad_mass[:, :, k] = (
                reference.mass_matrix(robot, q + shift) - reference.mass_matrix(robot, q - shift)
            ) / (2 * step)
        christoffel = np.einsum("ijk,j,k->i", grad_mass, qd, qd) - 0.5 * np.einsum(
            "jki,j,k->i", grad_mass, qd, qd
        )
        h = reference.velocity_product(robot, q, qd)
        scale = np.max(np.abs(h))
        assert scale > 0.05  # [N m]: not trivially zero
        assert np.max(np.abs(h - christoffel)) < 1e-6 * scale


def test_gravity_force_is_minus_the_potential_gradient(robot):
    rng = np.random.default_rng(3)
    q, step = _random_coordinates(rng), 1e-6
    zero = np.zeros(reference.N_COORDINATES)
    gradient = np.array(
        [
            reference.energy(robot, q + step * e, zero)
            - reference.energy(robot, q - step * e, zero)
            for e in np.eye(reference.N_COORDINATES)
        ]
    ) / (2 * step)
    np.testing.assert_allclose(reference.gravity_force(robot, q), -gradient, atol=1e-8)


def test_virtual_work_balancing_torque_holds_home_at_rest(robot, home):
    # Static balance from the principle of virtual work on the closed chain:
    # tau . dtheta = dV with dtheta = Jq^-1 Jx dX, so tau = (Jq^-1 Jx)^-T dV/dX.
    q0, _ = home
    step, zero = 1e-6, np.zeros(reference.N_COORDINATES)
    pose = q0[reference.POSE]
    potential_gradient = np.array(
        [
            reference.energy(robot, reference.assemble(robot, pose + step * e), zero)
            - reference.energy(robot, reference.assemble(robot, pose - step * e), zero)
            for e in np.eye(3)
        ]
    ) / (2 * step)
    jq, jx = reference.reciprocal_jacobians(robot, q0)
    tau = np.linalg.solve((jx / jq[:, None]).T, potential_gradient)
    qdd, _ = reference.accelerations(robot, q0, zero, tau)
    assert np.max(np.abs(qdd)) < 1e-7  # [rad/s^2, m/s^2]
    qdd_free, _ = reference.accelerations(robot, q0, zero, np.zeros(3))
    assert np.max(np.abs(qdd_free)) > 1.0  # without it, the robot falls


# --- Simulation -----------------------------------------------------------------------------


def test_free_fall_conserves_energy_and_closure(free_fall):
    energy = free_fall["energy"]
    assert np.max(np.abs(energy - energy[0])) < 1e-9  # [J]; about 4e-12 seen
    assert np.max(free_fall["constraint_error"]) < 1e-9  # [m]; about 1e-12 seen
    assert np.all(free_fall["actuator_work"] == 0.0)
    assert free_fall["pose"][-1, 1] < free_fall["pose"][0, 1]  # it does fall


def test_free_fall_chain_2_stretches_type_i_at_0p3794s(free_fall):
    type_i = free_fall["type_i_times"]
    assert [len(times) for times in type_i] == [0, 0, 1]
    assert abs(type_i[2][0] - FREE_FALL_TYPE_I_TIME) < EVENT_TIME_TOLERANCE
    # The sampled sign of det Jq flips once, in the sample interval holding the event.
    t, sign = free_fall["t"], np.sign(free_fall["det_jq"])
    (flips,) = np.nonzero(sign[1:] != sign[:-1])
    assert len(flips) == 1 and t[flips[0]] < type_i[2][0] <= t[flips[0] + 1]
    # Stretched (elbow through 0, not pi), and the working mode changes on the way.
    elbow = free_fall["q"][:, 5]
    assert abs(np.interp(type_i[2][0], t, elbow)) < 1e-3
    np.testing.assert_array_equal(free_fall["working_modes"][0], [1, 1, 1])
    np.testing.assert_array_equal(free_fall["working_modes"][-1], [1, 1, -1])


def test_free_fall_crosses_type_ii_at_0p4231s(free_fall):
    type_ii = free_fall["type_ii_times"]
    assert len(type_ii) == 1
    assert abs(type_ii[0] - FREE_FALL_TYPE_II_TIME) < EVENT_TIME_TOLERANCE
    t, sign = free_fall["t"], np.sign(free_fall["det_jx"])
    (flips,) = np.nonzero(sign[1:] != sign[:-1])
    assert len(flips) == 1 and t[flips[0]] < type_ii[0] <= t[flips[0] + 1]


def test_constant_torque_energy_change_equals_actuator_work(robot, home):
    q0, qd0 = home
    tau = np.array([0.4, -0.3, 0.25])  # [N m]
    result = reference.simulate(robot, q0, qd0, np.linspace(0.0, 0.5, 51), lambda t, th, w: tau)
    energy_change = result["energy"] - result["energy"][0]
    assert np.max(np.abs(result["actuator_work"])) > 0.1  # [J]: the torque does real work
    np.testing.assert_allclose(energy_change, result["actuator_work"], rtol=0, atol=1e-8)
    assert np.max(result["constraint_error"]) < 1e-9  # [m]


def test_damped_pd_energy_balance_and_baumgarte_agree(robot, home):
    # Damping and a state-dependent torque: E(t) - E(0) = work - loss, with and
    # without Baumgarte stabilization, and both runs agree.
    q0, qd0 = home
    damped = dataclasses.replace(robot, joint_damping=[0.05, 0.1, 0.02])
    theta_home = q0[reference.THETA]

    def pd(t, theta, thetadot):
        return 2.0 * (theta_home - theta) - 0.1 * thetadot

    t_eval = np.linspace(0.0, 0.3, 31)
    plain = reference.simulate(damped, q0, qd0, t_eval, pd)
    stabilized = reference.simulate(damped, q0, qd0, t_eval, pd, stabilization=(10.0, 10.0))
    for result in (plain, stabilized):
        balance = result["actuator_work"] - result["damping_loss"]
        assert result["damping_loss"][-1] > 1e-3  # [J]
        np.testing.assert_allclose(result["energy"] - result["energy"][0], balance, atol=1e-8)
    np.testing.assert_allclose(plain["q"], stabilized["q"], rtol=0, atol=1e-9)
