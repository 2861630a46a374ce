"""Robot layer: configuration files: TOML in, a validated `Config` out.

The format is that of the packaged robots (`rrr3jax/robots/canonical-1.toml`;
`rrr3jax.robots.text("canonical-1")` gives a copy to edit). Sections
`[geometry]`, `[inertia]`, `[environment]` and `[initial]` are required;
`[model]`, `[controller]` and `[simulation]` take defaults when absent. Every
key is described once, in `rrr3jax.robots.config_schema`; a bad value raises
`ConfigError` before anything is traced, with a one-line message that names the
dotted key, the value and the fix.

Examples:
  >>> from rrr3jax import robots
  >>> from rrr3jax.robots.config import config_from_dict, config_to_dict
  >>> config = robots.load("canonical-1")
  >>> config.model.kind, config.controller.kind, config.simulation.num_steps
  ('full', 'none', 1000)
  >>> config_from_dict(config_to_dict(config)).initial_pose.tolist()
  [0.75, 0.4330127, 0.0]
"""

from __future__ import annotations

import dataclasses
import functools
import tomllib
from pathlib import Path

import numpy as np

from rrr3jax.robots.config_schema import FEEDBACK_KINDS as FEEDBACK_KINDS
from rrr3jax.robots.config_schema import ConfigError as ConfigError
from rrr3jax.robots.config_schema import parse_document
from rrr3jax.robots.params import RobotParams, make_params


@dataclasses.dataclass(frozen=True, eq=False)
class ModelConfig:
    """The `[model]` section; fields that do not apply to `kind` are None.

    Attributes:
      kind: "full" (closed-chain rigid bodies) or "paper" (the paper's model).
      formulation: "constrained" or "task" (full model only).
      reading: "eq31" or "eq32_34" (paper model only).
      linearization_pose: (3,) pose (x [m], y [m], phi [rad]) where the paper model
        takes its Jacobians (paper model only; defaults to `initial.pose`).
    """

    kind: str
    formulation: str | None
    reading: str | None
    linearization_pose: np.ndarray | None


@dataclasses.dataclass(frozen=True, eq=False)
class TrajectoryConfig:
    """`controller.trajectory`: a circle of the platform reference point.

    Attributes:
      kind: "circle".
      center: (2,) centre [m].
      radius: radius [m].
      period: time of one turn [s].
      phi: constant platform angle [rad].
    """

    kind: str
    center: np.ndarray
    radius: float
    period: float
    phi: float


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerConfig:
    """The `[controller]` section; fields that do not apply to `kind` are None.

    Feedback kinds take at most one of `target_joints`, `joint_step`, `target_pose`
    or `trajectory`; with none, the consumer holds the initial configuration. Every
    target means the same for every model: absolute joint angles and poses.

    Attributes:
      kind: "none", "pd", "pd_gravity", "computed_torque" or "open_loop".
      kp, kd: (3,) feedback gains (default 0.01 and 0.1, the paper's); units as in
        `rrr3jax.controllers.Gains`.
      target_joints: (3,) joint angles [rad].
      joint_step: (3,) a step of the joint angles from their initial values [rad]
        (the paper's experiment: 0.005 rad on every joint).
      target_pose: (3,) pose (x [m], y [m], phi [rad]).
      trajectory: a `TrajectoryConfig`.
      space: "joint" or "task" (computed torque only).
      torque_file: for "open_loop", an existing CSV with columns t,tau1,tau2,tau3,
        given relative to the config file's folder and stored absolute.
      torque_limit: (3,) saturation `|tau_i| <= limit_i` [N m].
      noise_std: (3,) measurement noise standard deviations (see
        `rrr3jax.simulate.Actuation`).
      noise_seed: seed of the noise.
    """

    kind: str
    kp: np.ndarray | None
    kd: np.ndarray | None
    target_joints: np.ndarray | None
    joint_step: np.ndarray | None
    target_pose: np.ndarray | None
    trajectory: TrajectoryConfig | None
    space: str | None
    torque_file: Path | None
    torque_limit: np.ndarray | None
    noise_std: np.ndarray | None
    noise_seed: int


@dataclasses.dataclass(frozen=True, eq=False)
class SimulationConfig:
    """The `[simulation]` section.

    Attributes:
      duration: simulated time [s], a whole number of steps.
      dt: integrator step [s].
      integrator: a name of `rrr3jax.integrators.NAMES`.
      save_every: integrator steps per saved sample, dividing the step count.
    """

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
    """A validated configuration (`load_config`, `config_from_dict`, `rrr3jax.robots.load`).

    Attributes:
      params: the robot, as `RobotParams`.
      initial_pose: (3,) pose (x [m], y [m], phi [rad]) at t = 0.
      initial_velocity: (3,) twist `(xdot [m/s], ydot [m/s], phidot [rad/s])` at t = 0.
      model: the `ModelConfig`.
      controller: the `ControllerConfig`.
      simulation: the `SimulationConfig`.
      source: the file path, or "<dict>".
    """

    params: RobotParams
    initial_pose: np.ndarray
    initial_velocity: np.ndarray
    model: ModelConfig
    controller: ControllerConfig
    simulation: SimulationConfig
    source: str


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
        v = parse_document(data, Path(base_dir or "."))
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
        targets = ("target_joints", "joint_step", "target_pose", "trajectory")
        if len(given := [k for k in targets if controller[k] is not None]) > 1:
            raise ConfigError(
                f"controller.{given[1]}: give only one of controller.target_joints,"
                f" joint_step, target_pose or trajectory, got {' and '.join(given)};"
                " remove one"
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
    """Reads and validates a TOML config file (see the module docstring).

    Args:
      path: the file (`rrr3jax.robots.path(name)` for a packaged robot).
      dtype: as in `config_from_dict`.

    Raises:
      ConfigError: naming the file, for a file that cannot be read, invalid TOML or
        any invalid key.
    """
    path = Path(path)
    return config_from_dict(
        read_document(path), source=str(path), base_dir=path.parent, dtype=dtype
    )


def read_document(path) -> dict:
    """The parsed TOML document of a config file, not yet validated.

    Raises:
      ConfigError: naming the file, for a file that cannot be read or invalid TOML.
    """
    path = Path(path)
    try:
        with path.open("rb") as file:
            return tomllib.load(file)
    except OSError as error:
        raise ConfigError(f"{path}: cannot read the config file ({error.strerror})") from None
    except tomllib.TOMLDecodeError as error:
        message = " ".join(str(error).split())
        raise ConfigError(f"{path}: invalid TOML: {message}") from None


def config_to_dict(config: Config) -> dict:
    """The TOML document of `config` (plain lists and numbers), for `config_from_dict`.

    Loading it gives back the same `Config`; link inertias and defaults are
    written out.
    """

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
