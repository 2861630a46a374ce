"""Assembly modes (all real forward-kinematics solutions) of the 3RRR.

Checked against the closure equations, inverse kinematics, and an independent brute
force: Newton in NumPy from thousands of random guesses, polished by SciPy, deduplicated.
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

from rrr3jax.kinematics import (
    MAX_ASSEMBLY_MODES,
    assembly_modes,
    closure_error,
    forward_kinematics,
    inverse_kinematics,
    type_ii_margin,
)
from rrr3jax.robots.params import Geometry

CLOSURE_TOL = 1e-10  # [m]
SAME_POSE_TOL = 1e-8  # [m] and [rad]

# A geometry and actuated angles with six real assembly modes, found by a random search
# over large base triangles, small platforms and theta (3-RPR theory allows up to six),
# rounded to three decimals and frozen here. The six platform orientations are at least
# 0.47 rad apart and every mode is at least 0.44 in type II margin from a singularity.
SIX_MODES_GEOMETRY = Geometry(
    base=jnp.array([[0.845, 0.324], [-0.129, 0.896], [-0.749, -0.509]]),
    platform=jnp.array([[0.174, -0.208], [0.076, 0.158], [-0.25, 0.05]]),
    proximal_length=jnp.array([0.866, 0.337, 0.283]),
    distal_length=jnp.array([0.466, 0.752, 0.829]),
    working_modes=jnp.ones(3),
)
SIX_MODES_THETA = jnp.array([-2.765, -0.491, 0.261])

# Two assembly modes whose orientations are 7e-4 rad apart, within one cell of the
# 2048-point phi grid, and yet 0.78 in type II margin from a singularity: the circle
# centres B_i - R(phi) c_i are nearly collinear there and the two modes are mirror
# images about that line, 0.5 m apart. Found by the property test below (the version
# that only bracketed sign changes on the grid returned no mode at all).
CLOSE_PAIR_GEOMETRY = Geometry(
    base=jnp.array([[-0.0043, -0.0751], [1.5661, 0.0404], [0.8798, 1.1609]]),
    platform=jnp.array([[-0.1995, -0.1742], [0.2814, -0.1778], [-0.1095, 0.2185]]),
    proximal_length=jnp.array([0.4471, 0.434, 0.3798]),
    distal_length=jnp.array([0.4049, 0.3791, 0.3813]),
    working_modes=jnp.ones(3),
)
CLOSE_PAIR_THETA = jnp.array([0.0446, 2.1375, -1.4541])


def wrap(angle):
    return np.remainder(np.asarray(angle) + np.pi, 2.0 * np.pi) - np.pi


def pose_distance(a, b):
    """Largest coordinate difference of poses (..., 3), phi compared modulo 2 pi."""
    a, b = np.asarray(a), np.asarray(b)
    return np.maximum(np.abs(a[..., :2] - b[..., :2]).max(-1), np.abs(wrap(a[..., 2] - b[..., 2])))


@jax.jit
def verified_assembly_modes(geometry: Geometry, theta):
    """The assembly modes, and for each the closure error, the FK status from it, and its
    type II margin (rows past `count` are evaluated at a dummy pose)."""
    modes = assembly_modes(geometry, theta)
    poses = jnp.where(modes.valid[:, None], modes.poses, 0.0)

    def check(pose):
        return (
            closure_error(geometry, pose, theta),
            forward_kinematics(geometry, theta, pose).status,
            type_ii_margin(geometry, pose, theta),
        )

    return (modes, *jax.vmap(check)(poses))


@jax.jit
def ik_with_margins(geometry: Geometry, pose):
    result = inverse_kinematics(geometry, pose)
    return result, type_ii_margin(geometry, pose, result.theta)


def valid_poses(modes) -> np.ndarray:
    return np.asarray(modes.poses)[np.asarray(modes.valid)]


def assert_modes_are_verified(modes, closure, fk_status):
    valid = np.asarray(modes.valid)
    count = int(modes.count)
    assert 0 <= count <= MAX_ASSEMBLY_MODES
    assert valid.sum() == count
    np.testing.assert_array_equal(np.asarray(modes.poses)[~valid], np.nan)
    np.testing.assert_allclose(np.asarray(closure)[valid], 0.0, rtol=0, atol=CLOSURE_TOL)
    np.testing.assert_array_equal(np.asarray(fk_status)[valid], 0)
    poses = valid_poses(modes)
    assert np.all((poses[:, 2] >= -np.pi) & (poses[:, 2] < np.pi))
    for i, j in itertools.combinations(range(count), 2):
        assert pose_distance(poses[i], poses[j]) > 1e-6, "duplicate assembly modes"


def perturbed_canonical(u: np.ndarray) -> tuple[Geometry, jnp.ndarray]:
    """canonical-1 with every base and platform coordinate moved up to 0.15 m, every link
    length scaled by 0.75 to 1.25, working modes and a pose near home, from 24 numbers in
    [0, 1]."""
    g = canonical_params().geometry
    modes = np.where(u[21:24] < 0.5, 1.0, -1.0)
    geometry = Geometry(
        base=g.base + 0.15 * (2 * u[0:6].reshape(3, 2) - 1),
        platform=g.platform + 0.15 * (2 * u[6:12].reshape(3, 2) - 1),
        proximal_length=g.proximal_length * (0.75 + 0.5 * u[12:15]),
        distal_length=g.distal_length * (0.75 + 0.5 * u[15:18]),
        working_modes=jnp.asarray(modes),
    )
    pose = home_pose() + jnp.asarray(
        [0.15 * (2 * u[18] - 1), 0.15 * (2 * u[19] - 1), 1.2 * (2 * u[20] - 1)]
    )
    return geometry, pose


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (24,), elements=st.floats(0.0, 1.0)))
def test_assembly_modes_of_random_reachable_configurations(u):
    geometry, pose = perturbed_canonical(u)
    ik, margin = ik_with_margins(geometry, pose)
    assume(np.all(np.asarray(ik.status) == 0) and np.all(np.asarray(ik.reach_margin) > 1e-3))
    # At a type II singularity a mode is a double root of F(phi), which no bracketing
    # separates: stay clear of one.
    assume(float(margin) > 0.05)
    modes, closure, fk_status, _ = verified_assembly_modes(geometry, ik.theta)
    assert_modes_are_verified(modes, closure, fk_status)
    distances = pose_distance(valid_poses(modes), np.asarray(pose))
    assert distances.size and distances.min() <= SAME_POSE_TOL, "the generating pose is missing"


# --- Brute force -------------------------------------------------------------------------


def closure_equations(pose, base, platform, proximal, distal, theta):
    """`|C_i - B_i|^2 - l2_i^2` (..., 3) and its Jacobian (..., 3, 3), written out anew."""
    x, y, phi = pose[..., 0], pose[..., 1], pose[..., 2]
    cos, sin = np.cos(phi)[..., None], np.sin(phi)[..., None]
    bx = base[:, 0] + proximal * np.cos(theta)
    by = base[:, 1] + proximal * np.sin(theta)
    # C_i = (x, y) + R(phi) c_i and its derivative in phi.
    cx = x[..., None] + cos * platform[:, 0] - sin * platform[:, 1]
    cy = y[..., None] + sin * platform[:, 0] + cos * platform[:, 1]
    dcx = -sin * platform[:, 0] - cos * platform[:, 1]
    dcy = cos * platform[:, 0] - sin * platform[:, 1]
    dx, dy = cx - bx, cy - by
    residual = dx**2 + dy**2 - distal**2
    jacobian = np.stack([2 * dx, 2 * dy, 2 * (dx * dcx + dy * dcy)], -1)
    return residual, jacobian


def brute_force_modes(geometry: Geometry, theta, guesses: int = 3000, seed: int = 0):
    """Every distinct closure solution reached by Newton from random guesses."""
    args = [np.asarray(a) for a in geometry[:4]] + [np.asarray(theta)]
    base, platform, proximal, distal, theta = args
    elbows = base + proximal[:, None] * np.stack([np.cos(theta), np.sin(theta)], -1)
    reach = float(np.max(distal) + np.max(np.linalg.norm(platform, axis=-1)))
    rng = np.random.default_rng(seed)
    low, high = elbows.min(0) - reach, elbows.max(0) + reach
    pose = np.column_stack(
        [rng.uniform(low, high, size=(guesses, 2)), rng.uniform(-np.pi, np.pi, guesses)]
    )
    with np.errstate(all="ignore"):
        for _ in range(40):
            residual, jacobian = closure_equations(pose, *args)
            step = np.linalg.solve(jacobian, residual[..., None])[..., 0]
            pose = pose - np.clip(step, -0.5, 0.5)  # clipped: keeps far guesses from flying off
        residual, _ = closure_equations(pose, *args)
    converged = pose[np.all(np.isfinite(pose), -1) & (np.abs(residual).max(-1) < 1e-9)]
    converged[:, 2] = wrap(converged[:, 2])
    distinct = []
    for candidate in converged:
        if all(pose_distance(candidate, other) > 1e-6 for other in distinct):
            distinct.append(candidate)
    polished = []
    for candidate in distinct:
        solution = scipy.optimize.root(
            lambda p: closure_equations(p, *args), candidate, jac=True, method="hybr"
        )
        residual, _ = closure_equations(solution.x, *args)
        assert solution.success and np.abs(residual).max() <= 1e-12
        polished.append(np.append(solution.x[:2], wrap(solution.x[2])))
    return np.array(polished).reshape(-1, 3)


def assert_brute_force_agrees(geometry: Geometry, theta, modes):
    brute = brute_force_modes(geometry, theta)
    poses = valid_poses(modes)
    assert len(brute) == int(modes.count)
    for pose in brute:
        assert pose_distance(poses, pose).min() <= SAME_POSE_TOL


def test_six_real_assembly_modes():
    modes, closure, fk_status, margins = verified_assembly_modes(
        SIX_MODES_GEOMETRY, SIX_MODES_THETA
    )
    assert int(modes.count) == 6
    assert_modes_are_verified(modes, closure, fk_status)
    assert np.all(np.asarray(margins) > 0.4)  # no mode near a parallel singularity
    # Each mode, fed back to IK in its own working modes, gives the frozen theta.
    for pose in valid_poses(modes):
        elbow_signs = None
        for signs in itertools.product([1.0, -1.0], repeat=3):
            g = SIX_MODES_GEOMETRY._replace(working_modes=jnp.array(signs))
            theta = np.asarray(ik_with_margins(g, jnp.asarray(pose))[0].theta)
            if np.abs(wrap(theta - np.asarray(SIX_MODES_THETA))).max() <= 1e-9:
                elbow_signs = signs
        assert elbow_signs is not None
    assert_brute_force_agrees(SIX_MODES_GEOMETRY, SIX_MODES_THETA, modes)


def test_two_modes_within_one_grid_cell_far_from_a_singularity():
    modes, closure, fk_status, margins = verified_assembly_modes(
        CLOSE_PAIR_GEOMETRY, CLOSE_PAIR_THETA
    )
    assert int(modes.count) == 2
    assert_modes_are_verified(modes, closure, fk_status)
    poses = valid_poses(modes)
    assert abs(wrap(poses[0, 2] - poses[1, 2])) < 2 * np.pi / 2048
    assert np.linalg.norm(poses[0, :2] - poses[1, :2]) > 0.4
    assert np.all(np.asarray(margins)[np.asarray(modes.valid)] > 0.5)
    assert_brute_force_agrees(CLOSE_PAIR_GEOMETRY, CLOSE_PAIR_THETA, modes)


@pytest.mark.parametrize("seed", [None, 15, 29], ids=["canonical_home", "four", "six"])
def test_count_matches_brute_force(seed):
    """canonical-1 at home (2 modes) and two perturbed robots (4 and 6 modes)."""
    if seed is None:
        geometry, pose = canonical_params().geometry, home_pose()
    else:
        geometry, pose = perturbed_canonical(np.random.default_rng(seed).uniform(size=24))
    ik, _ = ik_with_margins(geometry, pose)
    assert np.all(np.asarray(ik.status) == 0)
    modes, closure, fk_status, _ = verified_assembly_modes(geometry, ik.theta)
    assert_modes_are_verified(modes, closure, fk_status)
    assert_brute_force_agrees(geometry, ik.theta, modes)
