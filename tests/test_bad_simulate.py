"""`rrr3jax simulate`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import SHORT, cases, check_refused

TABLE = [
    ("existing_out", ["canonical-1", "--out", "{result}"], "exists; pass --force"),
    ("out_is_a_folder", ["canonical-1", "--out", "{tmp}/full", "--force"], "is a folder"),
    ("out_is_a_device", ["canonical-1", "--out", "/dev/null", "--force"], "not a regular file"),
    ("missing_folder", ["canonical-1", "--out", "{tmp}/no/r.npz"], "does not exist"),
    ("folder_is_a_file", ["canonical-1", "--out", "{tmp}/file.txt/r.npz"], "is not a folder"),
    ("same_out_and_csv", ["canonical-1", "--out", "r.npz", "--csv", "r.npz"], "--out file too"),
    ("plot_is_a_file", ["canonical-1", "--out", "r.npz", "--plot", "file.txt"], "not a folder"),
    ("plot_not_empty", ["canonical-1", "--out", "r.npz", "--plot", "full"], "is not empty"),
    (
        "csv_under_proc",
        ["canonical-1", *SHORT, "--out", "r.npz", "--csv", "/proc/r.csv"],
        "/proc/r.csv",
    ),
    ("unknown_robot", ["canonical-9", "--out", "r.npz"], "canonical-1"),
    ("missing_config", ["{tmp}/none.toml", "--out", "r.npz"], "none.toml"),
    ("config_is_a_folder", ["{tmp}/full/", "--out", "r.npz"], "full"),
    ("bad_override", ["canonical-1", "--set", "controller.kp", "--out", "r.npz"], "KEY=VALUE"),
    ("unknown_key", ["canonical-1", "--set", "simulation.dtt=1", "--out", "r.npz"], "dtt"),
    (
        "huge_integer",
        [
            "canonical-1",
            "--set",
            "controller.kind=pd",
            "--set",
            "controller.kp=1" + "0" * 400,
            "--out",
            "r.npz",
        ],
        "beyond float64",
    ),
    (
        "negative_mass",
        ["canonical-1", "--set", "inertia.platform_mass=-1", "--out", "r.npz"],
        "platform_mass",
    ),
    ("no_out", ["canonical-1"], "--out"),
]


@cases(TABLE)
def test_simulate_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "simulate", argv, fragment)
