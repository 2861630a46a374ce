"""`rrr3jax tune`: bad inputs, each one line, exit 2, nothing written (`bad_input`).

Each refusal comes before any tuning: a long tune must fail in its first second."""

from pathlib import Path

import pytest
from bad_input import PD, cases, check_refused

RUN = ["canonical-1", *PD, "--out", "tuned"]
TABLE = [
    ("negative_weight", [*RUN, "--ise", "-1"], "--ise"),
    ("negative_learning_rate", [*RUN, "--learning-rate", "-0.1"], "--learning-rate"),
    ("no_iterations", [*RUN, "--iterations", "0"], "--iterations"),
    ("band_beyond_one", [*RUN, "--band", "1.5"], "--band"),
    ("zero_torque_scale", [*RUN, "--torque-scale", "0"], "--torque-scale"),
    ("nan_limit", [*RUN, "--limit", "nan"], "--limit"),
    ("out_is_a_file", ["canonical-1", *PD, "--out", "file.txt"], "not a folder"),
    ("out_not_empty", ["canonical-1", *PD, "--out", "full"], "is not empty"),
    ("missing_parent", ["canonical-1", *PD, "--out", "{tmp}/no/tuned"], "does not exist"),
    ("nothing_to_tune", ["canonical-1", "--out", "tuned"], "nothing to tune"),
]


@cases(TABLE)
def test_tune_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "tune", argv, fragment)


def test_a_read_only_folder_is_refused_before_tuning(tmp_path, capsys, monkeypatch):
    """A folder the process may not write into (as `os.access` reports it, so the test
    holds when run as root too) is refused before the config is even read."""
    import rrr3jax.io.files as files

    readable = files.os.access
    monkeypatch.setattr(
        files.os,
        "access",
        lambda path, mode: Path(path).resolve() != tmp_path.resolve() and readable(path, mode),
    )
    monkeypatch.setattr("rrr3jax.cli.tune.load", lambda args: pytest.fail("read the config"))
    check_refused(tmp_path, capsys, "tune", ["canonical-1", *PD, "--out", "tuned"], "not writable")
