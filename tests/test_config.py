"""Tests of `rrr3jax.robots.config`: canonical-1 loads as written, round trips, and bad input
raises a one-line `ConfigError` naming the key."""

import copy
import math
import re
import sys
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import canonical_path

from rrr3jax.robots.config import ConfigError, config_from_dict, config_to_dict, load_config

CANONICAL = canonical_path()
DATA = Path(__file__).resolve().parent / "data"
DELETE = object()


def canonical_dict() -> dict:
    with CANONICAL.open("rb") as file:
        return tomllib.load(file)


def mutated(updates: dict) -> dict:
    """canonical-1 with `{"section.key": value}` set (or removed with DELETE)."""
    data = canonical_dict()
    for dotted, value in updates.items():
        *parents, name = dotted.split(".")
        table = data
        for parent in parents:
            table = table.setdefault(parent, {})
        if value is DELETE:
            del table[name]
        else:
            table[name] = value
    return data


def reachable_chains(geometry: dict, pose) -> np.ndarray:
    """Independent closed form: chain i assembles iff |l1 - l2| <= |C_i - A_i| <= l1 + l2."""
    x, y, phi = pose
    rotation = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    joints = np.array([x, y]) + np.asarray(geometry["platform"]) @ rotation.T
    distance = np.linalg.norm(joints - np.asarray(geometry["base"]), axis=1)
    l1, l2 = np.asarray(geometry["proximal"]), np.asarray(geometry["distal"])
    return (distance <= l1 + l2) & (distance >= np.abs(l1 - l2))


def test_canonical_loads_with_the_values_of_the_file():
    data = canonical_dict()
    config = load_config(CANONICAL)
    geometry, inertia = config.params.geometry, config.params.inertia
    assert geometry.base.dtype == jnp.float64  # conftest enables x64
    np.testing.assert_array_equal(geometry.base, data["geometry"]["base"])
    np.testing.assert_array_equal(geometry.platform, data["geometry"]["platform"])
    np.testing.assert_array_equal(geometry.proximal_length, data["geometry"]["proximal"])
    np.testing.assert_array_equal(geometry.distal_length, data["geometry"]["distal"])
    np.testing.assert_array_equal(geometry.working_modes, data["geometry"]["working_modes"])
    for name, value in data["inertia"].items():
        np.testing.assert_array_equal(getattr(inertia, name), value)
    # Absent optional keys: uniform rods, COM at mid-length (exact to 1e-15).
    np.testing.assert_allclose(inertia.proximal_inertia, 0.2 * 0.4**2 / 12, rtol=1e-15)
    np.testing.assert_array_equal(inertia.distal_com, 0.5)
    np.testing.assert_array_equal(config.params.gravity, data["environment"]["gravity"])
    np.testing.assert_array_equal(config.initial_pose, data["initial"]["pose"])
    np.testing.assert_array_equal(config.initial_velocity, data["initial"]["velocity"])
    assert (config.model.kind, config.model.formulation, config.model.reading) == (
        "full",
        "constrained",
        None,
    )
    assert config.controller.kind == "none" and config.controller.kp is None
    assert (config.simulation.duration, config.simulation.dt) == (1.0, 0.001)
    assert config.simulation.integrator == "rk4" and config.simulation.num_steps == 1000
    assert config.source == str(CANONICAL)
    assert reachable_chains(data["geometry"], data["initial"]["pose"]).all()


def test_dtype_is_passed_through():
    config = load_config(CANONICAL, dtype=jnp.float32)
    assert config.params.geometry.base.dtype == jnp.float32
    assert config.params.inertia.platform_mass.dtype == jnp.float32


def test_optional_sections_take_defaults():
    data = canonical_dict()
    for name in ("model", "controller", "simulation"):
        del data[name]
    del data["initial"]["velocity"]
    config = config_from_dict(data)
    assert config.model.kind == "full" and config.controller.kind == "none"
    assert config.simulation.integrator == "rk4" and config.simulation.save_every == 1
    np.testing.assert_array_equal(config.initial_velocity, np.zeros(3))


FEEDBACK = {"controller.kind": "pd", "controller.kp": 0.5, "controller.target_joints": [0.1] * 3}
CIRCLE = {"kind": "circle", "center": [0.75, 0.4330127], "radius": 0.05, "period": 1.0, "phi": 0.0}
RICH = {
    "paper pd": {"model.kind": "paper", "model.reading": "eq32_34", **FEEDBACK},
    "task computed torque": {
        "model.formulation": "task",
        "controller.kind": "computed_torque",
        "controller.space": "task",
        "controller.trajectory": CIRCLE,
        "controller.torque_limit": [1.0, 2.0, 3.0],
        "controller.noise_std": 0.01,
        "controller.noise_seed": 7,
        "simulation.save_every": 10,
        "simulation.integrator": "semi_implicit_euler",
    },
    "open loop": {"controller.kind": "open_loop", "controller.torque_file": "torques_zero.csv"},
    "link extensions": {
        "inertia.proximal_com": [0.4, 0.5, 0.6],
        "inertia.distal_inertia": [0.01, 0.02, 0.03],
        "geometry.working_modes": [1, -1, 1],
    },
}


@pytest.mark.parametrize("updates", [{}, *RICH.values()], ids=["canonical", *RICH])
def test_round_trip_through_config_to_dict(updates):
    data = mutated(updates)
    written = config_to_dict(config_from_dict(data, base_dir=DATA))
    for section, table in data.items():  # every key of the input comes back unchanged
        for key, value in table.items():
            if key == "torque_file":
                assert written[section][key] == str((DATA / value).resolve())
            elif isinstance(value, float) and key.startswith(("kp", "noise")):
                np.testing.assert_array_equal(written[section][key], [value] * 3)
            else:
                assert written[section][key] == value, (section, key)
    assert config_to_dict(config_from_dict(copy.deepcopy(written))) == written


def test_paper_model_and_feedback_defaults():
    config = config_from_dict(mutated({"model.kind": "paper", "controller.kind": "pd_gravity"}))
    assert config.model.formulation is None and config.model.reading == "eq31"
    np.testing.assert_array_equal(config.model.linearization_pose, config.initial_pose)
    np.testing.assert_array_equal(config.controller.kp, [0.01] * 3)
    np.testing.assert_array_equal(config.controller.kd, [0.1] * 3)
    assert config.controller.space is None and config.controller.target_joints is None


def test_torque_file_is_resolved_against_the_config_folder(tmp_path):
    (tmp_path / "torques.csv").write_text("t,tau1,tau2,tau3\n0,0,0,0\n")
    text = CANONICAL.read_text().replace(
        'kind = "none"', 'kind = "open_loop"\ntorque_file = "torques.csv"'
    )
    (tmp_path / "open.toml").write_text(text)
    config = load_config(tmp_path / "open.toml")
    assert config.controller.torque_file == (tmp_path / "torques.csv").resolve()


def test_file_errors_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match="missing.toml: cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry]\nbase = [[0.0, 0.0]\n")
    with pytest.raises(ConfigError, match="bad.toml: invalid TOML: ") as error:
        load_config(bad)
    assert "\n" not in str(error.value)
    bad.write_text(
        CANONICAL.read_text().replace("proximal = [0.4, 0.4, 0.4]", "proximal = [0.4, -0.4, 0.4]")
    )
    with pytest.raises(ConfigError) as error:
        load_config(bad)
    assert str(error.value) == (
        f"{bad}: geometry.proximal: expected 3 positive finite lengths [m], got [0.4, -0.4, 0.4];"
        " make every value > 0"
    )


NAN, INF = float("nan"), float("inf")
BAD = {
    "missing key": ({"geometry.proximal": DELETE}, "geometry.proximal", "add proximal ="),
    "missing section": ({"inertia": DELETE}, "inertia", "add a [inertia] table"),
    "unknown key": ({"geometry.proximall": [0.4] * 3}, "geometry.proximall", "'proximal'"),
    "unknown section": ({"geometri.base": 1}, "geometri", "did you mean 'geometry'"),
    "section not a table": ({"environment": 3}, "environment", "expected a table"),
    "wrong shape": ({"geometry.base": [[0.0, 0.0], [1.5, 0.0]]}, "geometry.base", "3 lists of 2"),
    "ragged": ({"geometry.platform": [[0.0, 0.0], [1.5], [0, 1]]}, "geometry.platform", "got"),
    "scalar for vector": ({"inertia.rotor": 0.1}, "inertia.rotor", "a list of 3 numbers"),
    "string": ({"inertia.platform_mass": "heavy"}, "inertia.platform_mass", "'heavy'"),
    "boolean": ({"inertia.platform_mass": True}, "inertia.platform_mass", "True"),
    "zero length": ({"geometry.distal": [0.4, 0.0, 0.4]}, "geometry.distal", "> 0"),
    "negative length": ({"geometry.proximal": [0.4, -0.4, 0.4]}, "geometry.proximal", "> 0"),
    "negative mass": ({"inertia.distal_mass": [0.2, -1, 0.2]}, "inertia.distal_mass", ">= 0"),
    "nan": ({"inertia.rotor": [NAN, 0.1, 0.1]}, "inertia.rotor", "nan"),
    "inf": ({"environment.gravity": [0.0, -INF]}, "environment.gravity", "finite"),
    "working mode 2": ({"geometry.working_modes": [1, 2, 1]}, "geometry.working_modes", "-1"),
    "working mode float": ({"geometry.working_modes": [1, 1.0, 1]}, "geometry.working_modes", ""),
    "velocity shape": ({"initial.velocity": [0.0, 0.0]}, "initial.velocity", "3"),
    "unreachable pose": ({"initial.pose": [3.0, 0.4, 0.0]}, "initial.pose", "chain 1 is out"),
    "unknown model": ({"model.kind": "ful"}, "model.kind", "did you mean 'full'"),
    "formulation of paper": (
        {"model.kind": "paper", "model.formulation": "task"},
        "model.formulation",
        "only used when model.kind is one of full",
    ),
    "unknown controller": ({"controller.kind": "pid"}, "controller.kind", "did you mean 'pd'"),
    "gain without feedback": ({"controller.kp": 1.0}, "controller.kp", "remove it"),
    "negative gain": ({**FEEDBACK, "controller.kd": [0.1, -0.1, 0.1]}, "controller.kd", ">= 0"),
    "both targets": (
        {**FEEDBACK, "controller.target_pose": [0.75, 0.45, 0.0]},
        "controller.target_pose",
        "only one of",
    ),
    "target and trajectory": (
        {**FEEDBACK, "controller.trajectory": CIRCLE},
        "controller.trajectory",
        "only one of",
    ),
    "unreachable target": (
        {"controller.kind": "pd", "controller.target_pose": [0.75, 2.0, 0.0]},
        "controller.target_pose",
        "cannot be assembled",
    ),
    "trajectory outside": (
        {"controller.kind": "pd", "controller.trajectory": {**CIRCLE, "radius": 1.0}},
        "controller.trajectory",
        "cannot be assembled",
    ),
    "trajectory radius": (
        {"controller.kind": "pd", "controller.trajectory": {**CIRCLE, "radius": 0.0}},
        "controller.trajectory.radius",
        "> 0",
    ),
    "trajectory key": (
        {"controller.kind": "pd", "controller.trajectory": {**CIRCLE, "omega": 1.0}},
        "controller.trajectory.omega",
        "period",
    ),
    "missing torque_file": (
        {"controller.kind": "open_loop"},
        "controller.torque_file",
        "needed when controller.kind is 'open_loop'",
    ),
    "absent torque_file": (
        {"controller.kind": "open_loop", "controller.torque_file": "nope.csv"},
        "controller.torque_file",
        "no file at 'nope.csv'",
    ),
    "noise seed float": ({"controller.noise_seed": 1.5}, "controller.noise_seed", "integer"),
    "unknown integrator": ({"simulation.integrator": "rk5"}, "simulation.integrator", "rk4"),
    "zero dt": ({"simulation.dt": 0.0}, "simulation.dt", "> 0"),
    "negative dt": ({"simulation.dt": -0.001}, "simulation.dt", "> 0"),
    "zero duration": ({"simulation.duration": 0.0}, "simulation.duration", "> 0"),
    "negative duration": ({"simulation.duration": -1.0}, "simulation.duration", "> 0"),
    "fractional steps": ({"simulation.dt": 0.0015}, "simulation.dt", "use dt = 0.00149925037481"),
    "save_every mismatch": (
        {"simulation.save_every": 3},
        "simulation.save_every",
        "use save_every = 2 or duration = 1.002",
    ),
    "save_every zero": ({"simulation.save_every": 0}, "simulation.save_every", ">= 1"),
}


@pytest.mark.parametrize(("updates", "key", "fix"), BAD.values(), ids=BAD.keys())
def test_bad_input_names_the_key(updates, key, fix):
    with pytest.raises(ConfigError) as error:
        config_from_dict(mutated(updates), base_dir=DATA)
    message = str(error.value)
    assert message.startswith(f"{key}: ") and fix in message and "\n" not in message


@pytest.mark.parametrize(
    ("simulation", "key"),
    [
        ({"dt": 0.0015}, "dt"),
        ({"dt": 0.0003}, "dt"),
        ({"duration": 0.7, "save_every": 3}, "save_every"),
    ],
)
def test_suggested_step_values_work(simulation, key):
    updates = {f"simulation.{k}": v for k, v in simulation.items()}
    with pytest.raises(ConfigError, match=f"simulation.{key}: ") as error:
        config_from_dict(mutated(updates))
    suggestions = re.findall(
        r"(dt|duration|save_every) = ([0-9.e-]+)", str(error.value).split("; use")[1]
    )
    assert len(suggestions) == 2
    for name, value in suggestions:
        fixed = config_from_dict(
            mutated({**updates, f"simulation.{name}": float(value) if "." in value else int(value)})
        )
        assert fixed.simulation.num_steps % fixed.simulation.save_every == 0


@pytest.mark.parametrize("kinematics", ["rrr3jax.kinematics", "fallback"])
def test_unreachable_pose_agrees_with_closed_form(kinematics, monkeypatch):
    if kinematics == "fallback":  # as if rrr3jax.kinematics did not exist yet
        monkeypatch.setitem(sys.modules, "rrr3jax.kinematics", None)
    data = canonical_dict()
    too_close = {**data["geometry"], "distal": [0.2] * 3}  # C_1 = A_1 at this pose
    pose = [0.3, 0.17320508, 0.0]
    assert not reachable_chains(too_close, pose)[0]
    with pytest.raises(
        ConfigError, match=r"chain 1 is out of reach \(\|C - A\| = .* < \|l1 - l2\|"
    ):
        config_from_dict(mutated({"geometry.distal": [0.2] * 3, "initial.pose": pose}))
    pose = [0.75, 1.3, 0.0]
    first = int(np.flatnonzero(~reachable_chains(data["geometry"], pose))[0])
    with pytest.raises(
        ConfigError, match=f"chain {first + 1} is out of reach .* > l1 \\+ l2 = 0.8 m"
    ):
        config_from_dict(mutated({"initial.pose": pose}))


def test_integrator_names_fall_back_without_the_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "rrr3jax.integrators", None)
    assert (
        config_from_dict(mutated({"simulation.integrator": "heun"})).simulation.integrator == "heun"
    )


def test_config_error_is_a_value_error():
    assert issubclass(ConfigError, ValueError)
