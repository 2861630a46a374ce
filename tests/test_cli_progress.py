"""Progress of the long commands (`rrr3jax.cli.progress`): a tqdm bar on stderr where it
is a terminal, none under `--quiet` or where stderr is a file or pipe, notes on stderr
unless `--quiet`, and the summaries on stdout. The library prints nothing itself.

A terminal is a `StringIO` that says it is one. The robot is canonical-1's paper model
under PD for 20 ms (cheap to compile); each command's runs share one compilation.
"""

from __future__ import annotations

import copy
import io
import json
import sys
from pathlib import Path

import helpers
import pytest

import rrr3jax.reproduce
from rrr3jax.cli import main
from rrr3jax.cli.progress import note, progress_bar, write_above
from rrr3jax.identification import read_measurements, write_measurements
from rrr3jax.robots.config import load_config
from rrr3jax.simulation import Simulation
from rrr3jax.tuning import TuneOptions, format_iteration, tune
from rrr3jax.tuning.losses import Loss

DATA = Path(__file__).parent / "data"


class Terminal(io.StringIO):
    """Text written to a terminal (it says it is one)."""

    def isatty(self) -> bool:
        return True


@pytest.fixture
def terminal(monkeypatch):
    """A function that makes stderr a terminal and returns it, to read what was written.

    Called in the test itself: pytest sets its own stderr after the fixtures are set up.
    """

    def use() -> Terminal:
        stream = Terminal()
        monkeypatch.setattr(sys, "stderr", stream)
        return stream

    return use


@pytest.fixture(scope="module")
def config_path(tmp_path_factory) -> Path:
    data = copy.deepcopy(helpers.canonical_data())
    data["model"] = {"kind": "paper"}
    data["controller"] = {"kind": "pd", "kp": 2.0, "kd": 0.2, "target_pose": [0.76, 0.44, 0.0]}
    data["simulation"] = {"duration": 0.02, "dt": 0.001, "integrator": "rk4"}
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in table.items()]
    path = tmp_path_factory.mktemp("config") / "robot.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


# --- rrr3jax.cli.progress ---------------------------------------------------------------


def test_the_bar_is_drawn_on_a_terminal_only(terminal):
    terminal = terminal()
    with progress_bar(3, "steps", "step") as bar:
        write_above(bar, "first step done")
        bar.update(3)
    shown = terminal.getvalue()
    assert "steps" in shown and "3/3" in shown and "first step done" in shown
    for quiet, stream in ((True, Terminal()), (False, io.StringIO())):
        sys.stderr = stream  # restored by the fixture
        with progress_bar(3, "steps", "step", quiet) as bar:
            write_above(bar, "first step done")
            bar.update(3)
        assert stream.getvalue() == "", (quiet, type(stream))


def test_notes_are_written_unless_quiet(monkeypatch):
    stream = io.StringIO()  # not a terminal: notes still belong in a log
    monkeypatch.setattr(sys, "stderr", stream)
    note("resuming: 1 of 2 chunks already done")
    note("not this one", quiet=True)
    assert stream.getvalue() == "resuming: 1 of 2 chunks already done\n"


# --- the commands --------------------------------------------------------------------------


def test_sweep_draws_a_bar_on_a_terminal_only(config_path, tmp_path, terminal, capsys):
    terminal = terminal()

    def sweep(out, *extra):
        argv = ["sweep", str(config_path), "--grid", "kp=1,2", "--chunk-size", "1"]
        return main([*argv, "--out", str(tmp_path / out), *extra])

    assert sweep("shown") == 0
    shown = terminal.getvalue()
    assert "sweep" in shown and "2/2" in shown and "compiling one program" in shown
    assert "swept 2 elements" in capsys.readouterr().out

    terminal.seek(0), terminal.truncate()
    assert sweep("quiet", "--quiet") == 0
    assert terminal.getvalue() == ""
    assert "swept 2 elements" in capsys.readouterr().out

    sys.stderr = log = io.StringIO()  # a file: notes, no bar
    assert sweep("log") == 0
    assert "compiling one program" in log.getvalue() and "2/2" not in log.getvalue()


def test_tune_draws_a_bar_and_the_tuner_prints_nothing(config_path, tmp_path, terminal, capsys):
    terminal = terminal()
    argv = ["tune", str(config_path), "--out", str(tmp_path / "out"), "--iterations", "2"]
    assert main([*argv, "--optimizer", "adam"]) == 0
    shown = terminal.getvalue()
    assert "tune" in shown and "2/2" in shown and "loss" in shown
    assert "tuning kp, kd of" in shown  # the note of what is tuned
    out = capsys.readouterr().out
    assert "iter " not in out  # no per-iteration lines (`format_iteration`)
    assert "tuned kp" in out and "result.json" in out

    # The library: silent, each iteration to the callback (the command's loss, so the
    # compiled step is the command's).
    settings = json.loads((tmp_path / "out" / "result.json").read_text())["loss_settings"]
    loss = Loss(ise=1.0, status=10.0, error_scale=settings["error_scale"])
    sim = Simulation.from_config(load_config(config_path))
    records = []
    adam = TuneOptions(optimizer="adam", iterations=2)
    result = tune(sim, loss, options=adam, callback=records.append)
    assert records == result.history and len(records) == 2
    assert format_iteration(records[0]).startswith("iter    0")
    tune(sim, loss, options=TuneOptions(optimizer="adam", iterations=1))
    assert capsys.readouterr().out == "" and terminal.getvalue() == shown


def test_identify_draws_a_bar_over_the_estimators(tmp_path, terminal, capsys):
    terminal = terminal()
    # the first 301 samples without accelerations, as test_identify's command run
    measured = read_measurements(DATA / "identify_reference.csv")
    short = {k: (None if v is None else v[:301]) for k, v in measured._asdict().items()}
    data = tmp_path / "traj.csv"
    write_measurements(data, measured._replace(**dict(short, theta_accel=None)))
    argv = ["identify", "canonical-1", "--data", str(data), "--out", str(tmp_path / "ident")]
    assert main([*argv, "--estimators", "least_squares"]) == 0
    shown = terminal.getvalue()
    assert "identify" in shown and "1/1" in shown and "least_squares" in shown
    out = capsys.readouterr().out
    assert "least_squares: 0 iterations" in out and "wrote " in out


def test_reproduce_paper_shows_each_step(tmp_path, terminal, capsys, monkeypatch):
    """The command's side of `reproduce_paper(folder, progress)` (the run takes minutes)."""
    terminal = terminal()

    def reproduce_paper(folder, progress=None):
        for done, line in enumerate(("tuned the paper model", "case 1", "case 2"), start=1):
            progress(done, 3, line)
        return folder / "report.md"

    monkeypatch.setattr(rrr3jax.reproduce, "reproduce_paper", reproduce_paper)
    assert main(["reproduce-paper", "--out", str(tmp_path / "a")]) == 0
    shown = terminal.getvalue()
    assert "3/3" in shown and "tuned the paper model" in shown and "case 2" in shown
    assert capsys.readouterr().out == f"wrote {tmp_path / 'a' / 'report.md'}\n"

    terminal.seek(0), terminal.truncate()
    assert main(["reproduce-paper", "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert terminal.getvalue() == ""
