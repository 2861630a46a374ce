"""Tests of `rrr3jax animate` (`rrr3jax.viz.animation`): every frame draws the kinematics of
its saved state, frames are spread as planned, events are marked where they happen,
the GIF has the planned frames, and bad input gives one line and exit code 2."""

import copy
import functools
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import canonical_path
from PIL import Image

from rrr3jax.cli import animate as animate_cli
from rrr3jax.cli import main
from rrr3jax.io.results import save_npz, trajectory_arrays
from rrr3jax.kinematics import inverse_kinematics, joint_positions
from rrr3jax.robots.config import config_from_dict, config_to_dict, load_config
from rrr3jax.simulation import Simulation, Trajectory, simulate
from rrr3jax.viz import animation
from rrr3jax.viz.report import load_result

TOL = 1e-12  # drawn coordinates are the kinematics copied into artists [m]


@functools.cache
def _canonical():
    return load_config(canonical_path(), dtype=jnp.float64)


def _config_dict(**sections) -> dict:
    data = copy.deepcopy(config_to_dict(_canonical()))
    for name, table in sections.items():
        data[name] = table
    return data


def _save(path, arrays: dict, config: dict) -> None:
    trajectory = Trajectory(**{k: np.asarray(v) for k, v in arrays.items()}, final_state=None)
    save_npz(path, trajectory, dict(config=config, model=config["model"]["kind"]))


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """canonical-1 falling for 0.05 s (51 samples), as `rrr3jax simulate` saves it."""
    data = _config_dict()
    data["simulation"] = dict(duration=0.05, dt=0.001, integrator="rk4", save_every=1)
    sim = Simulation.from_config(config_from_dict(data), jnp.float64)
    arrays = trajectory_arrays(jax.block_until_ready(simulate(sim)))
    path = tmp_path_factory.mktemp("animate") / "fall.npz"
    _save(path, arrays, data)
    return path, arrays, data


def _synthetic(n=21, dt=0.01):
    """A platform sliding 5 cm to the right with its IK angles; the working mode of chain
    3 flips at sample 7 and the assembly sign at sample 12 (as if crossing), the model
    stops at sample 16."""
    t = np.arange(n) * dt
    pose = np.tile([0.75, 0.4330127, 0.0], (n, 1))
    pose[:, 0] += np.linspace(0.0, 0.05, n)
    ik = jax.jit(jax.vmap(inverse_kinematics, (None, 0)))
    theta = np.asarray(ik(_canonical().params.geometry, pose).theta)
    modes = np.ones((n, 3))
    modes[7:, 2] = -1.0
    sign = np.ones(n)
    sign[12:] = -1.0
    status = np.zeros(n, np.int32)
    status[16:] = 1
    z3, z = np.zeros((n, 3)), np.zeros(n)
    return dict(
        t=t,
        theta=theta,
        theta_rate=z3,
        pose=pose,
        pose_rate=z3,
        tau=z3,
        platform_wrench=z3,
        energy=z,
        work=z,
        type_i_margin=np.full(n, 0.5),
        type_ii_margin=np.full(n, 0.4),
        working_modes=modes,
        assembly_sign=sign,
        closure=z,
        status=status,
    )


def _check_frame(movie, frame, geometry, pose, theta, panel=0):
    """The artists of `frame` against `joint_positions` of the state it shows."""
    i = movie.sample_index(frame, panel)
    drawn = movie.line_data(frame, panel)
    a, b, c = (np.asarray(x) for x in joint_positions(geometry, pose[i], theta[i]))
    np.testing.assert_allclose(drawn["proximal"], np.stack([a, b], 1), atol=TOL)
    np.testing.assert_allclose(drawn["distal"], np.stack([b, c], 1), atol=TOL)
    np.testing.assert_allclose(drawn["platform"], c, atol=TOL)
    np.testing.assert_allclose(drawn["elbows"], b, atol=TOL)
    np.testing.assert_allclose(drawn["platform_joints"], c, atol=TOL)
    np.testing.assert_allclose(drawn["centroid"], pose[i : i + 1, :2], atol=TOL)
    np.testing.assert_allclose(drawn["trace"], pose[: i + 1, :2], atol=TOL)
    return drawn


def _lengths(segments):
    """Lengths (3,) of three drawn segments (3, 2, 2)."""
    return np.linalg.norm(segments[:, 1] - segments[:, 0], axis=-1)


def test_every_frame_draws_the_kinematics_of_its_saved_state(simulated):
    path, arrays, _ = simulated
    result = load_result(path)
    geometry = result.config.params.geometry
    movie = animation.RobotAnimation(result, [0], fps=25, speed=0.01, max_frames=20, dpi=20)
    assert movie.frame_count == 20
    for frame in range(movie.frame_count):
        drawn = _check_frame(movie, frame, geometry, arrays["pose"], arrays["theta"])
        # independent of the kinematics module: links have their lengths (closure < 1e-9 m)
        np.testing.assert_allclose(_lengths(drawn["proximal"]), geometry.proximal_length, atol=1e-9)
        np.testing.assert_allclose(_lengths(drawn["distal"]), geometry.distal_length, atol=1e-9)
    # frames are the samples nearest to evenly spread times, first and last included
    shown = [movie.sample_index(f) for f in range(movie.frame_count)]
    expected = np.abs(arrays["t"][None, :] - movie.plan.times[:, None]).argmin(1)
    np.testing.assert_array_equal(shown, expected)
    assert shown[0] == 0 and shown[-1] == len(arrays["t"]) - 1


def test_batch_element_and_grid_draw_their_own_state(simulated, tmp_path):
    path, arrays, data = simulated
    reverse = {k: (v if k == "t" else v[::-1]) for k, v in arrays.items()}
    batch = {k: np.stack([arrays[k], reverse[k]]) for k in arrays}
    _save(tmp_path / "batch.npz", batch, data)
    result = load_result(tmp_path / "batch.npz")
    assert result.batch_size == 2
    geometry = result.config.params.geometry
    one = animation.RobotAnimation(result, [1], fps=25, speed=0.01, max_frames=5, dpi=20)
    grid = animation.RobotAnimation(result, [0, 1], fps=25, speed=0.01, max_frames=5, dpi=20)
    for frame in (0, 2, 4):
        _check_frame(one, frame, geometry, reverse["pose"], reverse["theta"])
        _check_frame(grid, frame, geometry, arrays["pose"], arrays["theta"], panel=0)
        _check_frame(grid, frame, geometry, reverse["pose"], reverse["theta"], panel=1)


def test_a_format_1_paper_model_result_is_drawn_at_linearization_plus_deviation(tmp_path):
    """Format 1 saved the paper model's deviations from its linearization configuration:
    zero deviations are drawn at that configuration."""
    arrays = _synthetic()
    x0 = np.array([0.75, 0.40, 0.05])
    data = _config_dict(model=dict(kind="paper", reading="eq31", linearization_pose=x0.tolist()))
    deviation = {**arrays, "theta": arrays["theta"] * 0.0, "pose": arrays["pose"] * 0.0}
    _save(tmp_path / "paper.npz", deviation, data)
    with np.load(tmp_path / "paper.npz") as saved:  # as format 1 wrote it
        files = {name: saved[name] for name in saved.files}
    metadata = json.loads(str(files["metadata"]))
    files["metadata"] = np.array(json.dumps(dict(metadata, format_version=1)))
    np.savez(tmp_path / "paper.npz", **files)
    result = load_result(tmp_path / "paper.npz")
    movie = animation.RobotAnimation(result, [0], fps=25, speed=0.1, max_frames=3, dpi=20)
    geometry = result.config.params.geometry
    theta0 = np.asarray(inverse_kinematics(geometry, jnp.asarray(x0)).theta)
    n = len(arrays["t"])
    drawn = _check_frame(movie, 1, geometry, np.tile(x0, (n, 1)), np.tile(theta0, (n, 1)))
    # at zero deviation the linearization configuration is drawn, and its chains close
    np.testing.assert_allclose(_lengths(drawn["distal"]), geometry.distal_length, atol=1e-9)


def test_plan_frames_spreads_frames_in_real_time():
    ten_seconds = np.linspace(0.0, 10.0, 10001)
    plan = animation.plan_frames(ten_seconds, fps=25, speed=1.0, max_frames=250)
    assert len(plan.times) == 250  # 251 wanted at 25 fps: capped, played a little slower
    assert plan.interval == pytest.approx(10.0 / 249, rel=1e-12)  # still real time
    plan = animation.plan_frames(ten_seconds[:1001], fps=25, speed=0.25, max_frames=250)
    assert len(plan.times) == 101 and plan.interval == pytest.approx(0.04, rel=1e-12)
    np.testing.assert_allclose(plan.times, np.linspace(0.0, 1.0, 101), atol=1e-15)
    assert len(animation.plan_frames(ten_seconds[:11], 25, 0.01, 250).times) == 11  # N caps


def test_events_flash_and_stay_marked_where_they_happened(tmp_path):
    arrays = _synthetic()
    _save(tmp_path / "events.npz", arrays, _config_dict())
    result = load_result(tmp_path / "events.npz")
    # 21 samples at 0.01 s shown in 5 frames: the events fall between frame times
    movie = animation.RobotAnimation(result, [0], fps=25, speed=0.01, max_frames=5, dpi=20)
    panel = movie.panels[0]
    assert [(e.index, e.kind) for e in panel.events] == [
        (7, "type I"),
        (12, "type II"),
        (16, "stop"),
    ]
    shown = [movie.sample_index(f) for f in range(movie.frame_count)]
    assert shown == [0, 5, 7, 12, 20]  # nearest: 0, 5, 10, 15, 20; the last frame stays last
    pose = arrays["pose"]
    for frame, marked in enumerate(([], [], [7], [7, 12], [7, 12, 16])):
        drawn = movie.line_data(frame)
        got = np.concatenate([drawn[f"markers {k}"] for k in ("type I", "type II", "stop")])
        np.testing.assert_allclose(got, pose[marked, :2].reshape(-1, 2), atol=TOL)
    movie.draw(2)
    assert "type I singularity crossed: chain 3 +1 -> -1" in panel.flash.get_text()
    assert panel.ax.get_facecolor()[:3] != (1.0, 1.0, 1.0)
    assert f"{arrays['theta'][7, 0]:+.3f}" in movie.state_text.get_text()
    assert "t = 0.070 s" in movie.time_text.get_text()
    movie.draw(4)
    assert "stopped: type I singularity" in movie.time_text.get_text()
    movie.draw(1)
    assert panel.flash.get_text() == "" and panel.ax.get_facecolor()[:3] == (1.0, 1.0, 1.0)


def test_cli_writes_a_gif_with_the_planned_frames(simulated, tmp_path, capsys):
    path, _, _ = simulated
    out = tmp_path / "robot.gif"
    argv = [
        "animate",
        str(path),
        "--out",
        str(out),
        "--speed",
        "0.01",
        "--max-frames",
        "6",
        "--dpi",
        "30",
    ]
    assert main(argv) == 0
    with Image.open(out) as gif:
        assert gif.n_frames == 6
        assert gif.size == (180, 198)  # 6 x 6.6 in at 30 dpi
        assert gif.info["duration"] == pytest.approx(0.05 / 5 / 0.01 * 1000, abs=10)  # GIF: 10 ms
    assert "6 frames" in capsys.readouterr().out
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask  # not mkstemp's 0600
    assert main(argv) == 2  # exists, no --force
    assert "exists; pass --force" in capsys.readouterr().err
    assert main([*argv, "--force"]) == 0


def test_parser_defaults_are_the_library_defaults():
    assert (animate_cli.DEFAULT_FPS, animate_cli.DEFAULT_MAX_FRAMES, animate_cli.DEFAULT_DPI) == (
        animation.DEFAULT_FPS,
        animation.DEFAULT_MAX_FRAMES,
        animation.DEFAULT_DPI,
    )


def _error(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and expected in err, err


def test_bad_input_gives_one_line_and_exit_2(simulated, tmp_path, capsys):
    path, arrays, data = simulated
    out = str(tmp_path / "a.gif")
    text = tmp_path / "notes.npz"
    text.write_text("not an npz")
    _error(capsys, ["animate", str(text), "--out", out], "not an npz archive")
    np.savez(tmp_path / "plain.npz", t=np.zeros(3))
    _error(capsys, ["animate", str(tmp_path / "plain.npz"), "--out", out], "not an rrr3jax result")
    partial = copy.deepcopy(arrays)
    del partial["closure"]
    meta = json.dumps(dict(config=data, format="rrr3jax-trajectory", format_version=1))
    np.savez(tmp_path / "partial.npz", **partial, metadata=np.array(meta))
    _error(
        capsys, ["animate", str(tmp_path / "partial.npz"), "--out", out], "missing fields closure"
    )
    _error(capsys, ["animate", str(tmp_path / "absent.npz"), "--out", out], "no such file")
    _error(capsys, ["animate", str(path), "--out", out, "--element", "1"], "out of range")
    _error(capsys, ["animate", str(path), "--out", str(tmp_path / "no/a.gif")], "does not exist")
    _error(capsys, ["animate", str(path), "--out", str(tmp_path / "a.avi")], "unknown animation")
    _error(capsys, ["animate", str(path), "--out", out, "--fps", "0"], "--fps")
    _error(capsys, ["animate", str(path), "--out", out, "--max-frames", "0"], "--max-frames")
    batch = {k: np.stack([v, v, v]) for k, v in arrays.items()}
    _save(tmp_path / "batch.npz", batch, data)
    _error(capsys, ["animate", str(tmp_path / "batch.npz"), "--out", out], "--element K")
    _error(
        capsys, ["animate", str(tmp_path / "batch.npz"), "--out", out, "--element", "3"], "0 to 2"
    )
    if not animation.mpl_animation.writers.is_available("ffmpeg"):
        _error(capsys, ["animate", str(path), "--out", str(tmp_path / "a.mp4")], "needs ffmpeg")
    assert not (tmp_path / "a.gif").exists()
