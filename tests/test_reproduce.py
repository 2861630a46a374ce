"""The measurements behind `rrr3jax reproduce-paper`'s claims, on closed forms."""

import numpy as np

from rrr3jax.reproduce.claims import critical_settling_bound, summarize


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
