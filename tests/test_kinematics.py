"""Kinematics of the 3RRR: IK/FK round trips, velocity kinematics against autodiff,
singularities, gradients (also at the workspace boundary), jit and vmap.

Everything runs in float64 (`conftest.py`). The functions under test are jitted once
at module level, so hypothesis examples of the same shapes reuse one compilation.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
from helpers import canonical_params, home_pose
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from jax.test_util import check_grads

from rrr3jax.kinematics import (
    closure_error,
    dexterity,
    distal_angles,
    distal_rate,
    elbows,
    forward_kinematics,
    inverse_kinematics,
    jacobian_q,
    jacobian_x,
    jacobian_x_paper,
    joint_positions,
    joint_rate,
    passive_angles,
    platform_joints,
    pose_rate,
    singularity_measures,
    type_i_margins,
    type_ii_margin,
    working_modes_of,
)
from rrr3jax.kinematics.ik import REACHED, TOO_CLOSE, TOO_FAR
from rrr3jax.robots.params import Geometry

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)  # same examples each run
WORKING_MODES = jnp.array(list(itertools.product([1.0, -1.0], repeat=3)))  # (8, 3)
REACH_MARGIN = 1e-3  # keep examples whose chains reach with at least this margin
TYPE_II_MARGIN = 1e-2  # ... and that are this far from a parallel singularity in every mode


def wrap(angle):
    """Angle(s) in [-pi, pi): compares angles modulo 2 pi (angles are not wrapped)."""
    return np.remainder(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi


def canonical_geometry() -> Geometry:
    return canonical_params().geometry


def generic_pose() -> jnp.ndarray:
    """A pose near home that breaks canonical-1's threefold symmetry."""
    return home_pose() + jnp.array([0.03, -0.02, 0.15])


def geometry_and_pose_from(u: np.ndarray) -> tuple[Geometry, jnp.ndarray]:
    """A random geometry and pose from 19 numbers in [0, 1].

    Base: a jittered triangle of circumradius R in [0.8, 1.5] m at any rotation; platform:
    a jittered triangle of circumradius (0.1 to 0.4) R, centred on its reference point;
    link lengths (0.35 to 0.9) R; the pose within 0.25 R of the base centroid, any phi.
    """
    radius = 0.8 + 0.7 * u[0]
    base_angles = np.pi * (2 * u[1] - 1) + 2 * np.pi * np.arange(3) / 3 + 0.4 * (2 * u[2:5] - 1)
    base = radius * np.stack([np.cos(base_angles), np.sin(base_angles)], -1)
    platform_radius = radius * (0.1 + 0.3 * u[5])
    platform_angles = (
        np.pi * (2 * u[6] - 1) + 2 * np.pi * np.arange(3) / 3 + 0.4 * (2 * u[7:10] - 1)
    )
    platform = platform_radius * np.stack([np.cos(platform_angles), np.sin(platform_angles)], -1)
    platform = platform - platform.mean(0)
    geometry = Geometry(
        base=jnp.asarray(base),
        platform=jnp.asarray(platform),
        proximal_length=jnp.asarray(radius * (0.35 + 0.55 * u[10:13])),
        distal_length=jnp.asarray(radius * (0.35 + 0.55 * u[13:16])),
        working_modes=jnp.ones(3),
    )
    position = base.mean(0) + 0.25 * radius * (2 * u[16:18] - 1)
    pose = jnp.array([position[0], position[1], np.pi * (2 * u[18] - 1)])
    return geometry, pose


unit_numbers = arrays(np.float64, (19,), elements=st.floats(0.0, 1.0))
perturbations = arrays(np.float64, (3,), elements=st.floats(-1e-3, 1e-3))
pose_velocities = arrays(np.float64, (3,), elements=st.floats(-1.0, 1.0))


@jax.jit
def round_trip_every_mode(geometry: Geometry, pose, perturbation):
    """IK in each of the 8 working modes, then FK from the pose plus `perturbation`."""

    def one(modes):
        g = geometry._replace(working_modes=modes)
        ik = inverse_kinematics(g, pose)
        fk = forward_kinematics(g, ik.theta, pose + perturbation)
        return dict(
            theta=ik.theta,
            status=ik.status,
            reach_margin=ik.reach_margin,
            type_ii_margin=type_ii_margin(g, pose, ik.theta),
            fk_pose=fk.pose,
            fk_status=fk.status,
            closure=closure_error(g, pose, ik.theta),
            modes_of=working_modes_of(g, pose, ik.theta),
            elbow=elbows(g, ik.theta),
            platform=platform_joints(g, pose),
        )

    return jax.vmap(one)(WORKING_MODES)


def assume_reachable_and_regular(result):
    assume(np.all(np.asarray(result["status"]) == REACHED))
    assume(np.all(np.asarray(result["reach_margin"]) > REACH_MARGIN))
    assume(np.all(np.asarray(result["type_ii_margin"]) > TYPE_II_MARGIN))


@SETTINGS
@given(unit_numbers, perturbations)
def test_ik_then_fk_returns_the_pose_in_every_working_mode(u, perturbation):
    geometry, pose = geometry_and_pose_from(u)
    result = round_trip_every_mode(geometry, pose, perturbation)
    assume_reachable_and_regular(result)
    # FK from a guess 1e-3 away converges back to the pose, to 1e-10 (m and rad).
    np.testing.assert_array_equal(np.asarray(result["fk_status"]), 0)
    np.testing.assert_allclose(result["fk_pose"], np.broadcast_to(pose, (8, 3)), rtol=0, atol=1e-10)
    # IK closes every chain, to 1e-12 m.
    np.testing.assert_allclose(result["closure"], 0.0, rtol=0, atol=1e-12)
    # The elbow sign convention, computed here from the joint positions:
    # +1 where cross(C_i - A_i, B_i - A_i) > 0.
    to_platform = np.asarray(result["platform"]) - np.asarray(geometry.base)
    to_elbow = np.asarray(result["elbow"]) - np.asarray(geometry.base)
    cross = to_platform[..., 0] * to_elbow[..., 1] - to_platform[..., 1] * to_elbow[..., 0]
    np.testing.assert_array_equal(np.sign(cross), WORKING_MODES)
    np.testing.assert_array_equal(np.asarray(result["modes_of"]), WORKING_MODES)
    # The 8 modes are 8 different configurations.
    theta = wrap(np.asarray(result["theta"]))
    gaps = np.abs(wrap(theta[:, None, :] - theta[None, :, :])).max(-1)
    assert np.all(gaps[~np.eye(8, dtype=bool)] > 1e-6)


@jax.jit
def configuration(geometry: Geometry, pose, pose_velocity):
    """Everything the tests below read of one configuration, in one compiled function:
    IK, the Jacobians, passive angles, the singularity measures, and both sides of
    `Jx Xdot = Jq thetadot` with `thetadot` from autodiff (jvp) of IK."""

    def theta_of(p):
        return inverse_kinematics(geometry, p).theta

    ik = inverse_kinematics(geometry, pose)
    theta, theta_rate = jax.jvp(theta_of, (pose,), (pose_velocity,))
    _, psi_rate = jax.jvp(
        lambda p: distal_angles(geometry, p, theta_of(p)), (pose,), (pose_velocity,)
    )
    jx = jacobian_x(geometry, pose, theta)
    jq = jacobian_q(geometry, pose, theta)
    # The paper's angular-first twist (theta_x, theta_y, theta_z, x, y, z).
    spatial_twist = jnp.array([0.0, 0.0, pose_velocity[2], pose_velocity[0], pose_velocity[1], 0.0])
    jx_paper = jacobian_x_paper(geometry, pose, theta)
    return dict(
        theta=theta,
        status=ik.status,
        reach_margin=ik.reach_margin,
        jacobian_x=jx,
        jacobian_q=jq,
        jacobian_x_paper=jx_paper,
        measures=singularity_measures(geometry, pose, theta),
        passive=passive_angles(geometry, pose, theta),
        joints=joint_positions(geometry, pose, theta),
        closure=closure_error(geometry, pose, theta),
        type_ii_margin=type_ii_margin(geometry, pose, theta),
        jx_xdot=jx @ pose_velocity,
        jq_thetadot=jq @ theta_rate,
        paper_jx_twist=jx_paper @ spatial_twist,
        theta_rate=theta_rate,
        joint_rate=joint_rate(geometry, pose, theta, pose_velocity),
        pose_rate=pose_rate(geometry, pose, theta, theta_rate),
        distal_rate=distal_rate(geometry, pose, theta, pose_velocity),
        psi_rate=psi_rate,
    )


def at_rest(geometry: Geometry, pose):
    return configuration(geometry, jnp.asarray(pose), jnp.zeros(3))


@SETTINGS
@given(unit_numbers, st.sampled_from(range(8)), pose_velocities)
def test_velocity_kinematics_match_autodiff_of_ik(u, mode_index, pose_velocity):
    geometry, pose = geometry_and_pose_from(u)
    geometry = geometry._replace(working_modes=WORKING_MODES[mode_index])
    result = configuration(geometry, pose, jnp.asarray(pose_velocity))
    assume_reachable_and_regular(result)
    np.testing.assert_allclose(result["jx_xdot"], result["jq_thetadot"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(result["paper_jx_twist"], result["jx_xdot"], rtol=0, atol=1e-12)
    # joint_rate is Jq^-1 Jx Xdot; thetadot may be large near a type I singularity.
    scale = max(1.0, float(np.max(np.abs(result["theta_rate"]))))
    np.testing.assert_allclose(
        result["joint_rate"], result["theta_rate"], rtol=0, atol=1e-10 * scale
    )
    np.testing.assert_allclose(result["pose_rate"], pose_velocity, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result["distal_rate"], result["psi_rate"], rtol=0, atol=1e-10)
    measures = result["measures"]
    for name in ("dexterity", "type_i_margin", "type_ii_margin"):
        value = float(getattr(measures, name))
        assert 0.0 <= value <= 1.0 + 1e-12, name


def test_canonical_home_jacobians():
    """canonical-1 as documented: at home, `Jq = -0.39509 I` and `det Jx = 0.684`."""
    result = at_rest(canonical_geometry(), home_pose())
    np.testing.assert_allclose(result["jacobian_q"], -0.39509 * np.eye(3), rtol=0, atol=1e-5)
    assert abs(float(result["measures"].det_jx) - 0.684) <= 1e-3
    assert abs(float(result["measures"].det_jx) - np.linalg.det(result["jacobian_x"])) <= 1e-12


def test_paper_jacobian_pseudo_inverse_is_the_padded_planar_inverse():
    """The reading of `Jx^-1` in eqs. (19)-(34): `pinv(Jx_paper) Jq` (6, 3) is the planar
    `Jx^-1 Jq` in rows (theta_z, x, y) and zero in rows (theta_x, theta_y, z)."""
    result = at_rest(canonical_geometry(), generic_pose())
    jq = np.asarray(result["jacobian_q"])
    paper = np.linalg.pinv(np.asarray(result["jacobian_x_paper"])) @ jq
    planar = np.linalg.solve(np.asarray(result["jacobian_x"]), jq)  # rows (x, y, phi)
    padded = np.zeros((6, 3))
    padded[2], padded[3], padded[4] = planar[2], planar[0], planar[1]
    np.testing.assert_allclose(paper, padded, rtol=0, atol=1e-12)


@pytest.mark.parametrize("modes", [(1.0, 1.0, 1.0), (1.0, -1.0, -1.0), (-1.0, 1.0, -1.0)])
def test_passive_angles_match_the_joint_positions(modes):
    geometry = canonical_geometry()._replace(working_modes=jnp.array(modes))
    pose = generic_pose()
    result = at_rest(geometry, pose)
    angles = result["passive"]
    a, b, c = (np.asarray(x) for x in result["joints"])
    proximal, distal = b - a, c - b
    # The elbow angle: from the proximal to the distal link, by atan2 of the positions.
    elbow = np.arctan2(
        proximal[:, 0] * distal[:, 1] - proximal[:, 1] * distal[:, 0],
        np.sum(proximal * distal, -1),
    )
    np.testing.assert_allclose(wrap(np.asarray(angles.elbow) - elbow), 0.0, rtol=0, atol=1e-12)
    # The platform angle: from the distal link to the platform's x axis (R(phi) e_x).
    x_axis = np.array([np.cos(float(pose[2])), np.sin(float(pose[2]))])
    platform = np.arctan2(distal[:, 0] * x_axis[1] - distal[:, 1] * x_axis[0], distal @ x_axis)
    np.testing.assert_allclose(
        wrap(np.asarray(angles.platform) - platform), 0.0, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(result["closure"], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.norm(distal, axis=-1), geometry.distal_length, rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        np.linalg.norm(proximal, axis=-1), geometry.proximal_length, rtol=0, atol=1e-12
    )


# --- Singularities -----------------------------------------------------------------------


def pose_with_chain_at_reach(geometry: Geometry, reach: float, chain: int = 0) -> np.ndarray:
    """Pose with phi = 0 whose chain `chain` has `|C_i - A_i| = reach`, the platform moved
    from home along the line `A_i -> C_i`."""
    home = np.asarray(home_pose())
    a, c = np.asarray(geometry.base[chain]), np.asarray(geometry.platform[chain])
    direction = home[:2] + c - a
    direction = direction / np.linalg.norm(direction)
    position = a + reach * direction - c
    return np.array([position[0], position[1], 0.0])


def pose_with_exact_reach(geometry: Geometry, reach: float, chain: int = 0) -> np.ndarray:
    """As `pose_with_chain_at_reach`, nudged by a few ulps so that `|C_i - A_i|`, rounded
    as IK rounds it, is exactly `reach` in float64."""
    pose = pose_with_chain_at_reach(geometry, reach, chain)
    a, c = np.asarray(geometry.base[chain]), np.asarray(geometry.platform[chain])
    ulp = np.spacing(pose[:2])
    for i, j in itertools.product(range(-4, 5), repeat=2):
        candidate = pose + np.array([i * ulp[0], j * ulp[1], 0.0])
        d = candidate[:2] + c - a
        if np.sqrt(d[0] * d[0] + d[1] * d[1]) == reach:
            return candidate
    raise AssertionError("no pose within 4 ulps has the exact reach")


@pytest.mark.parametrize(
    "proximal, distal, beyond",
    [((0.4, 0.4, 0.4), (0.4, 0.4, 0.4), TOO_FAR), ((0.5, 0.4, 0.4), (0.3, 0.4, 0.4), TOO_CLOSE)],
    ids=["stretched", "folded"],
)
def test_type_i_singularity_at_the_workspace_boundary(proximal, distal, beyond):
    geometry = canonical_geometry()._replace(
        proximal_length=jnp.array(proximal), distal_length=jnp.array(distal)
    )
    l1, l2 = geometry.proximal_length[0], geometry.distal_length[0]
    boundary = float(l1 + l2) if beyond == TOO_FAR else float(jnp.abs(l1 - l2))
    result = at_rest(geometry, pose_with_exact_reach(geometry, boundary))
    assert int(result["status"][0]) == REACHED
    assert abs(float(result["reach_margin"][0])) <= 1e-12
    measures = result["measures"]
    assert abs(float(measures.det_jq)) <= 1e-12
    assert float(measures.type_i_margin) <= 1e-12
    assert 0.0 <= float(measures.dexterity) <= 1e-12
    assert abs(float(measures.det_jx)) > 0.1  # a serial singularity only
    np.testing.assert_allclose(result["closure"], 0.0, rtol=0, atol=1e-12)
    # 1e-9 m past the boundary (outwards when stretched, inwards when folded).
    step = 1e-9 if beyond == TOO_FAR else -1e-9
    past = at_rest(geometry, pose_with_chain_at_reach(geometry, boundary + step))
    assert int(past["status"][0]) == beyond


def type_ii_phi_at_home() -> float:
    """canonical-1's platform at the home position turned to phi where det Jx = 0
    (a root between -0.524 and -0.436 rad, all chains reachable), by Brent's method."""
    geometry = canonical_geometry()

    def det_jx(phi):
        return float(at_rest(geometry, home_pose().at[2].set(phi))["measures"].det_jx)

    return scipy.optimize.brentq(det_jx, -0.524, -0.436, xtol=1e-15, rtol=4 * np.finfo(float).eps)


def test_type_ii_singularity_where_the_distal_lines_meet():
    geometry = canonical_geometry()
    result = at_rest(geometry, home_pose().at[2].set(type_ii_phi_at_home()))
    np.testing.assert_array_equal(np.asarray(result["status"]), REACHED)
    assert np.all(np.asarray(result["reach_margin"]) > 0.1)
    measures = result["measures"]
    assert abs(float(measures.det_jx)) <= 1e-12
    assert float(measures.type_ii_margin) <= 1e-12
    assert float(measures.cond_jx) >= 1e10
    assert 0.0 <= float(measures.dexterity) <= 1e-10
    assert float(measures.type_i_margin) > 0.1  # a parallel singularity only
    # Independent check: the three distal-link lines pass through one point.
    joints = result["joints"]
    c, n = np.asarray(joints.platform), np.asarray(joints.platform - joints.elbow)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    s, _ = np.linalg.solve(np.stack([n[0], -n[1]], -1), c[1] - c[0])  # C0 + s n0 = C1 + t n1
    offset = c[0] + s * n[0] - c[2]
    assert abs(offset[0] * n[2, 1] - offset[1] * n[2, 0]) <= 1e-9  # distance to line 2 [m]


def test_dexterity_and_its_gradient_where_jq_is_exactly_zero():
    """Out of reach, IK returns chain 0 stretched along the x axis: `Jq_00` is exactly 0
    (every operation below is exact). Dexterity is 0 and its gradient finite: it was NaN
    here, from the SVD of the unbounded `Jq^-1 Jx`, which elsewhere also printed LAPACK
    errors and, differentiated, hung."""
    geometry = canonical_geometry()
    pose = jnp.array([1.3, float(-geometry.platform[0, 1]), 0.0])  # C_0 = (1, 0)
    result = at_rest(geometry, pose)
    assert int(result["status"][0]) == TOO_FAR
    assert float(result["jacobian_q"][0, 0]) == 0.0
    assert float(result["measures"].dexterity) == 0.0

    def dexterity_of(p):
        return dexterity(geometry, p, inverse_kinematics(geometry, p).theta)

    gradient = jax.jit(jax.grad(dexterity_of))(pose)
    assert np.all(np.isfinite(np.asarray(gradient)))


# --- Gradients ---------------------------------------------------------------------------

# Central differences with eps = 1e-6 in float64: truncation ~1e-12, rounding ~1e-10.
GRADIENTS = dict(order=1, modes=("fwd", "rev"), eps=1e-6, atol=1e-7, rtol=1e-7)


def geometry_with(base, platform, proximal, distal):
    return canonical_geometry()._replace(
        base=base, platform=platform, proximal_length=proximal, distal_length=distal
    )


def geometry_leaves():
    g = canonical_geometry()
    return (g.base, g.platform, g.proximal_length, g.distal_length)


def test_ik_gradients_with_respect_to_pose_and_geometry():
    """check_grads takes a random direction in every argument at once, so one check covers
    the derivative in the pose and in each geometry leaf."""
    ik_theta = jax.jit(lambda p, *g: inverse_kinematics(geometry_with(*g), p).theta)
    check_grads(ik_theta, (generic_pose(), *geometry_leaves()), **GRADIENTS)


def test_fk_gradients_with_respect_to_theta_and_closed_over_geometry():
    """FK is differentiated implicitly (`lax.custom_root`): its derivative with respect to
    the geometry it closes over must be there and match finite differences."""
    geometry, pose = canonical_geometry(), generic_pose()
    theta = at_rest(geometry, pose)["theta"]
    guess = pose + 1e-3
    fk_pose = jax.jit(lambda t, *g: forward_kinematics(geometry_with(*g), t, guess).pose)
    check_grads(fk_pose, (theta, *geometry_leaves()), **GRADIENTS)
    # Independent: the implicit derivative d pose / d theta is the screw Jacobians'
    # `Jx^-1 Jq` (eq. 20).
    fk_by_theta = jax.jacfwd(fk_pose)(theta, *geometry_leaves())
    result = at_rest(geometry, pose)
    screw = np.linalg.solve(result["jacobian_x"], result["jacobian_q"])
    np.testing.assert_allclose(fk_by_theta, screw, rtol=0, atol=1e-12)


@pytest.mark.parametrize("jacobian", [jacobian_x, jacobian_q], ids=["jx", "jq"])
def test_jacobian_gradients(jacobian):
    geometry, pose = canonical_geometry(), generic_pose()
    theta = at_rest(geometry, pose)["theta"]
    f = jax.jit(lambda p, t, *g: jacobian(geometry_with(*g), p, t))
    check_grads(f, (pose, theta, *geometry_leaves()), **GRADIENTS)


def boundary_outputs(pose):
    """IK, the Jacobians, FK and the margins at `pose` of canonical-1."""
    geometry = canonical_geometry()
    result = inverse_kinematics(geometry, pose)
    theta = result.theta
    return dict(
        theta=theta,
        distal_angle=result.distal_angle,
        reach_margin=result.reach_margin,
        jacobian_x=jacobian_x(geometry, pose, theta),
        jacobian_q=jacobian_q(geometry, pose, theta),
        fk=forward_kinematics(geometry, theta, pose).pose,
        type_i_margins=type_i_margins(geometry, pose, theta),
        type_ii_margin=type_ii_margin(geometry, pose, theta),
    )


# Values and forward-mode Jacobian in one compiled function (one compilation fewer).
boundary_values_and_jacfwd = jax.jit(
    lambda pose: (boundary_outputs(pose), jax.jacfwd(boundary_outputs)(pose))
)
boundary_jacrev = jax.jit(jax.jacrev(boundary_outputs))


def boundary_values(pose):
    return boundary_values_and_jacfwd(pose)[0]


def boundary_jacfwd(pose):
    return boundary_values_and_jacfwd(pose)[1]


def test_gradients_within_1e_6_of_the_workspace_boundary():
    """Chain 0 reaches (l1 + l2)(1 - 1e-6): the IK derivative is ~1e3 and must still match
    central differences with a step of 1e-9 m (1e3 times smaller than the gap)."""
    geometry = canonical_geometry()
    pose = jnp.asarray(pose_with_chain_at_reach(geometry, 0.8 * (1.0 - 1e-6)))
    assert float(boundary_values(pose)["reach_margin"][0]) > 0.0  # inside, just
    forward, reverse = boundary_jacfwd(pose), boundary_jacrev(pose)
    plus = [boundary_values(pose + 1e-9 * e) for e in np.eye(3)]
    minus = [boundary_values(pose - 1e-9 * e) for e in np.eye(3)]
    for name, exact in forward.items():
        exact = np.asarray(exact)
        assert np.all(np.isfinite(exact)), name
        scale = max(1.0, float(np.abs(exact).max()))
        np.testing.assert_allclose(reverse[name], exact, rtol=0, atol=1e-12 * scale, err_msg=name)
        numeric = np.stack(
            [
                (np.asarray(p[name]) - np.asarray(m[name])) / 2e-9
                for p, m in zip(plus, minus, strict=True)
            ],
            -1,
        )
        # With theta ~ sqrt(gap), gap = 8e-7 m, the truncation error of central
        # differences is (step / gap)^2 / 8 ~ 2e-7 of the steepest entry; rounding in
        # f (~1e-16) over the step adds ~1e-7 absolute.
        np.testing.assert_allclose(numeric, exact, rtol=0, atol=1e-6 * scale, err_msg=name)
    assert float(np.abs(np.asarray(forward["theta"])).max()) > 100.0  # steep, as expected


@pytest.mark.parametrize("offset", [0.0, 1e-9, 1e-2], ids=["at", "just_beyond", "beyond"])
def test_gradients_finite_at_and_beyond_the_workspace_boundary(offset):
    geometry = canonical_geometry()
    l1_plus_l2 = float(geometry.proximal_length[0] + geometry.distal_length[0])
    if offset == 0.0:
        pose = pose_with_exact_reach(geometry, l1_plus_l2)
    else:
        pose = pose_with_chain_at_reach(geometry, l1_plus_l2 + offset)
    pose = jnp.asarray(pose)
    expected = REACHED if offset == 0.0 else TOO_FAR
    assert int(at_rest(geometry, pose)["status"][0]) == expected
    for jacobian in (boundary_jacfwd(pose), boundary_jacrev(pose)):
        for name, leaf in jacobian.items():
            assert np.all(np.isfinite(np.asarray(leaf))), name


# --- jit and vmap --------------------------------------------------------------------

BATCH = 16
batched_configuration = jax.jit(jax.vmap(configuration, in_axes=(None, 0, 0)))


def test_vmap_equals_the_loop():
    geometry = canonical_geometry()
    rng = np.random.default_rng(0)
    poses = home_pose() + rng.uniform([-0.1, -0.1, -0.4], [0.1, 0.1, 0.4], size=(BATCH, 3))
    velocities = rng.uniform(-1.0, 1.0, size=(BATCH, 3))
    batched = batched_configuration(geometry, jnp.asarray(poses), jnp.asarray(velocities))
    looped = [
        configuration(geometry, jnp.asarray(p), jnp.asarray(v))
        for p, v in zip(poses, velocities, strict=True)
    ]
    looped = jax.tree_util.tree_map(lambda *rows: np.stack(rows), *looped)
    for (path, actual), expected in zip(
        jax.tree_util.tree_leaves_with_path(batched), jax.tree_util.tree_leaves(looped), strict=True
    ):
        np.testing.assert_allclose(
            actual, expected, rtol=1e-13, atol=1e-13, err_msg=jax.tree_util.keystr(path)
        )


def test_singularity_measures_over_a_grid_of_poses():
    geometry = canonical_geometry()
    xs, ys, phis = np.linspace(0.6, 0.9, 4), np.linspace(0.35, 0.55, 2), np.array([-0.3, 0.3])
    grid = np.stack(np.meshgrid(xs, ys, phis, indexing="ij"), -1)  # (4, 2, 2, 3)
    result = batched_configuration(
        geometry, jnp.asarray(grid.reshape(BATCH, 3)), jnp.zeros((BATCH, 3))
    )
    measures = result["measures"]
    for name, value in measures._asdict().items():
        assert value.shape == (BATCH,), name
    reached = np.all(np.asarray(result["status"]) == REACHED, -1)
    assert reached.sum() >= BATCH // 2  # most of the grid is in the workspace
    dexterity = np.asarray(measures.dexterity).reshape(grid.shape[:-1])
    assert np.all((dexterity >= 0.0) & (dexterity <= 1.0))
    for name in ("type_i_margin", "type_ii_margin"):
        value = np.asarray(getattr(measures, name))[reached]
        assert np.all((value >= 0.0) & (value <= 1.0 + 1e-12)), name


def test_ik_compiles_once_for_a_sweep_of_one_shape():
    traces = []

    @jax.jit
    def traced_ik(geometry, pose):
        traces.append(None)
        return inverse_kinematics(geometry, pose).theta

    geometry = canonical_geometry()
    for offset in np.linspace(-0.05, 0.05, 5):
        traced_ik(geometry, home_pose() + offset)
    traced_ik(geometry._replace(proximal_length=geometry.proximal_length * 1.1), home_pose())
    assert len(traces) == 1
