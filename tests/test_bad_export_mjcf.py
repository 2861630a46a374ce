"""`rrr3jax export-mjcf`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

TABLE = [
    ("timestep_zero", ["canonical-1", "--out", "r.xml", "--timestep", "0"], "> 0"),
    ("timestep_nan", ["canonical-1", "--out", "r.xml", "--timestep", "nan"], "> 0"),
    ("out_is_a_folder", ["canonical-1", "--out", "full", "--force"], "is a folder"),
    ("existing_out", ["canonical-1", "--out", "file.txt"], "--force"),
    ("missing_folder", ["canonical-1", "--out", "{tmp}/no/r.xml"], "does not exist"),
    ("out_is_a_device", ["canonical-1", "--out", "/dev/null", "--force"], "not a regular file"),
]


@cases(TABLE)
def test_export_mjcf_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "export-mjcf", argv, fragment)
