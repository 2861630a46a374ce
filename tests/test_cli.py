"""The command line, called in process (`rrr3jax.cli.main`): outputs and bad input.

Bad input of every kind exits 2 with exactly one line on stderr, no traceback, and
nothing written. Configs are the canonical TOML text with lines edited. The
simulations are the constrained model under PD for 0.05 s, the structure of the
energy test of `test_simulate.py`, so the two share one compilation.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import stat
import subprocess
from pathlib import Path

import numpy as np
import pytest
import reference_model
from helpers import PNG, canonical_path

from rrr3jax import cli
from rrr3jax.io.files import atomic_write
from rrr3jax.io.results import load_npz
from rrr3jax.robots.config import load_config
from rrr3jax.simulation import Simulation, simulate

CANONICAL = canonical_path().read_text()
CONTROLLER = 'kind = "none"                     # zero torque: the robot falls under gravity'
MODEL = (
    'kind = "full"                     # "full" (closed-chain rigid bodies) or "paper" '
    "(the paper's model)"
)
DURATION = "duration = 1.0                    # [s]"
PD_RUN = {CONTROLLER: 'kind = "pd"\nkp = 2.0\nkd = 0.2', DURATION: "duration = 0.05"}


def edited(replacements: dict[str, str], text: str = CANONICAL) -> str:
    """`text` with each line `old` replaced by `new` (every `old` must be there)."""
    for old, new in replacements.items():
        assert text.count(old) == 1, f"{old!r} is not a line of the canonical config"
        text = text.replace(old, new)
    return text


def write_config(folder: Path, replacements: dict[str, str], name="robot.toml") -> Path:
    path = folder / name
    path.write_text(edited(replacements))
    return path


def files_under(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def numbers(line: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+\.\d*(?:e-?\d+)?", line.split(":", 1)[1])])


# --- kinematics ----------------------------------------------------------------------------


def test_kinematics_prints_the_documented_fields_and_writes_pngs(tmp_path, capsys):
    """Pose, joint and passive angles, joints, Jacobians and margins; the angles and `Jq`
    equal the reference model's at home (1e-6, the printed precision)."""
    draw, workspace = tmp_path / "robot.png", tmp_path / "map.png"
    code, out, err = run_cli(
        capsys, "kinematics", canonical_path(), "--draw", draw, "--map", workspace, "--grid", 11
    )
    assert code == 0 and err == ""
    lines = {line.split(":", 1)[0]: line for line in out.splitlines() if ":" in line}
    for field in (
        "config",
        "pose (x, y, phi) [m, m, rad]",
        "working modes",
        "actuated angles theta [rad]",
        "distal link angles psi [rad]",
        "passive angles at B (psi - theta) [rad]",
        "passive angles at C (phi - psi) [rad]",
        "B [m]",
        "C [m]",
        "Jx (planar, columns x, y, phi)",
        "Jx (paper, columns theta_x, theta_y, theta_z, x, y, z)",
        "Jq (diagonal) [m]",
        "det_jx",
        "det_jq",
        "type_i_margin",
        "type_ii_margin",
        "dexterity",
    ):
        assert field in lines, field
    robot = reference_model.ReferenceRobot.from_toml(canonical_path())
    pose, _ = reference_model.read_initial_state(canonical_path())
    q = reference_model.assemble(robot, pose)
    jq, jx = reference_model.reciprocal_jacobians(robot, q)
    np.testing.assert_allclose(numbers(lines["actuated angles theta [rad]"]), q[:3], atol=1e-6)
    np.testing.assert_allclose(
        numbers(lines["passive angles at B (psi - theta) [rad]"]), q[3:6], atol=1e-6
    )
    np.testing.assert_allclose(numbers(lines["Jq (diagonal) [m]"]), jq, atol=1e-6)
    np.testing.assert_allclose(numbers(lines["det_jx"]), np.linalg.det(jx), rtol=1e-5)
    for png in (draw, workspace):
        assert png.read_bytes().startswith(PNG)
        assert f"wrote {png}" in out


def test_kinematics_refuses_to_overwrite_a_png(tmp_path, capsys):
    draw = tmp_path / "robot.png"
    draw.write_bytes(b"keep")
    code, out, err = run_cli(capsys, "kinematics", canonical_path(), "--draw", draw)
    assert code == 2 and out == ""
    assert err.strip() == f"rrr3jax kinematics: error: {draw} exists; pass --force to overwrite it"
    assert draw.read_bytes() == b"keep"


# --- simulate ------------------------------------------------------------------------------


@functools.cache
def _config_text() -> str:
    return edited(PD_RUN)


def test_simulate_writes_npz_csv_and_plots(tmp_path, capsys):
    """The npz holds the documented fields (t, theta, thetadot -> theta_rate, X -> pose,
    Xdot -> pose_rate, tau, energy, status) equal to the simulation of the same config in
    process (exactly), the CSV the same numbers, the plot folder the four figures."""
    config = tmp_path / "robot.toml"
    config.write_text(_config_text())
    out_npz, out_csv, plots = tmp_path / "r.npz", tmp_path / "r.csv", tmp_path / "plots"
    code, out, err = run_cli(
        capsys, "simulate", config, "--out", out_npz, "--csv", out_csv, "--plot", plots
    )
    assert code == 0, err
    assert err == ""
    assert "status: ok" in out and f"wrote {out_npz}" in out and "energy drift" in out
    arrays, meta = load_npz(out_npz)
    for name in ("t", "theta", "theta_rate", "pose", "pose_rate", "tau", "energy", "status"):
        assert name in arrays, name
    assert arrays["t"].shape == (51,) and arrays["theta"].shape == (51, 3)
    np.testing.assert_allclose(arrays["t"], np.arange(51) * 1e-3, rtol=1e-12)
    assert meta["status"] == 0 and meta["model"] == "full" and meta["dtype"] == "float64"
    assert meta["config"]["controller"]["kind"] == "pd"
    direct = simulate(Simulation.from_config(load_config(config)))
    for name in ("theta", "theta_rate", "pose", "pose_rate", "tau", "energy", "status"):
        np.testing.assert_array_equal(arrays[name], np.asarray(getattr(direct, name)), err_msg=name)
    header = out_csv.read_text().splitlines()[0].split(",")
    table = np.loadtxt(out_csv, delimiter=",", skiprows=1)
    columns = {
        "t": arrays["t"],
        "theta1": arrays["theta"][:, 0],
        "thetadot2": arrays["theta_rate"][:, 1],
        "x": arrays["pose"][:, 0],
        "phi": arrays["pose"][:, 2],
        "ydot": arrays["pose_rate"][:, 1],
        "tau3": arrays["tau"][:, 2],
        "energy": arrays["energy"],
        "status": arrays["status"],
    }
    for name, values in columns.items():
        np.testing.assert_array_equal(table[:, header.index(name)], values, err_msg=name)
    for name in ("q", "error", "tau_q", "tau_x"):
        assert (plots / f"{name}.png").read_bytes().startswith(PNG)
    # --force rewrites every output.
    stamp = out_npz.stat().st_mtime_ns
    code, _, err = run_cli(
        capsys, "simulate", config, "--out", out_npz, "--csv", out_csv, "--plot", plots, "--force"
    )
    assert code == 0 and err == ""
    assert out_npz.stat().st_mtime_ns >= stamp
    np.testing.assert_array_equal(load_npz(out_npz)[0]["theta"], arrays["theta"])


def _torque_file(text: str):
    return {"tau.csv": text}


OPEN_LOOP = {CONTROLLER: 'kind = "open_loop"\ntorque_file = "tau.csv"', DURATION: "duration = 0.05"}
BAD_CONFIGS = {
    "missing_key": (
        {"proximal = [0.4, 0.4, 0.4]      # l1_i = |A_i B_i| [m]": ""},
        {},
        "geometry.proximal: missing required key",
    ),
    "unknown_key": (
        {"proximal = [0.4, 0.4, 0.4]": "proximal = [0.4, 0.4, 0.4]\nproximall = 0.4"},
        {},
        "geometry.proximall: unknown key",
    ),
    "unknown_section": ({"[model]": "[modle]"}, {}, "modle: unknown section"),
    "bad_shape": (
        {"proximal = [0.4, 0.4, 0.4]": "proximal = [0.4, 0.4]"},
        {},
        "geometry.proximal: expected 3 positive finite lengths",
    ),
    "negative_length": (
        {"distal = [0.4, 0.4, 0.4]": "distal = [0.4, -0.4, 0.4]"},
        {},
        "geometry.distal: expected",
    ),
    "nan": (
        {"platform_mass = 0.3 ": "platform_mass = nan "},
        {},
        "inertia.platform_mass: expected",
    ),
    "unreachable_pose": (
        {"pose = [0.75, 0.4330127, 0.0]": "pose = [2.5, 2.0, 0.0]"},
        {},
        "initial.pose: the robot cannot be assembled",
    ),
    "working_mode_2": (
        {"working_modes = [1, 1, 1]": "working_modes = [1, 2, 1]"},
        {},
        "geometry.working_modes: expected",
    ),
    "unknown_controller": ({CONTROLLER: 'kind = "pid"'}, {}, "controller.kind: expected one of"),
    "unknown_integrator": (
        {'integrator = "rk4"': 'integrator = "rk5"'},
        {},
        "simulation.integrator: expected one of",
    ),
    "zero_dt": ({"dt = 0.001 ": "dt = 0.0 "}, {}, "simulation.dt: expected a positive"),
    "negative_dt": ({"dt = 0.001 ": "dt = -0.001 "}, {}, "simulation.dt: expected a positive"),
    "zero_duration": ({DURATION: "duration = 0.0"}, {}, "simulation.duration: expected a positive"),
    "negative_duration": (
        {DURATION: "duration = -1.0"},
        {},
        "simulation.duration: expected a positive",
    ),
    "invalid_toml": ({"[model]": "[model"}, {}, "invalid TOML"),
    "torque_file_absent": (OPEN_LOOP, {}, "controller.torque_file: no file at 'tau.csv'"),
    "torque_missing_columns": (
        OPEN_LOOP,
        _torque_file("t,tau1,tau2\n0,0,0\n1,0,0\n"),
        "missing column(s) tau3",
    ),
    "torque_times_not_increasing": (
        OPEN_LOOP,
        _torque_file("t,tau1,tau2,tau3\n0,0,0,0\n0.5,0,0,0\n0.5,0,0,0\n1,0,0,0\n"),
        "row 4, column t: times must increase strictly",
    ),
    "torque_nan": (
        OPEN_LOOP,
        _torque_file("t,tau1,tau2,tau3\n0,0,0,0\n1,nan,0,0\n"),
        "row 3, column tau1: 'nan' is not a finite number",
    ),
    "torque_too_short": (
        OPEN_LOOP,
        _torque_file("t,tau1,tau2,tau3\n0,0,0,0\n0.01,0,0,0\n"),
        "the series ends at t = 0.01 s, before the simulation's duration 0.05 s",
    ),
}


def assert_one_line_error(code, out, err, command, message):
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rrr3jax {command}: error: ")
    assert message in lines[0], lines[0]
    assert "Traceback" not in err


@pytest.mark.parametrize("case", list(BAD_CONFIGS))
def test_bad_config_is_one_line_exit_2_and_writes_nothing(tmp_path, capsys, case):
    replacements, extra_files, message = BAD_CONFIGS[case]
    config = write_config(tmp_path, replacements)
    for name, text in extra_files.items():
        (tmp_path / name).write_text(text)
    before = files_under(tmp_path)
    code, out, err = run_cli(
        capsys,
        "simulate",
        config,
        "--out",
        tmp_path / "r.npz",
        "--csv",
        tmp_path / "r.csv",
        "--plot",
        tmp_path / "plots",
    )
    assert_one_line_error(code, out, err, "simulate", message)
    named = tmp_path / next(iter(extra_files)) if extra_files else config
    assert f"error: {named}: " in err  # the message names the file at fault
    assert files_under(tmp_path) == before and not (tmp_path / "plots").exists()


@pytest.mark.parametrize("case", ["missing_key", "unreachable_pose", "working_mode_2"])
def test_bad_config_in_kinematics(tmp_path, capsys, case):
    replacements, _, message = BAD_CONFIGS[case]
    config = write_config(tmp_path, replacements)
    before = files_under(tmp_path)
    code, out, err = run_cli(capsys, "kinematics", config, "--draw", tmp_path / "robot.png")
    assert_one_line_error(code, out, err, "kinematics", message)
    assert files_under(tmp_path) == before


def test_missing_config_file(tmp_path, capsys):
    code, out, err = run_cli(
        capsys, "simulate", tmp_path / "nope.toml", "--out", tmp_path / "r.npz"
    )
    assert_one_line_error(code, out, err, "simulate", "cannot read the config file")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("output", ["npz", "csv", "plots"])
def test_existing_output_without_force(tmp_path, capsys, output):
    """An existing npz or csv, or a non-empty plot folder, is refused before anything runs."""
    config = tmp_path / "robot.toml"
    config.write_text(_config_text())
    paths = {"npz": tmp_path / "r.npz", "csv": tmp_path / "r.csv", "plots": tmp_path / "plots"}
    if output == "plots":
        paths["plots"].mkdir()
        (paths["plots"] / "q.png").write_bytes(b"keep")
    else:
        paths[output].write_bytes(b"keep")
    before = files_under(tmp_path)
    code, out, err = run_cli(
        capsys,
        "simulate",
        config,
        "--out",
        paths["npz"],
        "--csv",
        paths["csv"],
        "--plot",
        paths["plots"],
    )
    assert_one_line_error(code, out, err, "simulate", "pass --force")
    assert files_under(tmp_path) == before


@pytest.mark.parametrize("output", ["npz", "csv", "plots"])
def test_missing_output_folder(tmp_path, capsys, output):
    config = tmp_path / "robot.toml"
    config.write_text(_config_text())
    missing = tmp_path / "missing"
    paths = {"npz": tmp_path / "r.npz", "csv": tmp_path / "r.csv", "plots": tmp_path / "plots"}
    paths[output] = missing / paths[output].name
    before = files_under(tmp_path)
    code, out, err = run_cli(
        capsys,
        "simulate",
        config,
        "--out",
        paths["npz"],
        "--csv",
        paths["csv"],
        "--plot",
        paths["plots"],
    )
    assert_one_line_error(code, out, err, "simulate", f"the folder {missing} does not exist")
    assert files_under(tmp_path) == before and not missing.exists()


@pytest.mark.parametrize("kind", ["pipe", "folder", "link"])
def test_an_output_that_is_not_a_regular_file_is_refused_even_with_force(tmp_path, capsys, kind):
    """A device, pipe, folder or link at `--out` is never replaced (`/dev/null` run as root
    became a regular file): one line, exit 2, the path as it was."""
    config = tmp_path / "robot.toml"
    config.write_text(_config_text())
    out = tmp_path / "r.npz"
    if kind == "pipe":
        os.mkfifo(out)
    elif kind == "folder":
        out.mkdir()
    else:
        (tmp_path / "target.npz").write_bytes(b"keep")
        out.symlink_to(tmp_path / "target.npz")
    before = files_under(tmp_path)
    code, out_text, err = run_cli(capsys, "simulate", config, "--out", out, "--force")
    what = {"pipe": "not a regular file", "folder": "a folder", "link": "a symbolic link"}[kind]
    assert_one_line_error(code, out_text, err, "simulate", f"exists and is {what}")
    assert files_under(tmp_path) == before
    assert stat.S_ISFIFO(os.lstat(out).st_mode) == (kind == "pipe")
    assert out.is_symlink() == (kind == "link") and out.is_dir() == (kind == "folder")
    with pytest.raises(ValueError, match=f"exists and is {what}"):
        atomic_write(out, lambda tmp: Path(tmp).write_bytes(b"new"))
    assert files_under(tmp_path) == before


def test_the_same_path_for_npz_and_csv_is_refused(tmp_path, capsys):
    config = tmp_path / "robot.toml"
    config.write_text(_config_text())
    out = tmp_path / "r.npz"
    code, out_text, err = run_cli(capsys, "simulate", config, "--out", out, "--csv", out)
    assert_one_line_error(code, out_text, err, "simulate", "is the --out file too")
    assert list(tmp_path.iterdir()) == [config]


def test_console_script_help():
    """The installed `rrr3jax` script (a subprocess) lists the commands."""
    script = shutil.which("rrr3jax") or pytest.skip("the rrr3jax console script is not installed")
    result = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for command in ("kinematics", "simulate"):
        assert command in result.stdout


def test_compile_cache_folder_follows_the_environment(tmp_path):
    assert cli.compile_cache_folder({"RRR3JAX_COMPILE_CACHE": str(tmp_path)}) == tmp_path
    for off in ("off", "OFF", "", "0", "none"):
        assert cli.compile_cache_folder({"RRR3JAX_COMPILE_CACHE": off}) is None
    assert cli.compile_cache_folder({}) == Path.home() / ".cache/rrr3jax/jax"


def test_host_devices_follow_the_cores_unless_xla_flags_set_them():
    add = cli.xla_flags_with_host_devices
    assert add("", 2) == "--xla_force_host_platform_device_count=2"
    assert add("--xla_dump_to=xla_dump", 4).endswith("--xla_force_host_platform_device_count=4")
    given = "--xla_force_host_platform_device_count=1"
    assert add(given, 8) == given and add("", 1) == ""
