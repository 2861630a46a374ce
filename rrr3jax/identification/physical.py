"""Identification layer: the inertia as one physically consistent vector, for gradient estimators.

The estimators optimize an unconstrained vector `u` of the free fields of
`rrr3jax.robots.params.Inertia`; every other field keeps its prior (config) value.
Masses and inertias are `scale * exp(u)`, positive by construction, with
`scale` the prior value (so `u = 0` is the prior and `u` a relative change).
COM fractions and the joint damping are free reals, `prior + scale * u`: the
damping is weakly determined over short output-error segments, and a log
parametrization lets the optimizer drive it towards zero, where its gradient
vanishes and it cannot come back.

Not every set of free fields is identifiable: the rotor and the proximal
link's own inertia enter only through their sum, and the platform mass cannot
be told apart from distal-link mass at the platform joints (see
`rrr3jax.identification.regressor`). The defaults free one field per identifiable
combination; `unidentified` names what a chosen set cannot separate.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from rrr3jax.identification.regressor import is_paper
from rrr3jax.robots.params import Inertia, RobotParams

COM_FIELDS = ("proximal_com", "distal_com")
COM_SCALE = 0.5
LINEAR_FIELDS = (*COM_FIELDS, "joint_damping")
# Starting magnitudes where the prior of a positive field is zero.
FALLBACK_SCALE = {
    "rotor": 1e-2,
    "proximal_mass": 1e-1,
    "proximal_inertia": 1e-3,
    "distal_mass": 1e-1,
    "distal_inertia": 1e-3,
    "platform_mass": 1e-1,
    "platform_inertia": 1e-2,
    "joint_damping": 1e-2,
}
FULL_DEFAULT = (
    "rotor",
    "proximal_mass",
    "distal_mass",
    "distal_inertia",
    "platform_inertia",
    "joint_damping",
)
PAPER_FIELDS = ("rotor", "platform_mass", "platform_inertia")
PAPER_DEFAULT = {"eq31": ("rotor", "platform_mass"), "eq32_34": ("rotor", "platform_inertia")}


def default_free(model) -> tuple[str, ...]:
    """The fields estimated by default: one per identifiable combination."""
    return PAPER_DEFAULT[model.reading] if is_paper(model) else FULL_DEFAULT


def _element_names(field: str, value: Array) -> list[str]:
    if np.ndim(value) == 0:
        return [field]
    return [f"{field}_{i + 1}" for i in range(np.shape(value)[0])]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Parametrization:
    """Free inertia fields of a prior robot, as one unconstrained vector.

    Attributes:
      free: names of the free `Inertia` fields, in `Inertia` order (static).
      prior: the robot whose other fields are kept.
      scale: one array per free field: the value at `u = 0` (log fields), or the
        change per unit of `u` (linear fields).
    """

    free: tuple[str, ...] = dataclasses.field(metadata=dict(static=True))
    prior: RobotParams
    scale: tuple[Array, ...]

    @property
    def size(self) -> int:
        """Length of `u`."""
        return sum(int(np.size(s)) for s in self.scale)

    def names(self) -> tuple[str, ...]:
        """Names of the elements of `u`: `rotor_1`, ..., `platform_mass`."""
        return tuple(
            n for f, s in zip(self.free, self.scale, strict=True) for n in _element_names(f, s)
        )

    def _split(self, u: Array) -> list[Array]:
        parts, start = [], 0
        for s in self.scale:
            size = int(np.size(s))
            parts.append(u[start : start + size].reshape(np.shape(s)))
            start += size
        return parts

    def field_values(self, u: Array) -> dict[str, Array]:
        """The free fields' values for `u` (n,)."""
        values = {}
        for field, scale, part in zip(self.free, self.scale, self._split(u), strict=True):
            if field in LINEAR_FIELDS:
                values[field] = getattr(self.prior.inertia, field) + scale * part
            else:
                values[field] = scale * jnp.exp(part)
        return values

    def values(self, u: Array) -> Array:
        """The free elements' physical values (n,), in `names()` order."""
        return jnp.concatenate([jnp.ravel(v) for v in self.field_values(u).values()])

    def params(self, u: Array) -> RobotParams:
        """The prior robot with the free fields set from `u` (n,)."""
        inertia = self.prior.inertia._replace(**self.field_values(u))
        return self.prior._replace(inertia=inertia)

    def raw(self, params: RobotParams) -> Array:
        """`u` (n,) of the free fields of `params`: the inverse of `params`.

        Positive fields must be positive (they are clipped to 1e-12 of their scale).
        """
        parts = []
        for field, scale in zip(self.free, self.scale, strict=True):
            value = getattr(params.inertia, field)
            if field in LINEAR_FIELDS:
                parts.append((value - getattr(self.prior.inertia, field)) / scale)
            else:
                parts.append(jnp.log(jnp.maximum(value / scale, 1e-12)))
        return jnp.concatenate([jnp.ravel(p) for p in parts])


def parametrization(model, prior: RobotParams, free=None) -> Parametrization:
    """The parametrization of `free` fields (default `default_free(model)`) around `prior`.

    Args:
      model: the dynamics model (the paper model uses fewer fields).
      prior: the robot whose values are kept and set the scales.
      free: names of `Inertia` fields to estimate, in any order.

    Raises:
      ValueError: for an unknown field, one the model does not use, or a repeat.
    """
    free = default_free(model) if free is None else tuple(free)
    usable = PAPER_FIELDS if is_paper(model) else Inertia._fields
    for name in free:
        if name not in usable:
            raise ValueError(
                f"cannot estimate {name!r} with the {'paper' if is_paper(model) else 'full'} "
                f"model: choose from {', '.join(usable)}"
            )
    if len(set(free)) != len(free) or not free:
        raise ValueError(f"the free fields must be distinct and not empty, got {free}")
    free = tuple(f for f in Inertia._fields if f in free)
    scale = []
    for name in free:
        value = jnp.asarray(getattr(prior.inertia, name))
        if name in COM_FIELDS:
            scale.append(jnp.full_like(value, COM_SCALE))
        else:
            scale.append(jnp.where(value > 0, value, FALLBACK_SCALE[name]))
    return Parametrization(free, prior, tuple(scale))


def unidentified(names, jacobian: np.ndarray, tolerance: float = 1e-7) -> list[str]:
    """Combinations of the free parameters a residual Jacobian (m, n) does not see.

    Each is written `0.71 rotor_1 - 0.71 proximal_inertia_1`: moving along it leaves
    the residuals unchanged to first order (singular value below `tolerance`
    times the largest, columns normalized).

    Args:
      names: (n,) names of the parameters, as `Parametrization.names()`.
      jacobian: (m, n) residual Jacobian.
      tolerance: relative singular value threshold.

    Returns:
      One string a combination, fields with no effect at all first.
    """
    j = np.asarray(jacobian, float)
    norms = np.linalg.norm(j, axis=0)
    flat = [names[k] for k in np.flatnonzero(norms == 0)]
    unit = j / np.where(norms > 0, norms, 1.0)
    _, s, vt = np.linalg.svd(unit, full_matrices=False)
    out = [f"{name} (no effect at all)" for name in flat]
    for k in np.flatnonzero(s < tolerance * s[0]):
        v = vt[k] * np.where(norms > 0, 1.0, 0.0)
        if not np.any(v):
            continue
        v = v / np.max(np.abs(v))
        terms = [f"{v[i]:+.2g} {names[i]}" for i in np.argsort(-np.abs(v)) if abs(v[i]) > 0.05]
        out.append(" ".join(terms))
    return out
