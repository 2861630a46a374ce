"""`rrr3jax kinematics`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("draw_without_format", ["canonical-1", "--draw", "k"], "figure format"),
    ("draw_existing", ["canonical-1", "--draw", "file.txt"], "figure format"),
    ("draw_is_a_folder", ["canonical-1", "--draw", "full", "--force"], "figure format"),
    ("draw_folder_png", ["canonical-1", "--draw", "{tmp}/no/k.png"], "does not exist"),
    ("same_draw_and_map", ["canonical-1", "--draw", "k.png", "--map", "k.png"], "--draw file too"),
    ("grid_one", ["canonical-1", "--map", "m.png", "--grid", "1"], "integer >= 2"),
    ("grid_word", ["canonical-1", "--map", "m.png", "--grid", "many"], "--grid"),
    ("unknown_measure", ["canonical-1", "--map", "m.png", "--measure", "beauty"], "--measure"),
    (
        "unreachable_pose",
        ["canonical-1", "--set", "initial.pose=[5.0, 0.0, 0.0]"],
        "cannot be assembled",
    ),
]


@cases(TABLE)
def test_kinematics_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "kinematics", argv, fragment)


def test_an_existing_png_is_kept_without_force(tmp_path, capsys):
    (tmp_path / "k.png").write_bytes(b"a user's picture")
    check_refused(tmp_path, capsys, "kinematics", ["canonical-1", "--draw", "k.png"], "--force")
    assert (tmp_path / "k.png").read_bytes() == b"a user's picture"
