"""`rrr3jax animate`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("fps_zero", ["{result}", "--out", "a.gif", "--fps", "0"], "--fps"),
    ("speed_negative", ["{result}", "--out", "a.gif", "--speed", "-1"], "--speed"),
    ("no_frames", ["{result}", "--out", "a.gif", "--max-frames", "0"], "--max-frames"),
    ("dpi_inf", ["{result}", "--out", "a.gif", "--dpi", "inf"], "--dpi"),
    ("unknown_format", ["{result}", "--out", "a.xyz"], "a.xyz"),
    ("out_is_a_folder", ["{result}", "--out", "full", "--force"], "is a folder"),
    ("existing_out", ["{result}", "--out", "file.txt"], "--force"),
    ("damaged_result", ["{crc}", "--out", "a.gif"], "crc.npz"),
    ("missing_result", ["none.npz", "--out", "a.gif"], "none.npz"),
]


@cases(TABLE)
def test_animate_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "animate", argv, fragment)
