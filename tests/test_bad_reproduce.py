"""`rrr3jax reproduce-paper`: bad inputs, each one line, exit 2, nothing written
(`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("float32", ["--out", "paper", "--float32"], "float64"),
    ("out_is_a_file", ["--out", "file.txt"], "not a folder"),
    ("out_not_empty", ["--out", "full"], "is not empty"),
    ("missing_parent", ["--out", "{tmp}/no/paper"], "does not exist"),
    ("no_out", [], "--out"),
]


@cases(TABLE)
def test_reproduce_paper_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "reproduce-paper", argv, fragment)
