"""Identification layer: `IdentifyOptions`, the estimation settings of `identify`, checked.

Examples:
  >>> from rrr3jax.identification import IdentifyOptions, Noise
  >>> options = IdentifyOptions(estimators=("least_squares",), noise=Noise(tau=0.02))
  >>> options.replace(max_iterations=100).max_iterations
  100
  >>> IdentifyOptions(segment_duration=0.0)
  Traceback (most recent call last):
  ...
  ValueError: segment_duration = 0.0: give the output-error segment length in seconds, > 0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from rrr3jax.identification.data import Noise
from rrr3jax.robots.params import RobotParams

ESTIMATORS = ("least_squares", "equation_error", "output_error")
"""The estimators `identify` runs, in this order by default."""
DERIVATIVES = ("spline", "central")
"""How missing rates and accelerations are computed (`rrr3jax.identification.data.derivatives`)."""
CONTROL = ("continuous", "sampled")
"""How the output error replays the measured torques (see `rrr3jax.identification.output_error`)."""


@dataclasses.dataclass(frozen=True)
class IdentifyOptions:
    """How `identify` estimates: which estimators, on what, weighted how.

    Attributes:
      estimators: any of "least_squares" (linear, closed form), "equation_error"
        (inverse dynamics against the measured torque) and "output_error" (multiple
        shooting through the simulator), run in the order given.
      free: `Inertia` field names the gradient estimators estimate; None for
        `rrr3jax.identification.default_free(model)`, one per identifiable combination.
      noise: measurement noise standard deviations [rad, rad/s, N m]; where given
        (> 0) the residuals are weighted by them and the covariances use them,
        elsewhere the noise level is estimated from the residuals.
      derivative: "spline" or "central", how missing rates and accelerations are
        computed (`rrr3jax.identification.data.derivatives`).
      smoothing: smoothing-spline penalty, one or one per joint; 0 interpolates
        (noiseless data), None chooses it by generalized cross-validation.
      segment_duration: output-error segment length [s], rounded to whole samples.
      substeps: output-error integrator steps per sample interval.
      control: "continuous" (the measured torques interpolated between samples) or
        "sampled" (each held over its interval, a zero-order hold; needs
        `substeps=1`).
      replay_controller: the output error drives the model with the simulation's
        controller in closed loop instead of the measured torques.
      continuity_weight: weight of the multiple-shooting continuity penalties.
      initial: starting robot of the gradient estimators; None for the
        simulation's robot (the prior).
      warm_start: start the output error from the equation-error estimate when
        both run (each log-parametrized value within a factor 20 of the prior).
      max_iterations: optimizer iterations at most, per gradient estimator.

    Raises:
      ValueError: one line naming the option, for an unknown estimator, derivative
        or control mode, a bare string where names are expected, a negative noise
        level or smoothing penalty, a segment length that is not positive, a
        substep or iteration count that is not a whole number >= 1, or sampled
        control with substeps.
    """

    estimators: tuple[str, ...] = ESTIMATORS
    free: tuple[str, ...] | None = None
    noise: Noise = Noise()
    derivative: str = "spline"
    smoothing: float | tuple[float, ...] | None = 0.0
    segment_duration: float = 0.1
    substeps: int = 1
    control: str = "continuous"
    replay_controller: bool = False
    continuity_weight: float = 1.0
    initial: RobotParams | None = None
    warm_start: bool = True
    max_iterations: int = 400

    def __post_init__(self):
        estimators = _names("estimators", self.estimators)
        unknown = [e for e in estimators if e not in ESTIMATORS]
        if unknown or not estimators:
            raise ValueError(f"unknown estimator(s) {unknown}: choose from {', '.join(ESTIMATORS)}")
        self._set("estimators", estimators)
        if self.free is not None:
            self._set("free", _names("free", self.free))
        self._set("noise", _noise(self.noise))
        self._set("smoothing", _smoothing(self.smoothing))
        _choice("derivative", self.derivative, DERIVATIVES)
        _choice("control", self.control, CONTROL)
        self._set("substeps", _whole("substeps", self.substeps))
        self._set("max_iterations", _whole("max_iterations", self.max_iterations))
        if self.control == "sampled" and self.substeps != 1:
            raise ValueError(
                f"control = 'sampled' with substeps = {self.substeps}: a held torque sample "
                "spans one integrator step; use substeps = 1"
            )
        duration = _real(self.segment_duration)
        if duration is None or not 0 < duration < np.inf:
            raise ValueError(
                f"segment_duration = {self.segment_duration!r}: give the output-error segment "
                "length in seconds, > 0"
            )
        weight = _real(self.continuity_weight)
        if weight is None or not 0 <= weight < np.inf:
            raise ValueError(
                f"continuity_weight = {self.continuity_weight!r}: give a finite number >= 0 "
                "(1 weighs the continuity like the data)"
            )
        for name in ("replay_controller", "warm_start"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} = {getattr(self, name)!r}: give True or False")
        if self.initial is not None and not isinstance(self.initial, RobotParams):
            raise ValueError(
                f"initial: give a RobotParams (e.g. sim.params) or None, not a "
                f"{type(self.initial).__name__}"
            )

    def _set(self, name: str, value) -> None:
        object.__setattr__(self, name, value)  # a checked, normalized value (frozen class)

    def replace(self, **changes) -> IdentifyOptions:
        """A copy with some options changed (`dataclasses.replace`), checked again."""
        return dataclasses.replace(self, **changes)


def _real(value) -> float | None:
    """`value` as a float where it is one real number (not a bool or a string), else None."""
    if isinstance(value, bool | str) or np.ndim(value) != 0:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _names(option: str, value) -> tuple[str, ...]:
    if isinstance(value, str) or not isinstance(value, Sequence):
        raise ValueError(f"{option} = {value!r}: give a tuple of names, e.g. ({value!r},)")
    if not all(isinstance(name, str) for name in value):
        raise ValueError(f"{option} = {value!r}: give names (strings) only")
    return tuple(value)


def _noise(noise) -> Noise:
    if not isinstance(noise, Noise):
        raise ValueError(
            f"noise = {noise!r}: give a Noise(theta=..., theta_rate=..., tau=...) of standard "
            "deviations (0 where not known)"
        )
    values = {}
    for name, value in noise._asdict().items():
        values[name] = _real(value)
        if values[name] is None or not 0 <= values[name] < np.inf:
            raise ValueError(
                f"noise.{name} = {value!r}: a standard deviation must be a finite number >= 0 "
                "(0 where it is not known)"
            )
    return Noise(**values)


def _smoothing(value) -> float | tuple[float, ...] | None:
    """None (GCV), one penalty, or one per joint, as floats."""
    if value is None:
        return None
    try:
        penalties = np.asarray(value, float)
    except (TypeError, ValueError):
        penalties = np.full(2, np.nan)  # refused below
    if penalties.shape not in ((), (3,)) or not np.all((penalties >= 0) & (penalties < np.inf)):
        raise ValueError(
            f"smoothing = {value!r}: give a penalty >= 0 (0 interpolates), three (one per "
            "joint), or None to choose them by generalized cross-validation"
        )
    return float(penalties) if penalties.ndim == 0 else tuple(penalties.tolist())


def _choice(option: str, value, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{option} = {value!r}: choose one of {', '.join(choices)}")


def _whole(option: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{option} = {value!r}: give a whole number >= 1")
    return int(value)
