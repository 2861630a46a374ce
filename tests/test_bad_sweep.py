"""`rrr3jax sweep`: bad inputs, each one line, exit 2, nothing written (`bad_input`).

Swept values are checked as a config's values are, before anything runs."""

import json

from bad_input import PD, cases, check_refused

RUN = ["canonical-1", *PD, "--out", "sw"]
TABLE = [
    ("negative_gain", [*RUN, "--grid", "kp=-50,1"], "controller.kp"),
    ("negative_mass", [*RUN, "--grid", "inertia.platform_mass=-1,1"], "make every value >= 0"),
    ("zero_length", [*RUN, "--grid", "geometry.proximal_length=0,0.4"], "> 0"),
    ("mode_of_two", [*RUN, "--grid", "geometry.working_modes[0]=2"], "1 or -1"),
    (
        "unreachable_geometry",
        [*RUN, "--grid", "geometry.distal_length=0.1,0.4"],
        "cannot be assembled",
    ),
    ("unreachable_pose", [*RUN, "--grid", "initial.pose[0]=0.75,5"], "cannot be assembled"),
    ("huge_axis", [*RUN, "--grid", "kp=1:2:1000000000000"], "more than 10,000,000"),
    ("bad_spec", [*RUN, "--grid", "kp=1:2"], "NAME=START:STOP:COUNT"),
    ("unknown_leaf", [*RUN, "--grid", "soul=1,2"], "soul"),
    ("no_grid", RUN, "either --grid"),
    ("missing_samples", [*RUN, "--samples", "none.csv"], "none.csv"),
    ("samples_of_text", [*RUN, "--samples", "file.txt"], "file.txt"),
    ("chunk_size_zero", [*RUN, "--grid", "kp=1,2", "--chunk-size", "0"], "--chunk-size"),
    ("keep_every_zero", [*RUN, "--grid", "kp=1,2", "--keep-every", "0"], "--keep-every"),
    ("memory_negative", [*RUN, "--grid", "kp=1,2", "--memory-limit", "-1"], "--memory-limit"),
    (
        "out_is_a_file",
        ["canonical-1", *PD, "--grid", "kp=1,2", "--out", "file.txt"],
        "not a folder",
    ),
    ("out_not_empty", ["canonical-1", *PD, "--grid", "kp=1,2", "--out", "full"], "not empty"),
    ("resume_nothing", [*RUN, "--grid", "kp=1,2", "--resume"], "no sweep.json"),
]


@cases(TABLE)
def test_sweep_refuses(tmp_path, capsys, argv, fragment):
    check_refused(tmp_path, capsys, "sweep", argv, fragment)


def test_a_manifest_that_is_a_json_list_is_another_sweep(tmp_path, capsys):
    folder = tmp_path / "sw"
    folder.mkdir()
    (folder / "sweep.json").write_text(json.dumps([1, 2]))
    argv = ["canonical-1", *PD, "--grid", "kp=1,2", "--out", "sw", "--resume"]
    check_refused(tmp_path, capsys, "sweep", argv, "holds a different sweep")
