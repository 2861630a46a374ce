"""Configuration files: TOML in, a validated `Config` out.

The format is that of `shared/configs/canonical-1.toml`, read as it is and
extended with optional keys. Sections `[geometry]`, `[inertia]`,
`[environment]` and `[initial]` are required; `[model]`, `[controller]` and
`[simulation]` take defaults when absent. Every key is described once, in the
tables `_SECTIONS` and `_TRAJECTORY` below; a bad value raises `ConfigError`
before anything is traced, with a one-line message that names the dotted key,
the value and the fix.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from rrr3jax.params import RobotParams, make_params

FEEDBACK_KINDS = ("pd", "pd_gravity", "computed_torque")
_REQUIRED = object()


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the key and the fix."""


def _integrator_names() -> tuple[str, ...]:
    try:
        from rrr3jax.integrators import NAMES
    except ImportError:  # the integrators package is younger than this module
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


@dataclasses.dataclass(frozen=True, eq=False)
class ModelConfig:
    """`[model]`: `kind` "full" or "paper"; `formulation` ("constrained" or "task",
    full model only); `reading` ("eq31" or "eq32_34", paper model only);
    `linearization_pose` (3,) where the paper model takes its Jacobians
    (defaults to `initial.pose`; paper model only). Inapplicable fields are None."""

    kind: str
    formulation: str | None
    reading: str | None
    linearization_pose: np.ndarray | None


@dataclasses.dataclass(frozen=True, eq=False)
class TrajectoryConfig:
    """`controller.trajectory`: a circle of the platform centroid, `center` (2,) [m],
    `radius` [m], travelled once every `period` [s] at platform angle `phi` [rad]."""

    kind: str
    center: np.ndarray
    radius: float
    period: float
    phi: float


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerConfig:
    """`[controller]`. Feedback kinds ("pd", "pd_gravity", "computed_torque") take
    `kp`, `kd` (3,) (default 0.01 and 0.1, the paper's) and at most one of
    `target_joints`, `target_pose` or `trajectory`; with none, the consumer
    holds the initial configuration. `target_joints` are absolute joint angles
    [rad] for the full model, but deviations q from the linearization
    configuration for the paper model (the paper's step is 0.005 rad).
    "open_loop" plays `torque_file`, an existing CSV with columns
    t,tau1,tau2,tau3 (a path relative to the config file's folder, stored
    absolute). `torque_limit` (3,) saturates, `noise_std` (3,) and `noise_seed`
    add noise. Fields that do not apply to `kind` are None."""

    kind: str
    kp: np.ndarray | None
    kd: np.ndarray | None
    target_joints: np.ndarray | None
    target_pose: np.ndarray | None
    trajectory: TrajectoryConfig | None
    space: str | None
    torque_file: Path | None
    torque_limit: np.ndarray | None
    noise_std: np.ndarray | None
    noise_seed: int


@dataclasses.dataclass(frozen=True, eq=False)
class SimulationConfig:
    """`[simulation]`: `duration` [s], step `dt` [s], `integrator` (a name of
    `rrr3jax.integrators`), and `save_every` steps a saved sample."""

    duration: float
    dt: float
    integrator: str
    save_every: int

    @property
    def num_steps(self) -> int:
        """Integrator steps in `duration`."""
        return round(self.duration / self.dt)


@dataclasses.dataclass(frozen=True, eq=False)
class Config:
    """A validated configuration: `params`, `initial_pose` (3,) (x, y, phi),
    `initial_velocity` (3,), `model`, `controller`, `simulation`, and `source`
    (the file path, or "<dict>")."""

    params: RobotParams
    initial_pose: np.ndarray
    initial_velocity: np.ndarray
    model: ModelConfig
    controller: ControllerConfig
    simulation: SimulationConfig
    source: str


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

    try:
        return np.asarray(value) if ok(value) else None
    except ValueError:  # ragged lists
        return None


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
        raise ConfigError(f"{key}: expected {desc}, got {value!r}; replace nan/inf by numbers")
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


@functools.cache
def _ik_status_function():
    import jax

    from rrr3jax.kinematics import inverse_kinematics

    # One compiled program instead of dozens of op-by-op dispatches at every load.
    return jax.jit(jax.vmap(lambda g, p: inverse_kinematics(g, p).status, in_axes=(None, 0)))


def _batched_ik_status(geometry, poses):
    """IK status (n, 3) of poses (n, 3), 0 where every chain reaches."""
    return _ik_status_function()(geometry, poses)


def _check_assembly(params: RobotParams, checks: list[tuple[str, np.ndarray]]) -> None:
    base, platform = np.asarray(params.geometry.base), np.asarray(params.geometry.platform)
    reach = np.asarray(params.geometry.proximal_length + params.geometry.distal_length)
    gap = np.abs(np.asarray(params.geometry.proximal_length - params.geometry.distal_length))
    poses = np.stack([pose for _, pose in checks])
    c, s = np.cos(poses[:, 2:]), np.sin(poses[:, 2:])
    rotated = np.stack(
        [c * platform[:, 0] - s * platform[:, 1], s * platform[:, 0] + c * platform[:, 1]], axis=-1
    )
    distance = np.linalg.norm(poses[:, None, :2] + rotated - base, axis=-1)  # (n, 3) |C - A|
    status = np.asarray(_batched_ik_status(params.geometry, poses))
    for (key, pose), row, d in zip(checks, status, distance, strict=True):
        if np.any(row != 0):
            i = int(np.flatnonzero(row)[0])
            why = f"inverse kinematics status {int(row[i])}"
            if d[i] > reach[i]:
                why = f"|C - A| = {d[i]:.3g} m > l1 + l2 = {reach[i]:.3g} m"
            elif d[i] < gap[i]:
                why = f"|C - A| = {d[i]:.3g} m < |l1 - l2| = {gap[i]:.3g} m"
            at = ", ".join(f"{v:.4g}" for v in pose)
            raise ConfigError(
                f"{key}: the robot cannot be assembled at (x, y, phi) = ({at}): "
                f"chain {i + 1} is out of reach ({why}); choose a pose inside the "
                "workspace"
            )


def _check_steps(sim: dict) -> None:
    exact = sim["duration"] / sim["dt"]
    steps = max(round(exact), 1)
    if abs(exact - steps) > 1e-9 * steps:
        raise ConfigError(
            f"simulation.dt: duration / dt = {exact:.6g} is not a whole number of "
            f"steps; use dt = {sim['duration'] / steps:.12g} ({steps} steps) or "
            f"duration = {steps * sim['dt']:.12g}"
        )
    if steps % sim["save_every"]:
        divisor = next(k for k in range(sim["save_every"], 0, -1) if steps % k == 0)
        longer = -(-steps // sim["save_every"]) * sim["save_every"]
        raise ConfigError(
            f"simulation.save_every: {steps} steps is not a multiple of "
            f"save_every = {sim['save_every']}; use save_every = {divisor} or "
            f"duration = {longer * sim['dt']:.12g} ({longer} steps)"
        )


def config_from_dict(data: dict, source: str = "<dict>", base_dir=None, dtype=None) -> Config:
    """Validates a parsed TOML document and builds a `Config`.

    Args:
      data: the document, as `tomllib.load` returns it.
      source: where it came from; prefixes error messages unless "<dict>".
      base_dir: folder that relative paths are resolved against (default: cwd).
      dtype: dtype of the `params` arrays (default: JAX's default float).

    Raises:
      ConfigError: on any unknown, missing or invalid key.
    """
    try:
        top = _Key("table", fields=_TOP)
        v = _parse_value(data, top, "", Path(base_dir or "."))
        geometry, inertia = v["geometry"], v["inertia"]
        params = make_params(
            **{k: geometry[k] for k in ("base", "platform", "working_modes")},
            proximal_length=geometry["proximal"],
            distal_length=geometry["distal"],
            gravity=v["environment"]["gravity"],
            dtype=dtype,
            **inertia,
        )
        model, controller = v["model"], v["controller"]
        if model["kind"] == "paper" and model["linearization_pose"] is None:
            model["linearization_pose"] = v["initial"]["pose"]
        targets = ("target_joints", "target_pose", "trajectory")
        if len(given := [k for k in targets if controller[k] is not None]) > 1:
            raise ConfigError(
                f"controller.{given[1]}: give only one of controller.target_joints,"
                f" target_pose or trajectory, got {' and '.join(given)}; remove one"
            )
        poses = {
            "initial.pose": v["initial"]["pose"],
            "model.linearization_pose": model["linearization_pose"],
            "controller.target_pose": controller["target_pose"],
        }
        checks = [(key, pose) for key, pose in poses.items() if pose is not None]
        if (circle := controller["trajectory"]) is not None:  # the assembly is checked at 16 points
            angle = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)[:, None]
            points = circle["center"] + circle["radius"] * np.hstack([np.cos(angle), np.sin(angle)])
            checks += [("controller.trajectory", np.array([*p, circle["phi"]])) for p in points]
            controller["trajectory"] = TrajectoryConfig(**circle)
        _check_assembly(params, checks)
        _check_steps(v["simulation"])
    except ConfigError as error:
        raise error if source == "<dict>" else ConfigError(f"{source}: {error}") from None
    return Config(
        params=params,
        initial_pose=v["initial"]["pose"],
        initial_velocity=v["initial"]["velocity"],
        model=ModelConfig(**model),
        controller=ControllerConfig(**controller),
        simulation=SimulationConfig(**v["simulation"]),
        source=source,
    )


def load_config(path, dtype=None) -> Config:
    """Reads a TOML config file (see the module docstring); `dtype` as in
    `config_from_dict`. Raises `ConfigError` naming the file."""
    path = Path(path)
    try:
        with path.open("rb") as file:
            data = tomllib.load(file)
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the config file ({error.strerror})") from None
    except tomllib.TOMLDecodeError as error:
        message = " ".join(str(error).split())
        raise ConfigError(f"{path}: invalid TOML: {message}") from None
    return config_from_dict(data, source=str(path), base_dir=path.parent, dtype=dtype)


def config_to_dict(config: Config) -> dict:
    """The TOML document of `config` (plain lists and numbers): loading it gives
    back the same `Config`. Link inertias and defaults are written out."""

    def plain(value):
        if isinstance(value, dict):
            return {k: plain(x) for k, x in value.items() if x is not None}
        return str(value) if isinstance(value, Path) else np.asarray(value).tolist()

    geometry, params = config.params.geometry, config.params
    return plain(
        {
            "geometry": {
                "base": geometry.base,
                "platform": geometry.platform,
                "proximal": geometry.proximal_length,
                "distal": geometry.distal_length,
                "working_modes": np.asarray(geometry.working_modes).astype(int),
            },
            "inertia": params.inertia._asdict(),
            "environment": {"gravity": params.gravity},
            "initial": {"pose": config.initial_pose, "velocity": config.initial_velocity},
            **{
                name: dataclasses.asdict(getattr(config, name))
                for name in ("model", "controller", "simulation")
            },
        }
    )
