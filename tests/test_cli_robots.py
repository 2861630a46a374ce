"""`rrr3jax robots` and packaged robot names as CONFIG (`rrr3jax.cli.robots`, in process).

The robots command computes nothing, so these tests are quick; the one that runs a
command on a packaged name runs `kinematics` (one inverse kinematics).
"""

from __future__ import annotations

import numpy as np
import pytest

from rrr3jax import cli, robots
from rrr3jax.robots.config import config_to_dict, load_config


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    code = cli.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_error(code, out, err, command, *words):
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"rrr3jax {command}: error: ")
    for word in words:
        assert word in lines[0], lines[0]
    assert "Traceback" not in err


def test_lists_the_packaged_robots(capsys):
    code, out, err = run_cli(capsys, "robots")
    assert code == 0 and err == ""
    listed = dict(line.split("\t", 1) for line in out.splitlines())
    assert "canonical-1" in listed and set(listed) == set(robots.names())
    assert listed["canonical-1"].strip()  # the description from the TOML's first comment


def test_prints_the_packaged_toml_unchanged(capsys):
    code, out, err = run_cli(capsys, "robots", "canonical-1")
    assert code == 0 and err == ""
    assert out == robots.text("canonical-1")


def test_writes_a_file_that_loads_back_the_same(tmp_path, capsys):
    path = tmp_path / "my.toml"
    code, out, err = run_cli(capsys, "robots", "canonical-1", "--out", path)
    assert code == 0 and err == ""
    assert f"wrote {path}" in out
    assert path.read_text() == robots.text("canonical-1")
    written, packaged = load_config(path), robots.load("canonical-1")
    for field in ("base", "platform", "proximal_length", "distal_length", "working_modes"):
        np.testing.assert_array_equal(
            getattr(written.params.geometry, field), getattr(packaged.params.geometry, field)
        )
    np.testing.assert_array_equal(written.initial_pose, packaged.initial_pose)
    assert config_to_dict(written) == config_to_dict(packaged)  # every section, every value


def test_refuses_an_existing_file_without_force(tmp_path, capsys):
    path = tmp_path / "my.toml"
    path.write_text("keep")
    code, out, err = run_cli(capsys, "robots", "canonical-1", "--out", path)
    assert_one_line_error(code, out, err, "robots", str(path), "pass --force")
    assert path.read_text() == "keep"
    code, out, err = run_cli(capsys, "robots", "canonical-1", "--out", path, "--force")
    assert code == 0 and err == "" and path.read_text() == robots.text("canonical-1")


@pytest.mark.parametrize(
    "argv, words",
    [
        (["robots", "canonical-9"], ["'canonical-9' is not a packaged robot", "canonical-1"]),
        (["robots", "--out", "x.toml"], ["--out needs a robot NAME"]),
    ],
)
def test_bad_robot_arguments_are_one_line_exit_2(tmp_path, capsys, argv, words):
    code, out, err = run_cli(capsys, *argv)
    assert_one_line_error(code, out, err, "robots", *words)
    assert not (tmp_path / "x.toml").exists()


def test_a_command_takes_a_packaged_name_for_config(capsys):
    code, out, err = run_cli(capsys, "kinematics", "canonical-1")
    assert code == 0 and err == ""
    assert f"config: {robots.path('canonical-1')}" in out
    assert "actuated angles theta [rad]" in out


def test_an_unknown_name_for_config_names_the_packaged_robots(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file of that name here
    code, out, err = run_cli(capsys, "kinematics", "canonical-9")
    assert_one_line_error(
        code, out, err, "kinematics", "canonical-9", "no packaged robot", "canonical-1"
    )
