"""Tests of `rrr3jax report` (`rrr3jax.viz.report`): the key numbers of a result against
closed forms, the controller targets as the controller saw them, the figures and
summary.md written (one trajectory or a batch), and bad input gives exit code 2."""

import copy
import functools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import canonical_path
from PIL import Image

from rrr3jax.cli import main
from rrr3jax.io.results import save_npz, trajectory_arrays
from rrr3jax.kinematics import inverse_kinematics
from rrr3jax.robots.config import config_from_dict, config_to_dict, load_config
from rrr3jax.simulation import Simulation, Trajectory, simulate
from rrr3jax.viz.report import find_events, load_result, summary_numbers

FIGURES = (
    "joint_angles",
    "joint_rates",
    "joint_torques",
    "platform_wrench",
    "pose",
    "energy",
    "margins",
    "closure",
)
DT, N, TAU, STEP = 0.001, 501, 0.05, 0.2  # samples, time constant [s], joint step [rad]
HOME = np.array([0.75, 0.4330127, 0.0])


@functools.cache
def _canonical():
    return load_config(canonical_path(), dtype=jnp.float64)


def _config(**sections) -> dict:
    data = copy.deepcopy(config_to_dict(_canonical()))
    data.update(sections)
    return data


def _save(path, arrays: dict, config: dict):
    trajectory = Trajectory(**{k: np.asarray(v) for k, v in arrays.items()}, final_state=None)
    save_npz(path, trajectory, dict(config=config, model=config["model"]["kind"], source="test"))
    return path


def _response():
    """A synthetic 0.5 s response with closed-form numbers: joint 1 approaches its
    target r1 as `r1 - STEP exp(-t / TAU)` (2% settling at TAU ln 50), tau2 = 2 sin(2 pi t)
    (peak 2 N m at 0.25 s), `E - E0 - W = 1e-7 (t / 0.5)^2` (largest 1e-7 J at the end),
    type I margin `0.5 - 0.4 sin(2 pi t)` (0.1 at 0.25 s), type II `0.3 + (t - 0.4)^2`
    (0.3 at 0.4 s); chain 2 changes working mode at 0.1 s, the assembly mode flips at 0.2 s."""
    t = np.arange(N) * DT
    target = np.array([1.0, 3.5, -0.7])
    theta = np.tile(target, (N, 1))
    theta[:, 0] -= STEP * np.exp(-t / TAU)
    tau = np.zeros((N, 3))
    tau[:, 1] = 2.0 * np.sin(2 * np.pi * t)
    work = 0.3 * t
    modes = np.ones((N, 3))
    modes[100:, 1] = -1.0
    sign = np.ones(N)
    sign[200:] = -1.0
    z3 = np.zeros((N, 3))
    arrays = dict(
        t=t,
        theta=theta,
        theta_rate=z3,
        pose=np.tile(HOME, (N, 1)),
        pose_rate=z3,
        tau=tau,
        platform_wrench=z3,
        energy=1.0 + work + 1e-7 * (t / 0.5) ** 2,
        work=work,
        type_i_margin=0.5 - 0.4 * np.sin(2 * np.pi * t),
        type_ii_margin=0.3 + (t - 0.4) ** 2,
        working_modes=modes,
        assembly_sign=sign,
        closure=np.full(N, 1e-15),
        status=np.zeros(N, np.int32),
    )
    return arrays, target


def test_summary_numbers_match_closed_forms(tmp_path):
    arrays, target = _response()
    controller = dict(kind="pd", kp=[1.0] * 3, kd=[0.1] * 3, target_joints=target.tolist())
    path = _save(tmp_path / "step.npz", arrays, _config(controller=controller))
    n = summary_numbers(load_result(path))
    r = n["response"]
    assert r["settling_time"] == pytest.approx(TAU * np.log(50), abs=DT)  # within a sample
    np.testing.assert_allclose(r["joint_error"], [STEP * np.exp(-0.5 / TAU), 0, 0], atol=1e-15)
    assert r["pose_error"] is None and not r["moving"]
    np.testing.assert_allclose(n["peak_torque"], [0.0, 2.0, 0.0], atol=1e-12)
    assert n["peak_torque_time"] == pytest.approx(0.25, abs=1e-12)
    assert n["energy_drift"] == pytest.approx(1e-7, rel=1e-6)  # rounding of E, W ~ 1e-16
    assert n["min_type_i"] == pytest.approx((0.1, 0.25), abs=1e-12)
    assert n["min_type_ii"] == pytest.approx((0.3, 0.4), abs=1e-12)
    assert n["status"] == "ok" and n["stop_time"] is None
    assert [e.kind for e in n["events"]] == ["type I", "type II"]
    assert [e.time for e in n["events"]] == pytest.approx([0.1, 0.2], abs=1e-12)

    out = tmp_path / "report"
    assert main(["report", str(path), "--out", str(out)]) == 0
    summary = (out / "summary.md").read_text()
    for text in (
        f"| settling time (2% band) | {TAU * np.log(50):.3g} s |",
        f"max \\|e\\| = {STEP * np.exp(-0.5 / TAU):.3g} rad",
        "| peak torque \\|tau_i\\| | 0, 2, 0 N m (largest at t = 0.25 s) |",
        "| energy drift max \\|E - E0 - W\\| | 1e-07 J (max \\|W\\| = 0.15 J) |",
        "| smallest type I margin | 0.1 at t = 0.25 s |",
        "| smallest type II margin | 0.3 at t = 0.4 s |",
        "- t = 0.1 s: type I singularity crossed: chain 2 +1 -> -1",
        "- t = 0.2 s: type II singularity crossed: assembly mode +1 -> -1",
        "| status | ok |",
    ):
        assert text in summary, text
    for name in FIGURES:
        with Image.open(out / f"{name}.png") as png:
            assert png.size[0] >= 600 and png.size[1] >= 300
        assert f"({name}.png)" in summary


def test_pose_target_and_circle_are_the_controllers(tmp_path):
    arrays, _ = _response()
    goal, offset = np.array([0.8, 0.45, 0.05]), np.array([1e-3, -2e-3, 3e-3])
    arrays["pose"][-1] = goal + offset
    pd = dict(kind="pd", kp=[1.0] * 3, kd=[0.1] * 3)
    path = _save(
        tmp_path / "pose.npz", arrays, _config(controller=dict(pd, target_pose=goal.tolist()))
    )
    r = summary_numbers(load_result(path))["response"]
    np.testing.assert_allclose(r["pose_error"], -offset, atol=1e-15)
    geometry = _canonical().params.geometry
    ik = np.asarray(inverse_kinematics(geometry, jnp.asarray(goal)).theta)
    np.testing.assert_allclose(r["targets"]["theta"][-1], ik, atol=1e-9)  # assembly vs IK
    np.testing.assert_allclose(r["joint_error"], ik - arrays["theta"][-1], atol=1e-9)

    # a circle: the platform exactly on it has no pose error, and settling does not apply
    center, radius, period = np.array([0.75, 0.45]), 0.05, 0.4
    angle = 2 * np.pi * arrays["t"] / period
    arrays["pose"] = np.stack(
        [center[0] + radius * np.cos(angle), center[1] + radius * np.sin(angle), np.zeros(N)], 1
    )
    circle = dict(kind="circle", center=center.tolist(), radius=radius, period=period)
    path = _save(tmp_path / "circle.npz", arrays, _config(controller=dict(pd, trajectory=circle)))
    n = summary_numbers(load_result(path))
    np.testing.assert_allclose(n["response"]["pose_error"], 0.0, atol=1e-12)
    np.testing.assert_allclose(n["response"]["targets"]["pose"], arrays["pose"], atol=1e-12)
    assert n["response"]["moving"]


def test_simulated_paper_model_result_end_to_end(tmp_path, capsys):
    """A 0.05 s run of the paper model under PD stepping joint 1 by 0.005 rad, saved by
    the CLI: absolute angles and poses, as for the full model."""
    data = _config(
        model=dict(kind="paper", reading="eq31", linearization_pose=HOME.tolist()),
        controller=dict(kind="pd", kp=[0.01] * 3, kd=[0.1] * 3, joint_step=[0.005, 0, 0]),
        simulation=dict(duration=0.05, dt=0.001, integrator="rk4", save_every=1),
    )
    config = config_from_dict(data)
    arrays = trajectory_arrays(
        jax.block_until_ready(simulate(Simulation.from_config(config, jnp.float64)))
    )
    path = _save(tmp_path / "paper.npz", arrays, data)
    result = load_result(path)
    home_theta = np.asarray(inverse_kinematics(config.params.geometry, jnp.asarray(HOME)).theta)
    np.testing.assert_allclose(result.arrays["pose"][0], HOME, atol=1e-15)
    np.testing.assert_allclose(result.arrays["theta"][0], home_theta, atol=1e-15)
    n = summary_numbers(result)
    # the target is 0.005 rad from the start
    np.testing.assert_allclose(
        n["response"]["joint_error"],
        arrays["theta"][0] + [0.005, 0, 0] - arrays["theta"][-1],
        atol=1e-15,
    )
    drift = np.max(np.abs(arrays["energy"] - arrays["energy"][0] - arrays["work"]))
    out = tmp_path / "report"
    assert main(["report", str(path), "--out", str(out)]) == 0
    assert "wrote 9 files" in capsys.readouterr().out
    summary = (out / "summary.md").read_text()
    assert f"| energy drift max \\|E - E0 - W\\| | {drift:.3g} J" in summary
    assert "model paper (eq31); controller pd" in summary
    assert all((out / f"{name}.png").stat().st_size > 10_000 for name in FIGURES)


def _batch(tmp_path, size=3):
    arrays, target = _response()
    controller = dict(kind="pd", kp=[1.0] * 3, kd=[0.1] * 3, target_joints=target.tolist())
    batch = {k: np.stack([v] * size) for k, v in arrays.items()}
    batch["status"][1, 300:] = 2  # element 1 stops at 0.3 s at a type II singularity
    return _save(tmp_path / "batch.npz", batch, _config(controller=controller))


def test_batched_result_grid_and_element(tmp_path, capsys):
    path = _batch(tmp_path)
    result = load_result(path)
    assert result.batch_size == 3
    assert [e.kind for e in find_events(result.element(1).arrays)] == ["type I", "type II", "stop"]
    out = tmp_path / "grid"
    assert main(["report", str(path), "--out", str(out), "--grid"]) == 0
    summary = (out / "summary.md").read_text()
    rows = [line for line in summary.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [row.split(" | ")[0] for row in rows] == ["| 0", "| 1", "| 2"]
    assert "type II singularity (from t = 0.3 s)" in rows[1]
    assert "- element 1: t = 0.3 s: stopped: type II singularity" in summary
    assert all((out / f"{name}.png").is_file() for name in FIGURES)
    one = tmp_path / "one"
    assert main(["report", str(path), "--out", str(one), "--element", "2"]) == 0
    assert "element 2, 0.5 s, 501 samples." in (one / "summary.md").read_text()


def _error(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and expected in err, err


def test_bad_input_gives_one_line_and_exit_2(tmp_path, capsys):
    path = _batch(tmp_path)
    out = str(tmp_path / "out")
    _error(capsys, ["report", str(path), "--out", out], "--element K")
    _error(capsys, ["report", str(path), "--out", out, "--element", "3"], "out of range")
    _error(
        capsys,
        ["report", str(path), "--out", str(tmp_path / "no" / "out"), "--grid"],
        "does not exist",
    )
    (tmp_path / "file").write_text("x")
    _error(capsys, ["report", str(path), "--out", str(tmp_path / "file"), "--grid"], "not a folder")
    full = tmp_path / "full"
    full.mkdir()
    (full / "old.png").write_text("x")
    _error(capsys, ["report", str(path), "--out", str(full), "--grid"], "pass --force")
    assert main(["report", str(path), "--out", str(full), "--grid", "--force"]) == 0
    arrays, _ = _response()
    meta = json.dumps(dict(format="rrr3jax-trajectory", format_version=1))
    np.savez(tmp_path / "bare.npz", **arrays, metadata=np.array(meta))
    _error(capsys, ["report", str(tmp_path / "bare.npz"), "--out", out], "no robot config")
    short = dict(arrays, pose=arrays["pose"][:10])
    _save(tmp_path / "short.npz", short, _config())
    _error(capsys, ["report", str(tmp_path / "short.npz"), "--out", out], "pose has shape (10, 3)")
    np.save(tmp_path / "array.npy", np.zeros(3))
    _error(capsys, ["report", str(tmp_path / "array.npy"), "--out", out], "not")
    assert not (tmp_path / "out").exists()


def test_a_format_1_paper_model_result_loads_as_absolute_angles(tmp_path):
    """`tests/data/paper-v1.npz`, written by the format-1 CLI (the paper model linearized
    at (0.76, 0.44, 0.02) but started at home, PD to target_joints = (0.005, 0, -0.003)
    read as deviations), loads as the same run simulated now with the absolute target
    `theta0 + (0.005, 0, -0.003)`: angles, poses and energy to 1e-12, the metadata's
    target made absolute, and `rrr3jax report` reads it."""
    path = Path(__file__).parent / "data" / "paper-v1.npz"
    assert json.loads(str(np.load(path)["metadata"]))["format_version"] == 1
    result = load_result(path)
    assert result.metadata["format_version"] == 2
    pose0 = [0.76, 0.44, 0.02]
    geometry = result.config.params.geometry
    theta0 = np.asarray(inverse_kinematics(geometry, jnp.asarray(pose0)).theta)
    target = theta0 + [0.005, 0.0, -0.003]
    np.testing.assert_allclose(result.config.controller.target_joints, target, atol=1e-15)
    data = _config(
        model=dict(kind="paper", reading="eq31", linearization_pose=pose0),
        controller=dict(
            kind="pd", kp=[2.0, 3.0, 4.0], kd=[0.2, 0.3, 0.4], target_joints=target.tolist()
        ),
        simulation=dict(duration=0.05, dt=0.001, integrator="rk4", save_every=5),
    )
    now = trajectory_arrays(simulate(Simulation.from_config(config_from_dict(data), jnp.float64)))
    for name in ("theta", "pose", "energy", "tau", "theta_rate", "work"):
        np.testing.assert_allclose(result.arrays[name], now[name], rtol=0, atol=1e-12)
    assert np.max(np.abs(result.arrays["theta"][0] - theta0)) > 0.01  # not started at X0
    out = tmp_path / "report"
    assert main(["report", str(path), "--out", str(out)]) == 0
