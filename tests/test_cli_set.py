"""`--set KEY=VALUE`: config keys overridden on the command line, validated as the file is."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from rrr3jax import cli, robots
from rrr3jax.cli.common import load
from rrr3jax.robots.config import ConfigError


def loaded(*overrides, config="canonical-1"):
    args = argparse.Namespace(config=config, config_overrides=list(overrides), float32=False)
    return load(args)


def test_overrides_numbers_arrays_and_bare_words():
    config = loaded(
        "simulation.duration=0.25",
        "controller.kind=pd_gravity",
        "controller.kp=[5.0, 6.0, 7.0]",
        'model.formulation="task"',
    )
    assert config.simulation.duration == 0.25 and config.simulation.num_steps == 250
    assert config.controller.kind == "pd_gravity" and config.model.formulation == "task"
    np.testing.assert_array_equal(config.controller.kp, [5.0, 6.0, 7.0])
    untouched = robots.load("canonical-1")
    np.testing.assert_array_equal(config.initial_pose, untouched.initial_pose)
    assert untouched.controller.kind == "none"  # the packaged file is not changed


def test_without_overrides_the_config_is_the_file():
    config = loaded()
    assert config.source == str(robots.path("canonical-1"))


@pytest.mark.parametrize(
    "assignment, words",
    [
        ("duration", ["give KEY=VALUE"]),
        ("simulation.duration.x=1", ["simulation.duration is a value"]),
        ("simulation.duration=-1", ["simulation.duration", "--set simulation.duration=-1"]),
        ("controller.kind=pid", ["controller.kind", "did you mean 'pd'"]),
        ("simulation.durration=1", ["simulation.durration"]),
    ],
)
def test_bad_overrides_are_one_line_config_errors(assignment, words):
    with pytest.raises(ConfigError) as error:
        loaded(assignment)
    message = str(error.value)
    assert "\n" not in message
    for word in words:
        assert word in message, message


def test_the_command_line_reports_a_bad_override_in_one_line(capsys, tmp_path):
    out = tmp_path / "r.npz"
    code = cli.main(["simulate", "canonical-1", "--set", "controller.kind=pid", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2 and captured.out == "" and not out.exists()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rrr3jax simulate: error: "), captured.err
