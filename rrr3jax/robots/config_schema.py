"""Robot layer: the config format, key by key, and the reader that checks a document against it.

Every key is described once (its type, shape, bounds, default, and the `kind` it
applies to) in the tables `_SECTIONS` and `_TRAJECTORY`; `parse_document` checks a
parsed TOML document against them, raising `ConfigError` with a one-line message
that names the dotted key, the value and the fix. The packaged robots
(`rrr3jax/robots/canonical-1.toml`) show every section.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

FEEDBACK_KINDS = ("pd", "pd_gravity", "computed_torque")
_REQUIRED = object()


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the key and the fix."""


def _integrator_names() -> tuple[str, ...]:
    try:
        from rrr3jax.integrators import NAMES
    except ImportError:  # fall back to the names the package ships with
        return ("euler", "heun", "rk4", "semi_implicit_euler")
    return tuple(sorted(NAMES))


@dataclasses.dataclass(frozen=True)
class _Key:
    """How one key is read: its type, shape, bounds, default and applicability."""

    kind: str  # "real", "int", "sign", "choice", "path" or "table"
    what: str = ""  # what the numbers are, for messages: "lengths [m]"
    shape: tuple[int, ...] = ()
    low: float | None = None  # lower bound, inclusive unless `strict`
    strict: bool = False
    default: Any = _REQUIRED  # _REQUIRED: must be given (where it applies)
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] = ()
    broadcast: bool = False  # a scalar is accepted for a (3,) value
    only_for: tuple[str, ...] = ()  # values of the table's `kind` it applies to
    fields: dict[str, _Key] | None = None  # for tables


def _vec(what, low=None, strict=False, **kw) -> _Key:
    return _Key("real", what, (3,), low, strict, **kw)


_POSE = "pose (x [m], y [m], phi [rad])"
_TRAJECTORY = {
    "kind": _Key("choice", choices=("circle",)),
    "center": _Key("real", "centre coordinates [m]", (2,)),
    "radius": _Key("real", "radius [m]", (), 0.0, True),
    "period": _Key("real", "period [s]", (), 0.0, True),
    "phi": _Key("real", "platform angle [rad]", (), default=0.0),
}
_SECTIONS = {
    "geometry": {
        "base": _Key("real", "base joint coordinates A_i [m]", (3, 2)),
        "platform": _Key("real", "platform joint coordinates c_i [m]", (3, 2)),
        "proximal": _vec("lengths [m]", 0.0, True),
        "distal": _vec("lengths [m]", 0.0, True),
        "working_modes": _Key("sign", "elbow signs, each 1 or -1", (3,)),
    },
    "inertia": {
        "rotor": _vec("actuator inertias [kg m^2]", 0.0),
        "proximal_mass": _vec("masses [kg]", 0.0),
        "distal_mass": _vec("masses [kg]", 0.0),
        "platform_mass": _Key("real", "mass [kg]", (), 0.0),
        "platform_inertia": _Key("real", "inertia [kg m^2]", (), 0.0),
        "joint_damping": _vec("damping coefficients [N m s / rad]", 0.0),
        "proximal_com": _vec("COM positions as fractions of l1 [-]", default=(0.5,) * 3),
        "distal_com": _vec("COM positions as fractions of l2 [-]", default=(0.5,) * 3),
        "proximal_inertia": _vec("inertias about the COM [kg m^2]", 0.0, default=None),
        "distal_inertia": _vec("inertias about the COM [kg m^2]", 0.0, default=None),
    },
    "environment": {"gravity": _Key("real", "gravity components [m / s^2]", (2,))},
    "initial": {"pose": _vec(_POSE), "velocity": _vec("velocity", default=(0.0,) * 3)},
    "model": {
        "kind": _Key("choice", choices=("full", "paper"), default="full"),
        "formulation": _Key(
            "choice", choices=("constrained", "task"), default="constrained", only_for=("full",)
        ),
        "reading": _Key("choice", choices=("eq31", "eq32_34"), default="eq31", only_for=("paper",)),
        "linearization_pose": _vec(_POSE, default=None, only_for=("paper",)),
    },
    "controller": {
        "kind": _Key("choice", choices=("none", *FEEDBACK_KINDS, "open_loop"), default="none"),
        "kp": _vec("gains", 0.0, default=(0.01,) * 3, broadcast=True, only_for=FEEDBACK_KINDS),
        "kd": _vec("gains", 0.0, default=(0.1,) * 3, broadcast=True, only_for=FEEDBACK_KINDS),
        "target_joints": _vec("joint angles [rad]", default=None, only_for=FEEDBACK_KINDS),
        "joint_step": _vec(
            "joint angle steps [rad]", default=None, broadcast=True, only_for=FEEDBACK_KINDS
        ),
        "target_pose": _vec(_POSE, default=None, only_for=FEEDBACK_KINDS),
        "trajectory": _Key("table", default=None, only_for=FEEDBACK_KINDS, fields=_TRAJECTORY),
        "space": _Key(
            "choice", choices=("joint", "task"), default="joint", only_for=("computed_torque",)
        ),
        "torque_file": _Key(
            "path", "the path of a CSV file with columns t,tau1,tau2,tau3", only_for=("open_loop",)
        ),
        "torque_limit": _vec("torque limits [N m]", 0.0, True, default=None, broadcast=True),
        "noise_std": _vec("standard deviations", 0.0, default=None, broadcast=True),
        "noise_seed": _Key("int", "an integer", low=-math.inf, default=0),
    },
    "simulation": {
        "duration": _Key("real", "duration [s]", (), 0.0, True, default=1.0),
        "dt": _Key("real", "time step [s]", (), 0.0, True, default=0.001),
        "integrator": _Key("choice", choices=_integrator_names, default="rk4"),
        "save_every": _Key("int", "an integer >= 1", low=1, default=1),
    },
}
_OPTIONAL_SECTIONS = ("model", "controller", "simulation")
_TOP = {
    name: _Key("table", fields=fields, default={} if name in _OPTIONAL_SECTIONS else _REQUIRED)
    for name, fields in _SECTIONS.items()
}


def _nearest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _choices(spec: _Key) -> tuple[str, ...]:
    return spec.choices() if callable(spec.choices) else spec.choices


def _describe(spec: _Key) -> str:
    if spec.kind == "choice":
        return f"one of {', '.join(_choices(spec))}"
    if spec.kind in ("int", "path"):
        return spec.what
    count = " x ".join(map(str, spec.shape)) or "a"
    finite = "" if spec.kind == "sign" else "finite "
    bound = "" if spec.low is None else "positive " if spec.strict else "non-negative "
    scalar = " (or one number for all three)" if spec.broadcast else ""
    return f"{count} {bound}{finite}{spec.what}{scalar}"


def _numbers(value) -> np.ndarray | None:
    def ok(v):
        if isinstance(v, (list, tuple)):
            return all(ok(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not ok(value):
        return None
    try:
        array = np.asarray(value)
    except ValueError:  # ragged lists
        return None
    if array.dtype == object:  # an integer beyond int64: as a float, inf beyond float64
        array = np.asarray(_floats(value), float)
    return array


def _floats(value):
    """Nested lists of Python numbers as floats, inf where an integer exceeds float64."""
    if isinstance(value, (list, tuple)):
        return [_floats(v) for v in value]
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _parse_value(value, spec: _Key, key: str, base_dir: Path):
    if spec.kind == "table":
        return _parse_table(value, spec.fields, key, base_dir)
    if spec.kind == "choice":
        if not isinstance(value, str) or value not in _choices(spec):
            hint = _nearest(value, _choices(spec)) if isinstance(value, str) else ""
            raise ConfigError(f"{key}: expected {_describe(spec)}, got {value!r}{hint}")
        return value
    if spec.kind == "path":
        if not isinstance(value, str) or not (base_dir / value).is_file():
            raise ConfigError(
                f"{key}: no file at {value!r} (relative to {base_dir.resolve()}); give "
                f"{spec.what}, relative to the config file's folder"
            )
        return (base_dir / value).resolve()
    if spec.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int) or value < spec.low:
            raise ConfigError(f"{key}: expected {_describe(spec)}, got {value!r}")
        return value
    array, desc = _numbers(value), _describe(spec)
    if array is None or not (array.shape == spec.shape or spec.broadcast and array.shape == ()):
        shape = " lists of ".join(map(str, spec.shape))
        hint = f"a list of {shape} numbers" if shape else "a number"
        raise ConfigError(f"{key}: expected {desc}, got {value!r}; give {hint}")
    if spec.kind == "sign":
        if array.dtype.kind != "i" or np.any(np.abs(array) != 1):
            raise ConfigError(f"{key}: expected {desc}, got {value!r}; write 1 or -1 per chain")
        return array.copy()
    if not np.all(np.isfinite(array)):
        shown = repr(value) if len(repr(value)) <= 60 else f"{repr(value)[:40]}... (beyond float64)"
        raise ConfigError(
            f"{key}: expected {desc}, got {shown}; replace nan/inf (or a number too large) "
            "by a finite number"
        )
    if spec.low is not None and np.any(array <= spec.low if spec.strict else array < spec.low):
        op = ">" if spec.strict else ">="
        raise ConfigError(
            f"{key}: expected {desc}, got {value!r}; make every value {op} {spec.low:g}"
        )
    if spec.shape == ():
        return float(array)
    array = np.broadcast_to(array, spec.shape).astype(np.float64)
    array.setflags(write=False)
    return array


def _parse_table(data, fields: dict[str, _Key], prefix: str, base_dir: Path) -> dict:
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix}: expected a table, got {data!r}; write [{prefix}] and keys")
    where = f"keys of [{prefix}] are" if prefix else "sections are"
    for name in data:
        if name not in fields:
            key = f"{prefix}.{name}" if prefix else name
            raise ConfigError(
                f"{key}: unknown {'key' if prefix else 'section'}; valid {where} "
                f"{', '.join(fields)}{_nearest(name, fields)}"
            )
    values: dict[str, Any] = {}
    for name, spec in fields.items():  # "kind" comes first: it decides what applies
        key = f"{prefix}.{name}" if prefix else name
        applies = not spec.only_for or values.get("kind") in spec.only_for
        given = data.get(name) is not None
        if given and not applies:
            raise ConfigError(
                f"{key}: only used when {prefix}.kind is one of "
                f"{', '.join(spec.only_for)}, not {values['kind']!r}; remove it"
            )
        if not given and applies and spec.default is _REQUIRED:
            what = (
                f"a [{name}] table with keys {', '.join(spec.fields)}"
                if spec.fields
                else (f"{name} = ... to [{prefix}]: {_describe(spec)}")
            )
            why = f" (needed when {prefix}.kind is {values['kind']!r})" if spec.only_for else ""
            raise ConfigError(
                f"{key}: missing required {'key' if prefix else 'section'}{why}; add {what}"
            )
        value = data[name] if given else spec.default if applies else None
        values[name] = None if value is None else _parse_value(value, spec, key, base_dir)
    return values


PARAM_KEYS = {
    "geometry.proximal_length": "geometry.proximal",
    "geometry.distal_length": "geometry.distal",
    "geometry.working_modes": "geometry.working_modes",
    **{f"inertia.{name}": f"inertia.{name}" for name in _SECTIONS["inertia"]},
}
"""The leaves of `RobotParams` (dotted paths) that follow a config key's rule, and the key."""


def violations(key: str, values) -> tuple[np.ndarray, str] | None:
    """Which rows of `values` (n, ...) break the rule of the config key `key`.

    Args:
      key: a dotted config key with numbers (`inertia.platform_mass`).
      values: (n, ...) values, one row per element.

    Returns:
      `(bad, rule)`: (n,) bool, True where a row breaks the rule, and the rule in words
      (`"> 0"`, `"1 or -1"`); None for a key without a rule beyond being a finite number.
    """
    section, _, name = key.partition(".")
    spec = _SECTIONS[section][name]
    flat = np.asarray(values, float).reshape(len(values), -1)
    if spec.kind == "sign":
        return np.any(np.abs(flat) != 1, axis=1), "1 or -1"
    if spec.low is None:
        return None
    bad = flat <= spec.low if spec.strict else flat < spec.low
    return np.any(bad, axis=1), f"{'>' if spec.strict else '>='} {spec.low:g}"


def parse_document(data, base_dir: Path) -> dict:
    """Every section of a parsed TOML document, checked and with defaults filled in.

    Args:
      data: the document, as `tomllib.load` returns it.
      base_dir: the folder relative paths are resolved against.

    Returns:
      `{section: {key: value}}`: numbers as floats or read-only float64 arrays of the
      key's shape, paths absolute, keys that do not apply None.

    Raises:
      ConfigError: on any unknown, missing or invalid key.
    """
    return _parse_value(data, _Key("table", fields=_TOP), "", base_dir)
