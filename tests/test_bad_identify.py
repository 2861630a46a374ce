"""`rrr3jax identify`: bad inputs, each one line, exit 2, nothing written (`bad_input`)."""

from bad_input import cases, check_refused

RUN = ["canonical-1", "--data", "{data}", "--out", "id"]
TABLE = [
    ("segment_zero", [*RUN, "--segment", "0"], "--segment"),
    ("segment_negative", [*RUN, "--segment", "-0.1"], "--segment"),
    (
        "segment_below_a_sample",
        [*RUN, "--segment", "0.0001"],
        "shorter than the data's sample interval",
    ),
    ("noise_negative", [*RUN, "--noise-tau", "-1"], "--noise-tau"),
    ("smoothing_word", [*RUN, "--smoothing", "much"], "--smoothing"),
    ("unknown_estimator", [*RUN, "--estimators", "guess"], "guess"),
    ("data_is_a_folder", ["canonical-1", "--data", "full", "--out", "id"], "full"),
    ("missing_data", ["canonical-1", "--data", "none.csv", "--out", "id"], "none.csv"),
    ("huge_torque", ["canonical-1", "--data", "{huge_tau}", "--out", "id"], "beyond"),
    ("text_data", ["canonical-1", "--data", "file.txt", "--out", "id"], "file.txt"),
    ("out_is_a_file", ["canonical-1", "--data", "{data}", "--out", "file.txt"], "not a folder"),
    ("out_not_empty", ["canonical-1", "--data", "{data}", "--out", "full"], "is not empty"),
    ("unknown_free_field", [*RUN, "--free", "inertia.soul"], "soul"),
]


@cases(TABLE)
def test_identify_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "identify", argv, fragment)
