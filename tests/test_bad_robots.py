"""`rrr3jax robots`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("unknown_robot", ["canonical-9"], "canonical-1"),
    ("out_without_name", ["--out", "r.toml"], "needs a robot NAME"),
    ("existing_out", ["canonical-1", "--out", "file.txt"], "--force"),
    ("out_is_a_folder", ["canonical-1", "--out", "full", "--force"], "is a folder"),
    ("out_is_a_device", ["canonical-1", "--out", "/dev/null", "--force"], "not a regular file"),
]


@cases(TABLE)
def test_robots_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "robots", argv, fragment)
