"""`rrr3jax.sweeps`, `rrr3jax.sweeps.store` and `rrr3jax sweep`, checked against an
independent recursion.

The robot is the paper model of canonical-1 without gravity under a joint PD,
integrated by explicit Euler: each joint obeys `D q'' = Kp (q* - q) - Kd q'`,
so the sweep's every element can be recomputed in NumPy step by step, with the
joint target `q* = Jq^-1 Jx (X* - X0)` taken from the kinematics. Every sweep
of this module has the same structure and chunk size, so the whole module
compiles one program (which the tests also check).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import shutil

import helpers
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rrr3jax import kinematics
from rrr3jax.cli import main
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import Simulation, leaf_names, resolve
from rrr3jax.sweeps import SweepOptions, plan, sweep
from rrr3jax.sweeps import store as sweep_store
from rrr3jax.sweeps.batches import grid, samples
from rrr3jax.sweeps.store import FolderError, load_stored, run_stored
from rrr3jax.viz.studies import HEATMAP_METRICS

DT, STEPS = 0.002, 200  # 0.4 s
TARGET = [0.76, 0.44, 0.01]
KEEP, KEEP_EVERY, CHUNK = ("theta",), 10, 4
GRID = {"gains.kp": [20.0, 50.0, 100.0], "gains.kd[1]": [0.5, 2.0]}  # nominal kd = 1
# The NumPy recursion and XLA round differently; the stable 200-step loop keeps the
# difference near 1e-15 relative, so 1e-10 leaves room and would catch any real error.
RTOL = 1e-10
OPTIONS = SweepOptions(chunk_size=CHUNK, keep=KEEP, keep_every=KEEP_EVERY)


def config_data() -> dict:
    data = copy.deepcopy(helpers.canonical_data())
    data["environment"] = {"gravity": [0.0, 0.0]}
    data["model"] = {"kind": "paper"}
    data["controller"] = {"kind": "pd", "kp": 50.0, "kd": 1.0, "target_pose": TARGET}
    data["simulation"] = {"duration": STEPS * DT, "dt": DT, "integrator": "euler"}
    return data


def toml_text(data: dict) -> str:
    """TOML of a two-level dict of numbers, strings and lists (JSON arrays are TOML)."""
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def sim():
    return Simulation.from_config(config_from_dict(config_data()), jnp.float64)


def run(sim, batch, on_chunk=None, **changes):
    return sweep(sim, batch, dataclasses.replace(OPTIONS, **changes), on_chunk=on_chunk)


@pytest.fixture(scope="module")
def grid_result(sim):
    return run(sim, grid(GRID))


def expected(proximal=0.4, rotor=(0.1, 0.1, 0.1), kp=(50.0,) * 3, kd=(1.0,) * 3) -> dict:
    """The NumPy recursion of one element in the paper model's deviations q: metrics and
    the decimated joint angles, saved absolute (`theta0 + q`)."""
    geometry = helpers.canonical_params().geometry._replace(proximal_length=jnp.full(3, proximal))
    pose0 = helpers.home_pose()
    theta0 = kinematics.inverse_kinematics(geometry, pose0).theta
    jx = np.asarray(kinematics.jacobian_x(geometry, pose0, theta0))
    jq = np.asarray(kinematics.jacobian_q_diagonal(geometry, pose0, theta0))
    target = jx @ (np.asarray(TARGET) - np.asarray(pose0)) / jq
    kp, kd, rotor = np.asarray(kp), np.asarray(kd), np.asarray(rotor)
    q, rate = np.zeros(3), np.zeros(3)
    qs, taus = [q], [kp * target]
    for _ in range(STEPS):
        tau = kp * (target - q) - kd * rate
        q, rate = q + DT * rate, rate + DT * tau / rotor
        qs.append(q)
        taus.append(kp * (target - q) - kd * rate)
    qs, taus = np.array(qs), np.array(taus)
    t = DT * np.arange(STEPS + 1)
    absolute = np.abs(target - qs).sum(1)
    return dict(
        iae=np.sum(0.5 * (absolute[1:] + absolute[:-1]) * np.diff(t)),
        peak_torque=np.abs(taus).max(),
        steady_state_error=np.abs(target - qs[-1]).max(),
        overshoot=100 * max(0.0, (qs / target).max() - 1),
        theta=np.asarray(theta0) + qs[::KEEP_EVERY],
    )


def check(result, index, reference):
    for name in ("iae", "peak_torque", "steady_state_error", "overshoot"):
        np.testing.assert_allclose(result.metrics[name][index], reference[name], rtol=RTOL)
    np.testing.assert_allclose(result.trajectories["theta"][index], reference["theta"], rtol=RTOL)
    assert result.metrics["status"][index] == 0


def test_grid_matches_the_recursion_and_compiles_once(grid_result):
    r = grid_result
    assert r.batch.shape == (3, 2) and r.num_chunks == 2 and r.computed.all()
    assert r.traces == 1  # two chunks (the second padded from 2 to 4): one program
    columns = r.columns()
    for i, kp in enumerate(GRID["gains.kp"]):  # the first name varies slowest
        for j, kd in enumerate(GRID["gains.kd[1]"]):
            index = 2 * i + j
            assert (columns["gains.kp"][index], columns["gains.kd[1]"][index]) == (kp, kd)
            check(r, index, expected(kp=(kp,) * 3, kd=(1.0, kd, 1.0)))
    np.testing.assert_array_equal(r.on_grid("iae")[1], r.metrics["iae"][2:4])


def test_other_leaves_reuse_the_program_and_refresh_the_joint_target(sim, grid_result):
    """Sweeping the geometry recomputes `PoseSetpoint.theta` for each element."""
    lengths = [0.38, 0.4, 0.42, 0.44, 0.4]
    rotors = [0.1, 0.2, 0.1, 0.05, 0.1]
    gains = [50.0, 50.0, 30.0, 80.0, 50.0]
    batch = samples({"geometry.proximal_length": lengths, "inertia.rotor[2]": rotors, "kp": gains})
    assert plan(sim, batch, SweepOptions(chunk_size=CHUNK)).refresh
    r = run(sim, batch)
    assert r.traces == 0  # same structure and chunk size as `grid_result`: reused
    for k in range(batch.size):
        reference = expected(lengths[k], (0.1, 0.1, rotors[k]), (gains[k],) * 3)
        check(r, k, reference)


def test_skipped_chunks_and_callbacks(sim, grid_result):
    chunks = []
    r = run(sim, grid(GRID), skip_chunks={0}, on_chunk=chunks.append)
    assert [(c.index, c.start, c.stop) for c in chunks] == [(1, 4, 6)]
    np.testing.assert_array_equal(r.computed, [False] * 4 + [True] * 2)
    assert np.isnan(r.metrics["iae"][:4]).all() and (r.metrics["status"][:4] == -1).all()
    for name, values in grid_result.metrics.items():
        np.testing.assert_array_equal(r.metrics[name][4:], values[4:])  # same program, bits
        np.testing.assert_array_equal(chunks[0].metrics[name], values[4:])


def test_best_ignores_failed_elements(grid_result):
    r = grid_result
    assert r.best("iae") == int(np.argmin(r.metrics["iae"]))
    status = r.metrics["status"].copy()
    status[r.best("iae")] = 2  # as if that element had hit a type II singularity
    failed = dataclasses.replace(r, metrics={**r.metrics, "status": status})
    masked = np.where(status == 0, r.metrics["iae"], np.inf)
    assert failed.best("iae") == int(np.argmin(masked)) != r.best("iae")


@pytest.mark.parametrize(
    "batch, pattern",
    [
        (lambda: grid({"kq": [1.0]}), r"unknown leaf 'kq'.*valid names are geometry.base"),
        (lambda: grid({"gains.kp[3]": [1.0]}), r"index \[3\] out of range"),
        (lambda: grid({"kp": [[1.0, 2.0]]}), r"a number or of shape \(3,\)"),
        (lambda: grid({"kp": [1.0], "gains.kp": [2.0]}), r"swept twice"),
        (lambda: grid({"kp": []}), r"empty grid axis"),
        (lambda: grid({"kp": [1.0, np.inf]}), r"not finite"),
        (lambda: samples({"kp": [1.0, 2.0], "kd": [1.0]}), r"unequal length"),
    ],
)
def test_bad_batches_are_refused_before_anything_runs(sim, batch, pattern):
    with pytest.raises(ValueError, match=pattern):
        plan(sim, batch())


def test_memory_limits_are_checked(sim):
    batch = grid({"kp": [1.0, 2.0]})
    with pytest.raises(ValueError, match="even at chunk size 1"):
        plan(sim, batch, SweepOptions(memory_limit=1000))
    with pytest.raises(ValueError, match=r"use chunk_size <= \d+"):
        plan(sim, grid({"kp": np.ones(64)}), SweepOptions(chunk_size=64, memory_limit=2**20))
    with pytest.raises(ValueError, match="keep: unknown fields"):
        plan(sim, batch, SweepOptions(keep=("angles",)))


@pytest.mark.parametrize(
    "options, pattern",
    [
        (dict(chunk_size=0), r"^chunk_size must be >= 1, got 0$"),
        (dict(memory_limit=0), r"^memory_limit must be a positive number of bytes"),
        (dict(keep="theta"), r"^keep must be a sequence of field names, e\.g\. \('theta',\)$"),
        (dict(keep=("theta", "angles")), r"^keep: unknown fields \['angles'\]; choose from t,"),
        (dict(keep_every=0), r"^keep_every must be >= 1, got 0$"),
        (dict(skip_chunks=(2, -1)), r"^skip_chunks: chunk indices start at 0, got -1$"),
        (dict(devices=()), r"^devices: give at least one device"),
    ],
)
def test_bad_options_are_refused_with_one_line(options, pattern):
    with pytest.raises(ValueError, match=pattern) as error:
        SweepOptions(**options)
    assert "\n" not in str(error.value)


def test_options_are_frozen_and_normalized():
    device = jax.devices()[0]
    options = SweepOptions(keep=["theta", "tau"], skip_chunks=[3, 0, 3], devices=[device])
    assert options == SweepOptions(keep=("theta", "tau"), skip_chunks=(0, 3), devices=(device,))
    assert hash(options) == hash(
        SweepOptions(keep=("theta", "tau"), skip_chunks=[0, 3, 0], devices=(device,))
    )
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.chunk_size = 2
    defaults = SweepOptions()
    assert (defaults.chunk_size, defaults.memory_limit, defaults.devices) == (None, None, None)
    assert (defaults.keep, defaults.keep_every, defaults.skip_chunks) == ((), 1, ())


def test_names_resolve_by_suffix_prefix_and_index(sim):
    assert resolve(sim, "kp").name == "gains.kp"
    assert resolve(sim, "params.inertia.platform_mass").shape == ()
    assert resolve(sim, "geometry.base[2, 1]").name == "geometry.base[2,1]"
    assert resolve(sim, "geometry.base[2]").shape == (2,)
    assert {"reference.pose_target", "initial.pose", "gravity"} <= set(leaf_names(sim))
    assert resolve(sim, "initial_pose").name == "initial.pose"  # the names of sweep files
    assert resolve(sim, "initial_pose_rate[1]").name == "initial.pose_rate[1]"


def test_an_initial_state_is_swept_by_its_path(sim, grid_result):
    """`initial.pose[0]` (and `initial_pose[0]`) moves where every element starts."""
    batch = samples({"initial_pose[0]": [0.75, 0.76, 0.77, 0.76]})
    r = run(sim, batch)
    assert r.leaves == ("initial.pose[0]",) and r.traces == 0
    np.testing.assert_array_equal(r.metrics["iae"][1], r.metrics["iae"][3])  # equal starts
    assert len(set(r.metrics["iae"].tolist())) == 3


# --- stored sweeps ----------------------------------------------------------------------


class Interrupted(Exception):
    """Raised by a chunk callback to stop a sweep midway."""


def stop_after_first(chunk):
    raise Interrupted


def assert_same_results(result, expected):
    assert result.leaves == expected.leaves and result.batch.shape == expected.batch.shape
    for name, values in expected.metrics.items():
        np.testing.assert_array_equal(result.metrics[name], values, err_msg=name)
    assert result.trajectories.keys() == expected.trajectories.keys()
    for name, values in expected.trajectories.items():
        np.testing.assert_array_equal(result.trajectories[name], values, err_msg=name)


def test_a_resumed_stored_sweep_equals_an_uninterrupted_one(sim, grid_result, tmp_path):
    folder = tmp_path / "stored"
    with pytest.raises(Interrupted):
        run_stored(sim, grid(GRID), folder, OPTIONS, on_chunk=stop_after_first)
    assert json.loads((folder / "sweep.json").read_text())["status"] == "running"
    assert sweep_store.chunk_path(folder, 0).is_file()
    assert not sweep_store.chunk_path(folder, 1).exists()
    assert not (folder / "metrics.npz").exists()
    with pytest.raises(ValueError, match="has not finished"):
        load_stored(folder)

    chunks = []
    resumed = run_stored(sim, grid(GRID), folder, OPTIONS, resume=True, on_chunk=chunks.append)
    assert [c.index for c in chunks] == [1] and resumed.traces == 0
    np.testing.assert_array_equal(resumed.computed, [False] * 4 + [True] * 2)
    assert_same_results(resumed, grid_result)
    loaded = load_stored(folder)
    assert_same_results(loaded, grid_result)
    assert loaded.batch.names == grid_result.batch.names and loaded.batch.kind == "grid"
    for stored, swept in zip(loaded.batch.values, grid_result.batch.values, strict=True):
        np.testing.assert_array_equal(stored, swept)
    assert not loaded.computed.any() and loaded.chunk_size == CHUNK
    manifest = json.loads((folder / "sweep.json").read_text())
    assert manifest["status"] == "complete" and manifest["leaves"] == ["gains.kp", "gains.kd[1]"]
    assert manifest["options"] == dict(keep=list(KEEP), keep_every=KEEP_EVERY)


def test_stored_files_are_ordinary_files(sim, tmp_path):
    """Every file a stored sweep writes gets the mode of a new file (0644 under umask 022)."""
    umask = os.umask(0o022)
    try:
        run_stored(sim, samples({"kp": [20.0, 30.0, 40.0, 60.0]}), tmp_path / "modes", OPTIONS)
    finally:
        os.umask(umask)
    files = [p for p in (tmp_path / "modes").rglob("*") if p.is_file()]
    assert len(files) == 5  # the manifest, a chunk, the metrics, the table, the trajectories
    assert {p.stat().st_mode & 0o777 for p in files} == {0o644}


@pytest.fixture(scope="module")
def finished_folder(sim, tmp_path_factory):
    folder = tmp_path_factory.mktemp("finished") / "sweep"
    run_stored(sim, grid(GRID), folder, OPTIONS)
    return folder


@pytest.mark.parametrize(
    "change",
    [
        lambda sim: (sim, grid({"gains.kp": [20.0, 50.0, 100.0], "gains.kd[1]": [0.5, 2.5]})),
        lambda sim: (sim, samples({"gains.kp": [20.0, 50.0], "gains.kd[1]": [0.5, 2.0]})),
        lambda sim: (sim.replace(gains=sim.gains._replace(kd=2 * sim.gains.kd)), grid(GRID)),
        lambda sim: (sim.replace(num_steps=STEPS // 2), grid(GRID)),
    ],
    ids=["grid values", "samples", "nominal gain", "steps"],
)
def test_a_changed_batch_or_simulation_is_not_resumed(sim, finished_folder, change):
    before = {p: p.read_bytes() for p in finished_folder.rglob("*") if p.is_file()}
    other_sim, other_batch = change(sim)
    with pytest.raises(FolderError, match=r"holds a different sweep \(simulation, batch") as e:
        run_stored(other_sim, other_batch, finished_folder, OPTIONS, resume=True)
    assert e.value.reason == "different_sweep" and "\n" not in str(e.value)
    assert e.value.found != e.value.wanted and len(e.value.wanted) == 64
    assert {p: p.read_bytes() for p in finished_folder.rglob("*") if p.is_file()} == before


def test_a_format_1_paper_model_sweep_is_not_resumed(sim, finished_folder, tmp_path):
    """Format 1 stored the paper model's targets and angles as deviations: its folder is
    refused, not mixed with absolute chunks (nothing in it changes); a new folder records
    format 2 and the model."""
    folder = tmp_path / "old"
    shutil.copytree(finished_folder, folder)
    manifest = json.loads((folder / "sweep.json").read_text())
    assert manifest["format_version"] == 2 and manifest["model"] == "PaperModel"
    (folder / "sweep.json").write_text(json.dumps(dict(manifest, format_version=1)))
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    with pytest.raises(FolderError, match=r"paper-model sweep of format version 1") as e:
        run_stored(sim, grid(GRID), folder, OPTIONS, resume=True)
    assert e.value.reason == "old_format" and (e.value.found, e.value.wanted) == (1, 2)
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before


def test_resuming_removes_the_temporary_files_of_a_killed_run(sim, finished_folder, tmp_path):
    """The hidden files `atomic_write` was writing when a run was killed go on the next
    run; a user's hidden files, and the results, stay as they were."""
    folder = tmp_path / "killed"
    shutil.copytree(finished_folder, folder)
    left = [folder / "chunks" / ".chunk_00001.k3j_x9ab.npz", folder / ".metrics.q1w2e3r4.csv"]
    kept = [folder / ".notes.txt", folder / "chunks" / ".chunk_00001.npz"]
    for path in left + kept:
        path.write_bytes(b"half")
    result = run_stored(sim, grid(GRID), folder, OPTIONS, resume=True)
    assert not result.computed.any()  # every chunk was there
    assert not any(path.exists() for path in left)
    assert all(path.read_bytes() == b"half" for path in kept)
    for name in ("metrics.npz", "metrics.csv", "trajectories.npz"):
        assert (folder / name).read_bytes() == (finished_folder / name).read_bytes()


def test_a_damaged_chunk_is_computed_again(sim, finished_folder, tmp_path):
    """A chunk whose file is damaged (the last byte of an array flipped, its CRC wrong)
    is computed again on resume, and the results are those of the undamaged sweep."""
    folder = tmp_path / "damaged"
    shutil.copytree(finished_folder, folder)
    helpers.damage_member(folder / "chunks" / "chunk_00001.npz", "metric.")
    result = run_stored(sim, grid(GRID), folder, OPTIONS, resume=True)
    np.testing.assert_array_equal(result.computed, [False] * 4 + [True] * 2)
    assert (folder / "metrics.csv").read_bytes() == (finished_folder / "metrics.csv").read_bytes()


def test_other_keep_options_are_another_sweep(sim, finished_folder):
    options = dataclasses.replace(OPTIONS, keep_every=5)
    with pytest.raises(FolderError, match="holds a different sweep"):
        run_stored(sim, grid(GRID), finished_folder, options, resume=True)


def test_folders_that_cannot_take_a_sweep(sim, finished_folder, tmp_path):
    with pytest.raises(FolderError, match=r"no sweep.json to resume; run with resume=False$"):
        run_stored(sim, grid(GRID), tmp_path, OPTIONS, resume=True)
    options = dataclasses.replace(OPTIONS, chunk_size=2)
    with pytest.raises(FolderError, match=r"chunk_size 2 differs from the resumed sweep's 4"):
        run_stored(sim, grid(GRID), finished_folder, options, resume=True)
    with pytest.raises(FolderError, match=r"is not empty; pass force=True") as error:
        run_stored(sim, grid(GRID), finished_folder, OPTIONS)
    assert error.value.reason == "not_empty"
    with pytest.raises(ValueError, match=r"does not exist; create it first"):
        run_stored(sim, grid(GRID), tmp_path / "missing" / "sweep", OPTIONS)
    with pytest.raises(ValueError, match=r"^skip_chunks: a stored sweep skips"):
        run_stored(sim, grid(GRID), tmp_path / "new", dataclasses.replace(OPTIONS, skip_chunks=[0]))
    with pytest.raises(ValueError, match=r"no sweep.json of a sweep"):
        load_stored(tmp_path)
    assert not (tmp_path / "new").exists()


def test_a_finished_folder_resumes_without_running_and_force_starts_over(
    sim, grid_result, finished_folder, tmp_path
):
    again = run_stored(sim, grid(GRID), finished_folder, OPTIONS, resume=True)
    assert not again.computed.any() and again.compile_seconds == 0
    assert_same_results(again, grid_result)
    folder = tmp_path / "over"
    run_stored(sim, grid(GRID), folder, OPTIONS)
    batch = samples({"gains.kp": [20.0, 30.0, 40.0, 60.0]})  # one chunk: the same program
    over = run_stored(sim, batch, folder, OPTIONS, force=True)
    assert over.computed.all() and sorted(p.name for p in (folder / "chunks").iterdir()) == [
        "chunk_00000.npz"
    ]
    assert load_stored(folder).batch.kind == "samples"
    np.testing.assert_array_equal(load_stored(folder).metrics["iae"], over.metrics["iae"])


# --- the command line ------------------------------------------------------------------


@pytest.fixture(scope="module")
def config_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "paper.toml"
    path.write_text(toml_text(config_data()))
    return path


def cli(config_path, out, *extra):
    grid_args = ["--grid", "kp=20,50,100", "--grid", "gains.kd[1]=0.5:2:2"]
    common = ["--chunk-size", str(CHUNK), "--keep", ",".join(KEEP), "--keep-every"]
    return main(["sweep", str(config_path), *grid_args, "--out", str(out), *common, "10", *extra])


def test_cli_writes_tables_heatmaps_and_summary(config_path, tmp_path, capsys, grid_result):
    out = tmp_path / "run"
    assert cli(config_path, out) == 0
    captured = capsys.readouterr()
    # The progress bar draws on a terminal only (tests/test_cli_progress.py); off one, the
    # compile note stays on stderr and no bar is drawn.
    assert "compiling one program for chunks of 4" in captured.err and "2/2" not in captured.err
    assert "best settling_time" in captured.out and "status: ok 6" in captured.out
    with np.load(out / "metrics.npz") as data:
        for name, values in grid_result.metrics.items():
            np.testing.assert_array_equal(data[name], values)
        np.testing.assert_array_equal(data["gains.kd[1]"], [0.5, 2.0] * 3)
    header = (out / "metrics.csv").read_text().splitlines()[0]
    assert header.startswith("gains.kp,gains.kd[1],settling_time,")
    assert len((out / "metrics.csv").read_text().splitlines()) == 7
    for metric in HEATMAP_METRICS:
        assert (out / f"heatmap_{metric}.png").stat().st_size > 1000
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["status"] == "complete" and manifest["num_chunks"] == 2
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [
        "chunk_00000.npz",
        "chunk_00001.npz",
    ]
    assert cli(config_path, out) == 2  # the folder is not empty: refused without --force
    assert "pass --force" in capsys.readouterr().err


def test_cli_resumes_an_interrupted_sweep(config_path, tmp_path, capsys, monkeypatch, grid_result):
    out = tmp_path / "run"
    write = sweep_store._write_chunk
    calls = []

    def interrupted(folder, chunk, digest):
        calls.append(chunk.index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        write(folder, chunk, digest)

    monkeypatch.setattr(sweep_store, "_write_chunk", interrupted)
    assert cli(config_path, out) == 130
    monkeypatch.setattr(sweep_store, "_write_chunk", write)
    finished = (out / "chunks" / "chunk_00000.npz").read_bytes()
    assert not (out / "chunks" / "chunk_00001.npz").exists()
    assert json.loads((out / "sweep.json").read_text())["status"] == "running"
    capsys.readouterr()

    # Another grid in the same folder: refused, the finished chunk untouched.
    other = ["sweep", str(config_path), "--grid", "kp=1,2", "--out", str(out), "--resume"]
    assert main(other) == 2
    err = capsys.readouterr().err.strip()
    assert "holds a different sweep" in err and len(err.splitlines()) == 1
    assert (out / "chunks" / "chunk_00000.npz").read_bytes() == finished

    assert cli(config_path, out, "--resume") == 0
    assert "resuming: 1 of 2 chunks already done" in capsys.readouterr().err
    assert (out / "chunks" / "chunk_00000.npz").read_bytes() == finished
    with np.load(out / "metrics.npz") as data:
        for name, values in grid_result.metrics.items():
            np.testing.assert_array_equal(data[name], values)


def test_cli_samples_file(config_path, tmp_path, capsys):
    table = tmp_path / "samples.csv"
    table.write_text("kp,geometry.proximal_length\n50,0.4\n30,0.42\n80,0.44\n50,0.38\n50,0.4\n")
    out = tmp_path / "samples"
    args = ["--samples", str(table), "--out", str(out), "--chunk-size", "4"]
    keep = ["--keep", "theta", "--keep-every", "10", "--best", "iae"]
    assert main(["sweep", str(config_path), *args, *keep]) == 0
    assert "best iae" in capsys.readouterr().out
    with np.load(out / "metrics.npz") as data:
        reference = expected(proximal=0.42, kp=(30.0,) * 3)
        np.testing.assert_allclose(data["iae"][1], reference["iae"], rtol=RTOL)
    assert not list(out.glob("heatmap_*.png"))  # samples: no grid to draw


@pytest.mark.parametrize(
    "grid_arg, message",
    [
        ("kq=1,2", "unknown leaf 'kq'"),
        ("kp=1:2:0", "empty grid"),
        ("kp=1:2", "expected NAME=START:STOP:COUNT"),
        ("kp=0:2:3:log", "log axis needs start and stop > 0"),
        ("kp=1,nan", "not finite"),
    ],
)
def test_cli_bad_grids_exit_2_with_one_line(config_path, tmp_path, capsys, grid_arg, message):
    out = tmp_path / "bad"
    assert main(["sweep", str(config_path), "--grid", grid_arg, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not out.exists()
