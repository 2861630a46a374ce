"""Screw algebra (paper eqs. 1-9) against velocities and forces computed by hand."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from helpers import canonical_params, home_pose
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rrr3jax.algebra import screws
from rrr3jax.kinematics import inverse_kinematics, jacobian_q_diagonal, joint_positions

TOL = 1e-12
SETTINGS = settings(max_examples=40, deadline=None)

coordinates = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
vectors3 = arrays(np.float64, (3,), elements=coordinates)
vectors2 = arrays(np.float64, (2,), elements=coordinates)
rates = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def nonzero(v: np.ndarray) -> bool:
    return np.linalg.norm(v) > 1e-3


@jax.jit
def reciprocal(intensity, force_axis, force_point, rate, joint_axis, joint_point):
    wrench = screws.wrench(intensity, force_axis, force_point)
    twist = screws.twist(rate, joint_axis, joint_point)
    return screws.reciprocal_product(wrench, twist)


@SETTINGS
@given(vectors3, vectors3, vectors3, rates, rates, st.floats(-3.0, 3.0))
def test_force_through_the_joint_axis_does_no_work(
    joint_axis, joint_point, force_axis, intensity, rate, along
):
    """Eq. (8): a force whose line meets the revolute axis is reciprocal to its twist."""
    assume(nonzero(joint_axis) and nonzero(force_axis))
    joint_axis, force_axis = unit(joint_axis), unit(force_axis)
    on_axis = joint_point + along * joint_axis
    power = reciprocal(intensity, force_axis, on_axis, rate, joint_axis, joint_point)
    assert abs(float(power)) <= 1e-12
    wrench = screws.wrench(intensity, force_axis, on_axis)
    twist = screws.twist(rate, joint_axis, joint_point)
    assert bool(screws.is_reciprocal(wrench, twist, atol=1e-10))


@SETTINGS
@given(vectors3, vectors3, vectors3, vectors3, rates, rates)
def test_reciprocal_product_is_the_power_of_the_force(
    joint_axis, joint_point, force_axis, force_point, intensity, rate
):
    """Eq. (7): `f . v + tau . w` equals `f . v_Q`, the force times the velocity of the point
    Q where it acts, with `v_Q = w x (Q - P)` for a body turning about an axis through P."""
    assume(nonzero(joint_axis) and nonzero(force_axis))
    joint_axis, force_axis = unit(joint_axis), unit(force_axis)
    angular_velocity = rate * joint_axis
    velocity_of_q = np.cross(angular_velocity, force_point - joint_point)
    by_hand = np.dot(intensity * force_axis, velocity_of_q)
    power = reciprocal(intensity, force_axis, force_point, rate, joint_axis, joint_point)
    np.testing.assert_allclose(float(power), by_hand, rtol=0, atol=1e-12)


@SETTINGS
@given(arrays(np.float64, (6,), elements=coordinates))
def test_swap_halves_is_an_involution(screw):
    swapped = screws.swap_halves(screw)
    np.testing.assert_array_equal(np.asarray(swapped), np.concatenate([screw[3:], screw[:3]]))
    np.testing.assert_array_equal(np.asarray(screws.swap_halves(swapped)), screw)


@SETTINGS
@given(vectors3, vectors3)
def test_unit_screw_is_a_unit_line(axis, point):
    """Eq. (6): a unit line has `S . S = 1 + eps 0` (its moment is normal to its axis)."""
    assume(nonzero(axis))
    screw = screws.unit_screw(unit(axis), point)
    real, dual = np.asarray(screws.inner_product(screw, screw))
    assert abs(real - 1.0) <= TOL
    assert abs(dual) <= TOL * 10


@SETTINGS
@given(vectors2, vectors2, vectors2, rates)
def test_planar_and_spatial_forms_agree(joint_point, direction, force_point, rate):
    assume(nonzero(direction))
    direction = unit(direction)
    planar_twist = rate * screws.planar_unit_twist(joint_point)
    spatial_twist = screws.twist(rate, jnp.array(screws.Z_AXIS), screws.embed_point(joint_point))
    np.testing.assert_allclose(
        screws.planar_twist_to_spatial(planar_twist), spatial_twist, rtol=0, atol=TOL
    )
    np.testing.assert_allclose(
        screws.spatial_twist_to_planar(spatial_twist), planar_twist, rtol=0, atol=TOL
    )

    planar_wrench = screws.planar_unit_wrench(direction, force_point)
    spatial_wrench = screws.unit_screw(
        screws.embed_point(direction), screws.embed_point(force_point)
    )
    np.testing.assert_allclose(
        screws.planar_wrench_to_spatial(planar_wrench), spatial_wrench, rtol=0, atol=TOL
    )

    planar_power = screws.planar_reciprocal_product(planar_wrench, planar_twist)
    spatial_power = screws.reciprocal_product(spatial_wrench, spatial_twist)
    np.testing.assert_allclose(float(planar_power), float(spatial_power), rtol=0, atol=TOL)


def test_cross2_and_embed_point():
    a, b = np.array([0.3, -1.2]), np.array([2.0, 0.7])
    np.testing.assert_allclose(
        float(screws.cross2(a, b)), np.cross(np.append(a, 0), np.append(b, 0))[2], atol=TOL
    )
    np.testing.assert_array_equal(np.asarray(screws.embed_point(a)), [0.3, -1.2, 0.0])


@jax.jit
def paper_and_planar_jq(geometry, pose):
    """`S_r^T S_1` of each chain from spatial screws, and the planar `Jq` diagonal."""
    theta = inverse_kinematics(geometry, pose).theta
    joints = joint_positions(geometry, pose, theta)
    n = (joints.platform - joints.elbow) / geometry.distal_length[:, None]
    spatial = jax.vmap(screws.unit_screw)
    reciprocal_screw = spatial(screws.embed_point(n), screws.embed_point(joints.platform))
    through_elbow = spatial(screws.embed_point(n), screws.embed_point(joints.elbow))
    z_axes = jnp.broadcast_to(jnp.array(screws.Z_AXIS), (3, 3))
    actuated_twist = spatial(z_axes, screws.embed_point(joints.base))
    paper = jnp.sum(screws.swap_halves(reciprocal_screw) * actuated_twist, -1)
    planar = jacobian_q_diagonal(geometry, pose, theta)
    return paper, planar, reciprocal_screw, through_elbow


def test_paper_jq_is_reciprocal_screw_times_actuated_twist():
    """Eq. (15): `S_r^T S_1`, with the spatial unit wrench along the distal link (eq. 14)
    and the unit twist of the actuated joint (eq. 10), is the planar `Jq` of each chain."""
    geometry = canonical_params().geometry
    pose = home_pose() + jnp.array([0.03, -0.02, 0.15])
    paper, planar, reciprocal_screw, through_elbow = paper_and_planar_jq(geometry, pose)
    np.testing.assert_allclose(paper, planar, rtol=0, atol=TOL)
    assert np.all(np.abs(np.asarray(planar)) > 0.1)  # a generic, non-singular pose
    # The line through the elbow B_i is the same screw (eq. 14 takes any point on it).
    np.testing.assert_allclose(through_elbow, reciprocal_screw, rtol=0, atol=TOL)
