"""`rrr3jax.sweep` and `rrr3jax sweep`, checked against an independent recursion.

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

import helpers
import jax.numpy as jnp
import numpy as np
import pytest

import rrr3jax.cli.sweep as cli_sweep
from rrr3jax import kinematics
from rrr3jax.batches import grid, samples
from rrr3jax.cli import main
from rrr3jax.config import config_from_dict
from rrr3jax.leaves import leaf_names, resolve
from rrr3jax.problem import build_problem
from rrr3jax.sweep import plan, sweep

DT, STEPS = 0.002, 200  # 0.4 s
TARGET = [0.76, 0.44, 0.01]
KEEP, KEEP_EVERY, CHUNK = ("theta",), 10, 4
GRID = {"gains.kp": [20.0, 50.0, 100.0], "gains.kd[1]": [0.5, 2.0]}  # nominal kd = 1
# The NumPy recursion and XLA round differently; the stable 200-step loop keeps the
# difference near 1e-15 relative, so 1e-10 leaves room and would catch any real error.
RTOL = 1e-10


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
def problem():
    return build_problem(config_from_dict(config_data()), jnp.float64)


def run(problem, batch, **kw):
    return sweep(problem, batch, chunk_size=CHUNK, keep=KEEP, keep_every=KEEP_EVERY, **kw)


@pytest.fixture(scope="module")
def grid_result(problem):
    return run(problem, grid(GRID))


def expected(proximal=0.4, rotor=(0.1, 0.1, 0.1), kp=(50.0,) * 3, kd=(1.0,) * 3) -> dict:
    """The NumPy recursion of one element: metrics and the decimated joint angles."""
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
        theta=qs[::KEEP_EVERY],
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


def test_other_leaves_reuse_the_program_and_refresh_the_joint_target(problem, grid_result):
    """Sweeping the geometry recomputes `PoseSetpoint.theta` for each element."""
    lengths = [0.38, 0.4, 0.42, 0.44, 0.4]
    rotors = [0.1, 0.2, 0.1, 0.05, 0.1]
    gains = [50.0, 50.0, 30.0, 80.0, 50.0]
    batch = samples({"geometry.proximal_length": lengths, "inertia.rotor[2]": rotors, "kp": gains})
    assert plan(problem, batch, chunk_size=CHUNK).refresh
    r = run(problem, batch)
    assert r.traces == 0  # same structure and chunk size as `grid_result`: reused
    for k in range(batch.size):
        reference = expected(lengths[k], (0.1, 0.1, rotors[k]), (gains[k],) * 3)
        check(r, k, reference)


def test_skipped_chunks_and_callbacks(problem, grid_result):
    chunks = []
    r = run(problem, grid(GRID), skip_chunks={0}, on_chunk=chunks.append)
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
        (lambda: grid({"kq": [1.0]}), r"unknown sweep leaf 'kq'.*valid names are geometry.base"),
        (lambda: grid({"gains.kp[3]": [1.0]}), r"index \[3\] out of range"),
        (lambda: grid({"kp": [[1.0, 2.0]]}), r"a number or of shape \(3,\)"),
        (lambda: grid({"kp": [1.0], "gains.kp": [2.0]}), r"swept twice"),
        (lambda: grid({"kp": []}), r"empty grid axis"),
        (lambda: grid({"kp": [1.0, np.inf]}), r"not finite"),
        (lambda: samples({"kp": [1.0, 2.0], "kd": [1.0]}), r"unequal length"),
    ],
)
def test_bad_batches_are_refused_before_anything_runs(problem, batch, pattern):
    with pytest.raises(ValueError, match=pattern):
        plan(problem, batch())


def test_memory_limits_are_checked(problem):
    batch = grid({"kp": [1.0, 2.0]})
    with pytest.raises(ValueError, match="even at chunk size 1"):
        plan(problem, batch, memory_limit=1000)
    with pytest.raises(ValueError, match=r"use chunk_size <= \d+"):
        plan(problem, grid({"kp": np.ones(64)}), chunk_size=64, memory_limit=2**20)
    with pytest.raises(ValueError, match="keep: unknown fields"):
        plan(problem, batch, keep=("angles",))


def test_names_resolve_by_suffix_prefix_and_index(problem):
    assert resolve(problem, "kp").name == "gains.kp"
    assert resolve(problem, "params.inertia.platform_mass").shape == ()
    assert resolve(problem, "geometry.base[2, 1]").name == "geometry.base[2,1]"
    assert resolve(problem, "geometry.base[2]").shape == (2,)
    assert {"reference.pose_target", "initial_pose", "gravity"} <= set(leaf_names(problem))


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
    for metric in cli_sweep.HEATMAP_METRICS:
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
    write = cli_sweep._write_chunk
    calls = []

    def interrupted(folder, chunk, digest):
        calls.append(chunk.index)
        if len(calls) == 2:
            raise KeyboardInterrupt
        write(folder, chunk, digest)

    monkeypatch.setattr(cli_sweep, "_write_chunk", interrupted)
    assert cli(config_path, out) == 130
    monkeypatch.setattr(cli_sweep, "_write_chunk", write)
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
        ("kq=1,2", "unknown sweep leaf 'kq'"),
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
