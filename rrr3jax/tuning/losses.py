"""Tuning layer: differentiable loss terms of a simulated response.

Every term is a pure, smooth function of one `Trajectory`'s saved samples (vmap
over a batch), integrated with the trapezoid rule of `rrr3jax.simulation.metrics` (shared
with the non-differentiable `response_metrics`, so `ise` here is the metric's
ISE of the scaled error). With `e = (r - theta) / error_scale` the joint error
against the reference `r(t)` (dimensionless) and `u = tau / torque_scale`:

- `ise`: `int sum_j e_j^2 dt` [s]; `itae`: `int (t - t0) sum_j |e_j| dt` [s^2].
- `effort`: `int sum_j u_j^2 dt` [s].
- `overshoot`: `int sum_j [k softplus(s_j / k)]^2 dt` [s], with `s_j` the signed
  overshoot of joint j beyond its final target as a fraction of its step
  (`(theta_j - r_j) / delta_j`, `delta = r(T) - theta(0)`, 0 within rounding as in
  `rrr3jax.simulation.metrics.step_of`; joints that do not step are left out) and
  `k = overshoot_softness`. Without overshoot it is at most `(k ln 2)^2` per joint
  and second; where it overshoots by more than `k`, `int s^2 dt`.
- `torque_limit`: `int sum_j [k softplus((|tau_j| - limit_j) / k) / torque_scale]^2 dt`
  [s], `k = torque_softness * limit_j`; 0 for an infinite limit. It sees the
  torque the actuators deliver: keep `limit` below a hard `Actuation.torque_limit`.
- `settling`: a smooth 2% settling time [s]. The soft indicator of leaving the
  band, `out(t) = sigmoid((smax_j |r_j - theta_j| - b) / (w b))` with `smax` a
  smooth maximum (log-sum-exp at a tenth of the edge width), `b = band *
  max_j |delta_j|` (`band` rad without a step, as in `rrr3jax.simulation.metrics`) and
  `w = settling_softness`, time-weighted:
  `T_s = sqrt(2 int (t - t0) out(t) dt)`, which is the settling time for a
  response that leaves the band once and the larger the later it leaves it
  again. With `settling_target` the term is `((T_s - target) / target)^2`.
- `status`: the fraction of saved samples whose status is not OK (constant
  between failures, so it has no gradient: it tells an optimizer's line search
  that a step ran into a singularity or diverged).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.dynamics.base import OK
from rrr3jax.robots.params import RobotParams
from rrr3jax.simulation import Trajectory
from rrr3jax.simulation.metrics import error_integrals, step_of, trapezoid

TERMS = ("ise", "itae", "effort", "overshoot", "torque_limit", "settling", "status")


def reference_angles(trajectory: Trajectory, reference, params: RobotParams) -> Array:
    """The reference's joint angles `r(t)` (N, 3) [rad] at the saved samples `trajectory.t`."""
    return jax.vmap(lambda t: reference.joints(params, t).value)(trajectory.t)


def _soft_positive(x: Array, softness) -> Array:
    """`softness * softplus(x / softness)`: `max(x, 0)` smoothed over `softness`."""
    return softness * jax.nn.softplus(x / softness)


def overshoot(t: Array, theta: Array, target: Array, band: float, softness: float) -> Array:
    """Smooth overshoot penalty () [s]: `int sum_j [k softplus(s_j / k)]^2 dt`.

    See the module docstring.

    Args:
      t: (N,) sample times [s].
      theta: (N, 3) joint angles [rad].
      target: (N, 3) reference angles [rad]; its last row is the final target.
      band: joints whose step is at most `band` times the largest are left out.
      softness: `k`, the smoothing as a fraction of the step.
    """
    delta, step = step_of(target[-1], theta[0])
    stepped = jnp.abs(delta) > band * step
    signed = (theta - target[-1]) / jnp.where(stepped, delta, 1.0)
    penalty = jnp.where(stepped, _soft_positive(signed, softness) ** 2, 0.0)
    return trapezoid(t, jnp.sum(penalty, axis=-1))


def torque_limit(t: Array, tau: Array, limit: Array, scale: float, softness: float) -> Array:
    """Smooth torque-limit penalty () [s]; see the module docstring.

    `int sum_j [k softplus((|tau_j| - limit_j) / k) / scale]^2 dt`, `k = softness limit_j`.

    Args:
      t: (N,) sample times [s].
      tau: (N, 3) torques [N m].
      limit: (3,) limits [N m]; inf for no penalty.
      scale: the torque that counts as 1 [N m].
      softness: `k / limit_j`, the smoothing as a fraction of the limit.
    """
    finite = jnp.isfinite(limit)
    safe_limit = jnp.where(finite, limit, 1.0)
    excess = _soft_positive(jnp.abs(tau) - safe_limit, softness * safe_limit) / scale
    return trapezoid(t, jnp.sum(jnp.where(finite, excess**2, 0.0), axis=-1))


def settling_time(t: Array, theta: Array, target: Array, band: float, softness: float) -> Array:
    """Smooth settling time `T_s` () [s]; see the module docstring.

    For a response that leaves its band once it is the 2% settling time of
    `rrr3jax.simulation.metrics` to about the time the error takes to cross the soft edge
    (`softness` of the band): within `0.1 tc` for `exp(-t / tc)`, 0.4% late for a
    critically damped step sampled at 1 ms.

    Args:
      t: (N,) sample times [s].
      theta: (N, 3) joint angles [rad].
      target: (N, 3) reference angles [rad]; its last row is the final target.
      band: half-width of the settling band as a fraction of the step.
      softness: width of the soft band edge as a fraction of the band.
    """
    _, step = step_of(target[-1], theta[0])
    width = band * jnp.where(step > 0, step, 1.0)
    # the largest joint error, smoothed over a tenth of the band edge (biased up by at
    # most that times ln 3, against the edge's own width softness * width)
    temperature = 0.1 * softness * width
    largest = temperature * jax.nn.logsumexp(jnp.abs(target - theta) / temperature, axis=-1)
    outside = jax.nn.sigmoid((largest - width) / (softness * width))
    weighted = 2.0 * trapezoid(t, (t - t[0]) * outside)
    floor = jnp.square(jnp.min(jnp.diff(t)))  # keeps the square root's slope finite at 0
    return jnp.sqrt(weighted + floor) - jnp.sqrt(floor)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Loss:
    """A weighted sum of the terms of the module docstring.

    The weights are leaves (sweep or vmap them); the settings are static.

    Attributes:
      ise, itae, effort, overshoot, torque_limit, settling, status: weights (0: off).
      error_scale: [rad] the error that counts as 1 (e.g. the step size).
      torque_scale: [N m] the torque that counts as 1.
      band: settling band as a fraction of the step (0.02: 2%).
      settling_softness: width of the soft band edge as a fraction of the band.
      settling_target: [s] a settling time to match, or None to minimize it.
      overshoot_softness: smoothing of the overshoot, a fraction of the step.
      limit: (3,) or () soft torque limit [N m] of `torque_limit` (inf: none).
      torque_softness: smoothing of the torque limit, a fraction of the limit.
    """

    ise: float = 0.0
    itae: float = 0.0
    effort: float = 0.0
    overshoot: float = 0.0
    torque_limit: float = 0.0
    settling: float = 0.0
    status: float = 0.0
    error_scale: float = dataclasses.field(default=1.0, metadata=dict(static=True))
    torque_scale: float = dataclasses.field(default=1.0, metadata=dict(static=True))
    band: float = dataclasses.field(default=0.02, metadata=dict(static=True))
    settling_softness: float = dataclasses.field(default=0.1, metadata=dict(static=True))
    settling_target: float | None = dataclasses.field(default=None, metadata=dict(static=True))
    overshoot_softness: float = dataclasses.field(default=1e-3, metadata=dict(static=True))
    limit: float | tuple[float, float, float] = dataclasses.field(
        default=float("inf"), metadata=dict(static=True)
    )
    torque_softness: float = dataclasses.field(default=0.02, metadata=dict(static=True))

    def __post_init__(self):
        for name in ("error_scale", "torque_scale", "band", "settling_softness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Loss.{name} must be positive, got {getattr(self, name)!r}")
        for name in ("overshoot_softness", "torque_softness"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Loss.{name} must be positive, got {getattr(self, name)!r}")
        if self.settling_target is not None and not self.settling_target > 0:
            raise ValueError(
                f"Loss.settling_target must be a positive time [s] or None, got "
                f"{self.settling_target!r}"
            )

    def weights(self) -> dict[str, Array]:
        """The weight of every term, by name."""
        return {name: getattr(self, name) for name in TERMS}

    def terms(self, trajectory: Trajectory, reference, params: RobotParams) -> dict[str, Array]:
        """Every term () of one trajectory, by name (`TERMS`).

        Args:
          trajectory: one (unbatched) `Trajectory` of N saved samples.
          reference: the reference it tracked (its `joints` give `r(t)`).
          params: the robot the reference is evaluated for.
        """
        t, theta = trajectory.t, trajectory.theta
        target = reference_angles(trajectory, reference, params)
        integrals = error_integrals(t, (target - theta) / self.error_scale)
        limit = jnp.broadcast_to(jnp.asarray(self.limit, theta.dtype), (3,))
        settling = settling_time(t, theta, target, self.band, self.settling_softness)
        if self.settling_target is not None:
            settling = jnp.square(settling / self.settling_target - 1.0)
        return dict(
            ise=integrals.ise,
            itae=integrals.itae,
            effort=trapezoid(t, jnp.sum(jnp.square(trajectory.tau / self.torque_scale), -1)),
            overshoot=overshoot(t, theta, target, self.band, self.overshoot_softness),
            torque_limit=torque_limit(
                t, trajectory.tau, limit, self.torque_scale, self.torque_softness
            ),
            settling=settling,
            status=jnp.mean((trajectory.status != OK).astype(theta.dtype)),
        )

    def total(self, terms: dict[str, Array]) -> Array:
        """The weighted sum of `terms` (as `terms` returns them, of any batch shape)."""
        return sum(weight * terms[name] for name, weight in self.weights().items())

    def __call__(self, trajectory: Trajectory, reference, params: RobotParams) -> Array:
        """The weighted sum () of the terms of one trajectory (arguments as for `terms`)."""
        return self.total(self.terms(trajectory, reference, params))
