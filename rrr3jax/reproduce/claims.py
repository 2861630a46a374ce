"""Reproduction layer: what the paper claims, measured on a step response, and its closed forms."""

from __future__ import annotations

import dataclasses

import numpy as np

from rrr3jax.robots.config import Config

STEP = 0.005  # the paper's step of every actuated joint [rad]
PAPER_KP, PAPER_KD = 0.01, 0.1  # Appendix C
CLAIMED_SETTLING = 0.4  # [s]


@dataclasses.dataclass(frozen=True)
class StepSummary:
    """What the paper's claims are about, measured on one step response.

    Attributes:
      value_at_claim: (3,) q at t = 0.4 s, as deviations from the start [rad].
      final_value: (3,) q at the end [rad]. final_error_percent: (3,) `|v_f - v_a| / v_f`.
      settling_time: () last exit from the 2% band of the step, any joint [s]; inf if
        still outside at the end.
      overshoot_percent: () largest excursion past the target, % of the step.
      oscillates: () whether the error changes sign more than once.
      status: () final model status.
    """

    value_at_claim: np.ndarray
    final_value: np.ndarray
    final_error_percent: np.ndarray
    settling_time: float
    overshoot_percent: float
    oscillates: bool
    status: int


def summarize(t, deviation, step: float, status: int) -> StepSummary:
    """`StepSummary` of joint deviations (N, 3) from the start toward `step` [rad]."""
    error = step - deviation
    outside = np.any(np.abs(error) > 0.02 * abs(step), axis=1)
    if not outside.any():
        settling = 0.0
    elif outside[-1]:
        settling = float("inf")
    else:
        settling = float(t[np.flatnonzero(outside)[-1] + 1])
    overshoot = float(max(0.0, np.max(-error * np.sign(step)) / abs(step) * 100.0))
    crossings = 0
    for joint in error.T:
        signs = np.sign(joint[np.abs(joint) > 1e-9 * abs(step)])
        crossings = max(crossings, int(np.count_nonzero(np.diff(signs) != 0)))
    claim = int(np.argmin(np.abs(t - CLAIMED_SETTLING)))
    return StepSummary(
        value_at_claim=deviation[claim],
        final_value=deviation[-1],
        final_error_percent=np.abs(error[-1]) / abs(step) * 100.0,
        settling_time=settling,
        overshoot_percent=overshoot,
        oscillates=bool(crossings > 1),
        status=status,
    )


def critical_settling_bound(kp: float = PAPER_KP, kd: float = PAPER_KD) -> tuple[float, float]:
    """Fastest 2% settling of a PD on any double integrator `a^-1 qdd = -Kp e - Kd qd`.

    The closed loop `s^2 + a Kd s + a Kp` settles fastest at critical damping,
    `a = 4 Kp / Kd^2`, with the double pole `w = 2 Kp / Kd`; its error
    `(1 + w t) exp(-w t)` falls to 2% at `w t = 5.834`. Returns `(a, t_s)`.
    """
    lo, hi = 1.0, 20.0  # (1 + x) exp(-x) decreases through 0.02 in between
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (1.0 + mid) * np.exp(-mid) > 0.02 else (lo, mid)
    return 4.0 * kp / kd**2, 0.5 * (lo + hi) / (2.0 * kp / kd)


def gravity_steady_state(config: Config, kp: float = PAPER_KP) -> np.ndarray:
    """Closed-form steady state of eq. (31) under PD: `q = q_d + Kp^-1 J^T [m_p g, 0]` (3,)."""
    import jax.numpy as jnp

    from rrr3jax.dynamics.paper import PaperModel

    params = config.params
    model = PaperModel(jnp.asarray(config.initial_pose))
    _, _, jac = model.linearization(params)
    force = np.concatenate([float(params.inertia.platform_mass) * np.asarray(params.gravity), [0]])
    return STEP + np.asarray(jac).T @ force / kp


def critical_gains(inertia: float, settling: float = CLAIMED_SETTLING) -> tuple[float, float]:
    """PD gains `(Kp, Kd)` of the critically damped loop `I qdd = -Kp e - Kd qd` whose
    2% settling time is `settling`: `wn = 5.8335 / settling`, `Kp = I wn^2`,
    `Kd = 2 sqrt(Kp I)` (`(1 + x) exp(-x) = 0.02` at `x = 5.8335`)."""
    wn = 5.8335 / settling
    kp = inertia * wn**2
    return kp, 2.0 * float(np.sqrt(kp * inertia))


def step_inertia(config: Config) -> float:
    """The full model's joint-space inertia along the paper's step `(1, 1, 1)` at the
    initial pose [kg m^2]: `e^T M_theta e / e^T e`, `M_theta` the derivative of the
    inverse dynamics at rest with respect to the joint accelerations."""
    import jax
    import jax.numpy as jnp

    from rrr3jax.dynamics.task import TaskModel

    params = jax.tree_util.tree_map(jnp.asarray, config.params)
    model = TaskModel()
    pose = jnp.asarray(config.initial_pose)
    observation = model.observe(params, model.initial_state(params, pose, jnp.zeros_like(pose)))
    direction = jnp.ones(3, pose.dtype)
    _, along = jax.jvp(
        lambda a: model.inverse_dynamics(params, observation, a), (jnp.zeros(3),), (direction,)
    )
    return float(direction @ along / (direction @ direction))
