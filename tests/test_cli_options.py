"""The command line's options and process behaviour (`rrr3jax.cli`): help on every option,
`--float32` before or after the command, `python -m rrr3jax`, a closed pipe, and a
library that leaves matplotlib's backend alone.

The subprocesses import rrr3jax and compute nothing (a few seconds each); the float32
runs simulate the paper model for two steps.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import jax
import numpy as np
import pytest
from helpers import canonical_path

from rrr3jax import cli
from rrr3jax.io.results import load_npz

# canonical-1 with the paper model (cheap to compile) for two steps
TWO_STEPS = {
    'kind = "full"                     # "full" (closed-chain rigid bodies) or "paper" '
    "(the paper's model)": 'kind = "paper"',
    "duration = 1.0                    # [s]": "duration = 0.002",
}


def two_step_config(folder):
    text = canonical_path().read_text()
    for old, new in TWO_STEPS.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = folder / "two_steps.toml"
    path.write_text(text)
    return path


def _parsers(parser: argparse.ArgumentParser):
    """`(name, parser)` of the top-level parser and of every command."""
    yield "rrr3jax", parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, command in action.choices.items():
                yield f"rrr3jax {name}", command


def test_every_option_of_every_command_has_help():
    parser = cli._parser()
    seen = set()
    for name, command in _parsers(parser):
        seen.add(name)
        assert command.description and command.description.strip(), name
        for action in command._actions:
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            label = "/".join(action.option_strings) or action.dest
            assert action.help not in (None, argparse.SUPPRESS), f"{name} {label}"
            assert action.help.strip(), f"{name} {label}"
    assert seen == {"rrr3jax"} | {f"rrr3jax {c}" for c in cli.COMMANDS}


def test_long_commands_have_quiet():
    for name, command in _parsers(cli._parser()):
        options = {s for a in command._actions for s in a.option_strings}
        long = name.split()[-1] in ("sweep", "tune", "identify", "reproduce-paper")
        assert ("--quiet" in options) == long, name


@pytest.mark.parametrize(
    "argv, float32",
    [
        (["--float32", "kinematics", "canonical-1"], True),
        (["kinematics", "canonical-1", "--float32"], True),
        (["--float32", "kinematics", "canonical-1", "--float32"], True),
        (["kinematics", "canonical-1"], False),
        (["--float32", "robots"], True),
        (["robots"], False),
    ],
)
def test_float32_is_read_before_or_after_the_command(argv, float32):
    assert cli._parser().parse_args(argv).float32 is float32


@pytest.fixture
def x64_restored():
    """`main` sets `jax_enable_x64` for its run; the other tests compute in float64."""
    yield
    jax.config.update("jax_enable_x64", True)


def test_simulate_computes_in_float32_either_way_and_float64_by_default(
    tmp_path, capsys, x64_restored
):
    config = two_step_config(tmp_path)
    runs = {
        "before": ["--float32", "simulate", config, "--out", tmp_path / "before.npz"],
        "after": ["simulate", config, "--out", tmp_path / "after.npz", "--float32"],
        "default": ["simulate", config, "--out", tmp_path / "default.npz"],
    }
    for name, argv in runs.items():
        assert cli.main([str(a) for a in argv]) == 0, capsys.readouterr().err
        arrays, meta = load_npz(tmp_path / f"{name}.npz")
        dtype = np.float64 if name == "default" else np.float32
        assert meta["dtype"] == np.dtype(dtype).name, name
        assert arrays["theta"].dtype == dtype and arrays["pose"].dtype == dtype, name
    capsys.readouterr()


def test_reproduce_paper_refuses_float32_in_either_position(tmp_path, capsys, x64_restored):
    for argv in (
        ["--float32", "reproduce-paper", "--out", str(tmp_path / "a")],
        ["reproduce-paper", "--out", str(tmp_path / "b"), "--float32"],
    ):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert (
            err
            == "rrr3jax reproduce-paper: error: reproduce-paper computes in float64; drop --float32"
        )
    assert list(tmp_path.iterdir()) == []


def _python(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args], capture_output=True, text=True, timeout=120, **kwargs
    )


def test_python_m_rrr3jax_help_describes_the_tool():
    result = _python("-m", "rrr3jax", "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: rrr3jax ")
    assert "planar 3RRR parallel robot" in result.stdout  # the description
    assert "rrr3jax COMMAND --help" in result.stdout and "canonical-1" in result.stdout  # epilog
    for command in cli.COMMANDS:
        assert command in result.stdout


def test_a_closed_stdout_exits_quietly():
    """`rrr3jax robots canonical-1 | head -1` where head has gone: exit 1, no traceback."""
    process = subprocess.Popen(
        [sys.executable, "-m", "rrr3jax", "robots", "canonical-1"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    process.stdout.close()  # before rrr3jax writes: every write to stdout fails
    err = process.stderr.read()
    process.stderr.close()
    assert process.wait(timeout=120) == 1
    assert err == ""


def test_importing_and_drawing_leaves_the_matplotlib_backend_alone(tmp_path):
    """The library neither chooses a backend nor uses pyplot (a notebook's own stays)."""
    script = f"""
import sys
import matplotlib

before = matplotlib.get_backend()
import rrr3jax.viz.animation, rrr3jax.viz.plotting, rrr3jax.viz.report
import rrr3jax.identification.summary
import rrr3jax.reproduce.document, rrr3jax.cli.sweep, rrr3jax.cli.tune
from rrr3jax.viz.plotting import save_loss_histories

history = [dict(iteration=0, loss=1.0), dict(iteration=1, loss=0.5)]
save_loss_histories({str(tmp_path / "loss.png")!r}, {{"a": history}}, "iteration", "it")
print(before, matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""
    result = _python("-c", script, env={**os.environ, "MPLBACKEND": "svg"})
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["svg", "svg", "False"]
    assert (tmp_path / "loss.png").stat().st_size > 1000
