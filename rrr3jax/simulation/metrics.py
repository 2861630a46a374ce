"""Simulation layer: response metrics of one simulated robot, for reports and sweeps.

Pure functions of one `Trajectory` (vmap them over a batch). They describe the
response to a joint set point: the target `r` (3,) (or one per saved sample,
(N, 3)), the initial angles `y0 = theta[0]` and the step `delta = r_final - y0`.
Definitions, on the saved samples:

- step size `S = max_j |delta_j|`; joint j is *stepped* if `|delta_j| > band * S`.
  A step no larger than rounding (`step_of`) counts as none: `delta = 0`, `S = 0`.
- settling time (band 2%): the time after which every joint stays within
  `|r_j - theta_j| <= band * S` of its target, i.e. the last time any joint
  leaves its band (linearly interpolated between samples); 0 if no joint ever
  leaves it. `inf` (not settled) if a joint is outside the band during the last
  `hold` fraction of the horizon (default 10%): a slow response that is only
  passing through the band at the end of the horizon does not count as settled.
- rise time (10-90%): per stepped joint, the time between the first crossings
  of 10% and 90% of its step (interpolated); the slowest stepped joint's;
  `inf` if one never reaches 90%.
- overshoot [%]: `100 max(0, max_t (theta_j - y0_j) / delta_j - 1)`, the
  largest over stepped joints.
- steady-state error [rad]: `max_j |r_j - theta_j|` at the last sample.
- IAE, ISE, ITAE: `error_integrals` of the joint error `r - theta`.
- peak torque [N m]: `max |tau|` over samples and joints.
- margins: the smallest type I and type II margins along the path.
- status: the first non-OK status (0 if none) and `failure_time` when it
  appeared (`inf` if none).

Without a step (`S = 0`, e.g. holding a pose) rise time and overshoot are NaN
(undefined) and settling uses an absolute band of `band` rad. Step metrics
assume a constant target; for a moving reference use the integrals. These are
for reporting (thresholds and argmax are not differentiable); a tuner's loss
can use `error_integrals`, which is.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from rrr3jax.simulation import Trajectory


class ErrorIntegrals(NamedTuple):
    """Integrals of a tracking error over time, summed over its components.

    Attributes:
      iae: () `int sum_j |e_j| dt` [rad s].
      ise: () `int sum_j e_j^2 dt` [rad^2 s].
      itae: () `int (t - t0) sum_j |e_j| dt` [rad s^2].
    """

    iae: Array
    ise: Array
    itae: Array


def trapezoid(t: Array, values: Array) -> Array:
    """Trapezoid rule `int values dt` () over samples `t` (N,) [s] of `values` (N,).

    Examples:
      >>> import jax.numpy as jnp
      >>> from rrr3jax.simulation.metrics import trapezoid
      >>> t = jnp.linspace(0.0, 1.0, 11)
      >>> round(float(trapezoid(t, t**2)), 6)
      0.335
    """
    return jnp.sum(0.5 * (values[1:] + values[:-1]) * jnp.diff(t))


def error_integrals(t: Array, error: Array) -> ErrorIntegrals:
    """IAE, ISE and ITAE of `error` (N, k) sampled at times `t` (N,) [s] (trapezoid rule).

    Differentiable (a tuner may use it as a loss); time in ITAE counts from `t[0]`.
    """
    absolute = jnp.sum(jnp.abs(error), axis=-1)
    return ErrorIntegrals(
        iae=trapezoid(t, absolute),
        ise=trapezoid(t, jnp.sum(error**2, axis=-1)),
        itae=trapezoid(t, (t - t[0]) * absolute),
    )


class ResponseMetrics(NamedTuple):
    """Scalar metrics () of one response; see the module docstring for definitions.

    Attributes:
      settling_time: [s] (2% band). rise_time: [s] (10-90%). overshoot: [%].
      steady_state_error: [rad]. iae, ise, itae: see `ErrorIntegrals`.
      peak_torque: [N m]. min_type_i_margin, min_type_ii_margin: [-].
      status: int32 first non-OK status. failure_time: [s] when it appeared.
    """

    settling_time: Array
    rise_time: Array
    overshoot: Array
    steady_state_error: Array
    iae: Array
    ise: Array
    itae: Array
    peak_torque: Array
    min_type_i_margin: Array
    min_type_ii_margin: Array
    status: Array
    failure_time: Array


METRIC_NAMES = ResponseMetrics._fields
METRIC_UNITS = dict(
    settling_time="s",
    rise_time="s",
    overshoot="%",
    steady_state_error="rad",
    iae="rad s",
    ise="rad^2 s",
    itae="rad s^2",
    peak_torque="N m",
    min_type_i_margin="-",
    min_type_ii_margin="-",
    status="code",
    failure_time="s",
)


def _first_crossing(t: Array, progress: Array, level) -> Array:
    """First time (interpolated) `progress` (N,) reaches `level`; `inf` if never."""
    reached = progress >= level
    k = jnp.argmax(reached)
    before = jnp.maximum(k - 1, 0)
    rise = progress[k] - progress[before]
    fraction = jnp.where(rise > 0, (level - progress[before]) / jnp.where(rise > 0, rise, 1), 1.0)
    time = jnp.where(k == 0, t[0], t[before] + fraction * (t[k] - t[before]))
    return jnp.where(jnp.any(reached), time, jnp.inf)


def _settling_time(t: Array, distance: Array, band, hold) -> Array:
    """Time from `t[0]` after which `distance` (N,) stays `<= band`, interpolated;
    `inf` unless it stays there for the last `hold` fraction of the horizon."""
    outside = distance > band
    n = distance.shape[0]
    last = n - 1 - jnp.argmax(outside[::-1])
    after = jnp.minimum(last + 1, n - 1)
    drop = distance[last] - distance[after]
    fraction = jnp.clip((distance[last] - band) / jnp.where(drop > 0, drop, 1), 0.0, 1.0)
    exit_time = t[last] + fraction * (t[after] - t[last])
    unsettled = (last == n - 1) | (exit_time > t[-1] - hold * (t[-1] - t[0]))
    time = jnp.where(unsettled, jnp.inf, exit_time - t[0])
    return jnp.where(jnp.any(outside), time, jnp.zeros_like(time))


def step_of(final_target: Array, initial: Array) -> tuple[Array, Array]:
    """`(delta (3,), S ())`: the step `r_final - y0` [rad] and its size `max_j |delta_j|`.

    Both are 0 where `S` is within rounding of `r_final`, `64 eps (1 + max_j
    |r_final_j|)`: for a robot that starts on its target the initial angles, rebuilt
    by inverse kinematics, may differ from the target's by an ulp, and a step of an
    ulp would scale the step metrics and losses by 1e16.

    Args:
      final_target: (3,) the final joint target `r_final` [rad].
      initial: (3,) the initial joint angles `y0` [rad].
    """
    delta = final_target - initial
    rounding = 64 * jnp.finfo(delta.dtype).eps * (1 + jnp.max(jnp.abs(final_target)))
    delta = jnp.where(jnp.max(jnp.abs(delta)) > rounding, delta, jnp.zeros_like(delta))
    return delta, jnp.max(jnp.abs(delta))


def response_metrics(
    trajectory: Trajectory,
    target: Array,
    band: float = 0.02,
    rise_levels=(0.1, 0.9),
    hold: float = 0.1,
) -> ResponseMetrics:
    """Metrics of one joint-space response (definitions in the module docstring).

    Args:
      trajectory: one (unbatched) `Trajectory` with N saved samples.
      target: (3,) or (N, 3) joint target `r` [rad] (deviations for the paper model).
      band: half-width of the settling band as a fraction of the step size.
      rise_levels: fractions of the step between which the rise time is taken.
      hold: fraction of the horizon a response must end inside the band to count
        as settled.

    Returns:
      The `ResponseMetrics`, () each.
    """
    t, theta = trajectory.t, trajectory.theta
    target = jnp.broadcast_to(target, theta.shape)
    error = target - theta
    delta, step = step_of(target[-1], theta[0])
    has_step = step > 0
    scale = jnp.where(has_step, step, 1.0)
    settling = _settling_time(t, jnp.max(jnp.abs(error), axis=-1), band * scale, hold)

    stepped = jnp.abs(delta) > band * step
    safe_delta = jnp.where(stepped, delta, 1.0)
    progress = (theta - theta[0]) / safe_delta  # (N, 3), 1 at the target
    low, high = rise_levels
    crossings = [
        (_first_crossing(t, progress[:, j], low), _first_crossing(t, progress[:, j], high))
        for j in range(theta.shape[-1])
    ]
    # reaching `high` implies having reached `low` first, so inf - inf cannot occur
    rise_j = jnp.stack([jnp.where(jnp.isinf(up), jnp.inf, up - lo) for lo, up in crossings])
    rise = jnp.max(jnp.where(stepped, rise_j, -jnp.inf))
    overshoot_j = 100.0 * jnp.maximum(jnp.max(progress, axis=0) - 1.0, 0.0)
    overshoot = jnp.max(jnp.where(stepped, overshoot_j, -jnp.inf))

    status = trajectory.status
    failed = status != 0
    first = jnp.argmax(failed)
    integrals = error_integrals(t, error)
    return ResponseMetrics(
        settling_time=settling,
        rise_time=jnp.where(has_step, rise, jnp.nan),
        overshoot=jnp.where(has_step, overshoot, jnp.nan),
        steady_state_error=jnp.max(jnp.abs(error[-1])),
        iae=integrals.iae,
        ise=integrals.ise,
        itae=integrals.itae,
        peak_torque=jnp.max(jnp.abs(trajectory.tau)),
        min_type_i_margin=jnp.min(trajectory.type_i_margin),
        min_type_ii_margin=jnp.min(trajectory.type_ii_margin),
        status=jnp.where(jnp.any(failed), status[first], 0).astype(jnp.int32),
        failure_time=jnp.where(jnp.any(failed), t[first] - t[0], jnp.inf),
    )
