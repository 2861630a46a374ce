"""`rrr3jax report`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("missing_result", ["none.npz", "--out", "rep"], "none.npz"),
    ("text_result", ["file.txt", "--out", "rep"], "file.txt"),
    ("folder_result", ["full", "--out", "rep"], "full"),
    ("truncated_result", ["{truncated}", "--out", "rep"], "truncated.npz"),
    ("damaged_result", ["{crc}", "--out", "rep"], "crc.npz"),
    ("list_metadata", ["{list_metadata}", "--out", "rep"], "list_metadata.npz"),
    ("out_is_a_file", ["{result}", "--out", "file.txt"], "not a folder"),
    ("out_not_empty", ["{result}", "--out", "full"], "is not empty"),
    ("missing_parent", ["{result}", "--out", "{tmp}/no/rep"], "does not exist"),
    ("negative_element", ["{result}", "--out", "rep", "--element", "-1"], "--element"),
    ("element_of_one", ["{result}", "--out", "rep", "--element", "3"], "element"),
]


@cases(TABLE)
def test_report_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "report", argv, fragment)
