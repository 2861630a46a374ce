"""Response metrics on synthetic trajectories with known, hand-computed values.

First- and second-order step responses in closed form, sampled finely; the
expected settling, rise and peak times come from the formulas or from root
finding (`scipy.optimize.brentq`) on the closed form itself, never from the
sampled data.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.test_util
import numpy as np
import pytest
from scipy.optimize import brentq

from rrr3jax.algebra.phase import Phase
from rrr3jax.simulation import Trajectory
from rrr3jax.simulation.metrics import error_integrals, response_metrics
from rrr3jax.tuning import losses

T = np.linspace(0.0, 1.0, 10001)  # dt = 1e-4 s; one shape for every test: one compile
N = T.size
metrics = jax.jit(response_metrics)
# Linear interpolation between samples 1e-4 s apart errs by O(dt^2 y'') on a crossing
# time: 1e-6 s is far above that and far below a sample step (a lookup would fail).
TIME_TOL = 1e-6


def trajectory(theta, tau=None, type_i=None, type_ii=None, status=None) -> Trajectory:
    """A `Trajectory` with the given joint samples (N, 3); other fields zero or given."""
    zeros3 = np.zeros((N, 3))
    return Trajectory(
        t=T,
        theta=np.asarray(theta),
        theta_rate=zeros3,
        pose=zeros3,
        pose_rate=zeros3,
        tau=zeros3 if tau is None else tau,
        platform_wrench=zeros3,
        energy=np.zeros(N),
        work=np.zeros(N),
        type_i_margin=np.ones(N) if type_i is None else type_i,
        type_ii_margin=np.ones(N) if type_ii is None else type_ii,
        working_modes=np.ones((N, 3)),
        assembly_sign=np.ones(N),
        closure=np.zeros(N),
        status=np.zeros(N, np.int32) if status is None else status,
        final_state=Phase(np.zeros(3), np.zeros(3)),
    )


def test_first_order_step_matches_closed_form():
    tau_c, step = 0.1, np.array([1.0, 1.0, 1.0])  # time constant [s], step [rad]
    y = step * (1 - np.exp(-T / tau_c))[:, None]
    m = metrics(trajectory(y), jnp.asarray(step))
    # |e| = exp(-t/tau) <= 0.02 from tau ln 50; 10% -> 90% takes tau ln 9.
    np.testing.assert_allclose(m.settling_time, tau_c * np.log(50), atol=TIME_TOL)
    np.testing.assert_allclose(m.rise_time, tau_c * np.log(9), atol=TIME_TOL)
    assert float(m.overshoot) == 0.0
    np.testing.assert_allclose(m.steady_state_error, np.exp(-1 / tau_c), rtol=1e-12)
    # Closed-form integrals over [0, 1] s, three joints; trapezoid error ~ dt^2/(12 tau^2).
    e1, e2 = np.exp(-1 / tau_c), np.exp(-2 / tau_c)
    np.testing.assert_allclose(m.iae, 3 * tau_c * (1 - e1), rtol=1e-6)
    np.testing.assert_allclose(m.ise, 3 * tau_c / 2 * (1 - e2), rtol=1e-6)
    np.testing.assert_allclose(m.itae, 3 * tau_c**2 * (1 - e1 * (1 + 1 / tau_c)), rtol=1e-6)
    assert int(m.status) == 0 and np.isinf(m.failure_time)


def second_order(zeta, omega):
    """Unit step response of `y'' + 2 zeta omega y' + omega^2 y = omega^2` (underdamped)."""
    damped = omega * np.sqrt(1 - zeta**2)

    def y(t):
        decay = np.exp(-zeta * omega * t) / np.sqrt(1 - zeta**2)
        return 1 - decay * np.sin(damped * t + np.arccos(zeta))

    return y, damped


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_second_order_step_matches_closed_form(sign):
    zeta, omega = 0.2, 30.0  # settles in about 4 / (zeta omega) = 0.67 s, inside [0, 1] s
    y, damped = second_order(zeta, omega)
    step = sign * np.array([0.05, 0.05, 0.05])
    response = step * y(T)[:, None]
    m = metrics(trajectory(response), jnp.asarray(step))
    overshoot = 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))  # 52.66 %
    np.testing.assert_allclose(m.overshoot, overshoot, rtol=1e-6)  # peak within a sample
    t10 = brentq(lambda t: y(t) - 0.1, 0, np.pi / damped)
    t90 = brentq(lambda t: y(t) - 0.9, 0, np.pi / damped)
    np.testing.assert_allclose(m.rise_time, t90 - t10, atol=TIME_TOL)
    # Settling: the last crossing of |y - 1| = 0.02, bracketed on a 1e-6 s grid of the
    # closed form and refined by root finding.
    fine = np.linspace(0, 1, 1_000_001)
    outside = np.flatnonzero(np.abs(y(fine) - 1) > 0.02)
    last = outside[-1]
    t_settle = brentq(lambda t: abs(y(t) - 1) - 0.02, fine[last], fine[last + 1])
    np.testing.assert_allclose(m.settling_time, t_settle, atol=TIME_TOL)
    assert 0.5 < t_settle < 1.0  # between a sample grid's ends, in the oscillating tail


def test_multi_joint_settling_is_the_last_exit_of_any_joint():
    """Steps 1 and -0.5 rad (time constants 0.05 s, 0.08 s) and a held joint that a
    bump of 0.03 rad pushes out of the common band (2% of the largest step)."""
    tau1, tau2, width = 0.05, 0.08, 0.05
    target = np.array([1.0, -0.5, 0.0])
    y = np.stack(
        [
            1.0 * (1 - np.exp(-T / tau1)),
            -0.5 * (1 - np.exp(-T / tau2)),
            0.03 * np.exp(-(((T - 0.5) / width) ** 2)),
        ],
        axis=1,
    )
    m = metrics(trajectory(y), jnp.asarray(target))
    # Joint 1 settles at tau1 ln 50 = 0.196 s, joint 2 at tau2 ln 25 = 0.258 s (its
    # error 0.5 e^(-t/tau2) within 0.02), and the bump leaves 0.02 last at
    # 0.5 + width sqrt(ln 1.5) = 0.532 s.
    assert tau2 * np.log(25) < 0.5
    np.testing.assert_allclose(m.settling_time, 0.5 + width * np.sqrt(np.log(1.5)), atol=TIME_TOL)
    # Rise: the slowest stepped joint (the held joint is not stepped: excluded).
    np.testing.assert_allclose(m.rise_time, tau2 * np.log(9), atol=TIME_TOL)
    assert float(m.overshoot) == 0.0  # the bump is on the unstepped joint
    final = np.abs(target - y[-1])
    np.testing.assert_allclose(m.steady_state_error, final.max(), rtol=1e-12)


def test_a_response_entering_the_band_at_the_horizon_is_not_settled():
    """Settled only if inside the band for the last `hold` of the horizon (default 10%)."""
    step = np.ones(3)
    late = step * np.clip(T / 0.95, 0, 1)[:, None]  # a ramp reaching the target at 0.95 s
    entry = 0.98 * 0.95  # within 2% from t = 0.931 s, 0.069 s before the end
    m = metrics(trajectory(late), jnp.asarray(step))
    assert np.isinf(m.settling_time)
    m = jax.jit(lambda tr, r: response_metrics(tr, r, hold=0.05))(trajectory(late), step)
    np.testing.assert_allclose(m.settling_time, entry, atol=TIME_TOL)


def test_unreached_targets_held_poses_and_failures():
    step = np.ones(3)
    halfway = 0.5 * (1 - np.exp(-T / 0.1))[:, None] * step  # never reaches 90%
    m = metrics(trajectory(halfway), jnp.asarray(step))
    assert np.isinf(m.settling_time) and np.isinf(m.rise_time)

    held = np.zeros((N, 3))  # no step: the target is where the robot is
    m = metrics(trajectory(held), jnp.zeros(3))
    assert float(m.settling_time) == 0.0
    assert np.isnan(m.rise_time) and np.isnan(m.overshoot)
    assert float(m.iae) == 0.0
    # held an ulp off a target of ~1.4 rad (initial angles rebuilt by inverse
    # kinematics): still no step, where a step of an ulp made the loss's overshoot 1e30
    target = np.array([1.38744337, 3.48183848, -0.70695172])
    off = np.broadcast_to(np.nextafter(target, 10.0), (N, 3))
    m = metrics(trajectory(off), jnp.asarray(target))
    assert float(m.settling_time) == 0.0 and np.isnan(m.overshoot)
    targets = jnp.broadcast_to(jnp.asarray(target), (N, 3))
    overshoot = losses.overshoot(jnp.asarray(T), jnp.asarray(off), targets, 0.02, 0.05)
    assert 0.0 == float(overshoot)

    status = np.zeros(N, np.int32)
    status[4000:] = 2  # type II from sample 4000 (t = 0.4 s), kept as rollout keeps it
    tau = np.zeros((N, 3))
    tau[123, 1] = -7.5  # the peak is a magnitude
    tau[200, 2] = 3.0
    margins = np.linspace(1.0, 0.2, N)
    m = metrics(
        trajectory(held, tau=tau, type_i=margins, type_ii=margins[::-1], status=status),
        jnp.zeros(3),
    )
    assert int(m.status) == 2
    np.testing.assert_allclose(m.failure_time, 0.4, rtol=1e-12)
    assert float(m.peak_torque) == 7.5
    np.testing.assert_allclose([m.min_type_i_margin, m.min_type_ii_margin], [0.2, 0.2])


def test_time_varying_target_integrals():
    """A ramp target r = t tracked with a constant lag 0.1 rad: |e| = 0.1 everywhere."""
    ramp = np.repeat(T[:, None], 3, 1)
    m = metrics(trajectory(ramp - 0.1), jnp.asarray(ramp))
    # Trapezoid is exact for constant and linear integrands.
    np.testing.assert_allclose(m.iae, 3 * 0.1, rtol=1e-12)
    np.testing.assert_allclose(m.ise, 3 * 0.01, rtol=1e-12)
    np.testing.assert_allclose(m.itae, 3 * 0.1 / 2, rtol=1e-12)


def test_metrics_vmap_matches_single_calls():
    step = np.ones(3)
    first = step * (1 - np.exp(-T / 0.1))[:, None]
    second = step * (1 - np.exp(-T / 0.2))[:, None]
    batch = jax.tree_util.tree_map(
        lambda a, b: np.stack([a, b]), trajectory(first), trajectory(second)
    )
    batched = jax.jit(jax.vmap(response_metrics, in_axes=(0, None)))(batch, jnp.asarray(step))
    for k, single in enumerate([trajectory(first), trajectory(second)]):
        expected = metrics(single, jnp.asarray(step))
        for name, value in expected._asdict().items():
            np.testing.assert_allclose(getattr(batched, name)[k], value, rtol=1e-13)


def test_error_integrals_are_differentiable_for_a_tuner():
    t = jnp.linspace(0.0, 0.5, 51)
    error = jnp.stack([jnp.sin(7 * t) + 1.5, jnp.cos(3 * t) - 2.0, 0.1 + t], axis=1)
    integrals = jax.jit(lambda e: jnp.stack(error_integrals(t, e)))
    jax.test_util.check_grads(integrals, (error,), order=1, modes=("rev",))
    # And they agree with the trapezoid rule written out in NumPy (rtol 1e-12).
    e, tt = np.asarray(error), np.asarray(t)
    iae = np.trapezoid(np.abs(e).sum(1), tt)
    itae = np.trapezoid(tt * np.abs(e).sum(1), tt)
    ise = np.trapezoid((e**2).sum(1), tt)
    np.testing.assert_allclose(error_integrals(t, error), [iae, ise, itae], rtol=1e-12)
