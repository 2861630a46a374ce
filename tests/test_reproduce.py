"""The measurements behind `rrr3jax reproduce-paper`'s claims, on closed forms; the
inertia that explains its tuned gains against the SciPy reference model; the host
L-BFGS and forward-mode gradient its full-model tuning uses, against reverse mode and
test_tune's independent LQR optimum."""

import numpy as np
import pytest
import reference_model
import test_tune
from helpers import canonical_path

from rrr3jax.reproduce.cases import canonical_data
from rrr3jax.reproduce.claims import (
    STEP,
    critical_gains,
    critical_settling_bound,
    step_inertia,
    summarize,
)
from rrr3jax.robots.config import config_from_dict
from rrr3jax.tuning import TuneOptions, tune
from rrr3jax.tuning._tune import _value_and_grad
from rrr3jax.tuning.objective import Parametrization
from rrr3jax.tuning.scenarios import make_scenarios


def test_critical_settling_bound_is_the_critically_damped_2_percent_time():
    """(1 + w t) exp(-w t) = 0.02 (1e-12) at w t = 5.834, w = 2 Kp / Kd = 0.2 / s."""
    inertia, settling = critical_settling_bound(0.01, 0.1)
    assert abs(inertia - 4.0) < 1e-12
    x = settling * 0.2
    assert abs((1 + x) * np.exp(-x) - 0.02) < 1e-12
    assert abs(settling - 5.834 / 0.2) < 1e-2  # 5.834: the rounded root


def test_summarize_a_first_order_step():
    """q = s (1 - exp(-t / T)) leaves the 2% band at T ln 50 (to one sample of 1 ms)."""
    t = np.linspace(0.0, 2.0, 2001)
    step, tau = 0.005, 0.1
    q = step * (1.0 - np.exp(-t / tau))[:, None] * np.ones(3)
    s = summarize(t, q, step, status=0)
    assert abs(s.settling_time - tau * np.log(50.0)) <= 1e-3
    assert s.overshoot_percent == 0.0 and not s.oscillates
    np.testing.assert_allclose(s.final_error_percent, 100 * np.exp(-20.0), rtol=1e-6)


def test_critical_gains_settle_the_double_integrator_in_the_claimed_time():
    """Kp = I wn^2, Kd = 2 sqrt(Kp I): damping ratio 1 and (1 + wn t) exp(-wn t) = 0.02
    at t = 0.4 s (1e-4, the rounding of 5.8335)."""
    inertia = 0.2
    kp, kd = critical_gains(inertia)
    wn = np.sqrt(kp / inertia)
    assert abs(kd / (2 * np.sqrt(kp * inertia)) - 1.0) < 1e-12
    x = wn * 0.4
    assert abs((1 + x) * np.exp(-x) - 0.02) < 1e-4


def test_step_inertia_matches_the_reference_model():
    """e^T M_theta e / 3 from the independent SciPy model's 9x9 mass matrix reduced to the
    actuated joints through its loop-closure velocities (1e-9 relative)."""
    robot = reference_model.ReferenceRobot.from_toml(canonical_path())
    config = config_from_dict(canonical_data())
    q = reference_model.assemble(robot, np.asarray(config.initial_pose))
    # qd = G_X Xdot for unit twists; theta rows of G_X are dtheta/dX
    g_pose = np.column_stack([reference_model.velocities(robot, q, e) for e in np.eye(3)])
    g_theta = g_pose @ np.linalg.inv(g_pose[:3])
    m_theta = g_theta.T @ reference_model.mass_matrix(robot, q) @ g_theta
    e = np.ones(3)
    expected = e @ m_theta @ e / 3.0
    assert abs(step_inertia(config) - expected) <= 1e-9 * expected


@pytest.fixture(scope="module")
def lqr_simulation():
    """test_tune's LQR simulation: the paper model without gravity, PD, per-joint gains."""
    return test_tune.simulation_of(
        {"kind": "paper"},
        dict(kind="pd", joint_step=STEP, kp=[50.0, 80.0, 400.0], kd=[2.0, 3.0, 10.0]),
        duration=test_tune.LQR_DURATION,
        save_every=1,
        gravity=[0.0, 0.0],
    )


def test_forward_gradient_matches_reverse_mode(lqr_simulation):
    """`gradient="forward"` (one jvp per gain) equals jax.grad of the same loss (1e-10)."""
    parametrization = Parametrization()
    z = parametrization.initial(lqr_simulation.gains, lqr_simulation.controller)
    args = (lqr_simulation, make_scenarios(lqr_simulation), test_tune.LQR_LOSS)
    v_rev, g_rev = _value_and_grad(z, *args, parametrization, "reverse")
    v_fwd, g_fwd = _value_and_grad(z, *args, parametrization, "forward")
    assert float(v_fwd) == pytest.approx(float(v_rev), rel=1e-12)
    for name in ("kp", "kd"):
        np.testing.assert_allclose(g_fwd[name], g_rev[name], rtol=1e-10, atol=0)


def test_scipy_lbfgs_reaches_the_independent_optimum(lqr_simulation):
    """SciPy's L-BFGS-B with forward-mode gradients reaches the optimum of the exact
    sampled linear response (Nelder-Mead on matrix exponentials, as in test_tune: 1e-4)."""
    options = TuneOptions(optimizer="scipy_lbfgs", gradient="forward", iterations=60)
    result = tune(lqr_simulation, test_tune.LQR_LOSS, options=options)
    kp_star, kd_star = np.exp(test_tune.independent_optimum().x)
    assert result.converged, result.message
    np.testing.assert_allclose(result.gains.kp, kp_star, rtol=1e-4)
    np.testing.assert_allclose(result.gains.kd, kd_star, rtol=1e-4)
    losses = [r["loss"] for r in result.history]
    assert losses[-1] < losses[0] and result.loss == min(losses + [result.loss])
    assert len(result.history) <= result.evaluations
