"""Identification of the inertial parameters (`rrr3jax.identification`).

The data (`tests/data/identify_reference.csv`) come from the independent SciPy
model (`reference_model.py`) simulating the robot of `identify_truth.toml`,
whose inertias differ from canonical-1's; canonical-1 is the prior. The true
base parameters follow from the truth's inertia through `bodies.chain_inertia`'s
formulas; the estimators see only the CSV.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import canonical_path

from rrr3jax.cli import main
from rrr3jax.dynamics.base import Observation
from rrr3jax.identification import (
    DataError,
    IdentifyOptions,
    Measurements,
    Noise,
    identify,
    linear_parameters,
    prepare,
    read_measurements,
    regressor,
    write_measurements,
)
from rrr3jax.identification.equation_error import torques
from rrr3jax.identification.least_squares import least_squares, regressor_of
from rrr3jax.identification.study import STUDY_OPTIONS, noise_study
from rrr3jax.robots.config import load_config
from rrr3jax.simulation import Simulation, simulate

DATA = Path(__file__).parent / "data"
REFERENCE_CSV = DATA / "identify_reference.csv"


@pytest.fixture(scope="module")
def prior():
    return load_config(canonical_path())


@functools.cache
def prior_sim() -> Simulation:
    """canonical-1, the prior of every estimate (shared, so compiled functions are too)."""
    return Simulation.from_config(load_config(canonical_path()))


@pytest.fixture(scope="module")
def truth():
    return load_config(DATA / "identify_truth.toml").params


@pytest.fixture(scope="module")
def measured() -> Measurements:
    return read_measurements(REFERENCE_CSV)


N = 301  # samples every test uses, so that compiled functions are shared


@pytest.fixture(scope="module")
def samples(measured):
    sim = prior_sim()
    return sim.model, prepare(sim.model, sim.params, _short(measured, N), sim.initial.pose)


def _short(data: Measurements, n: int = N, drop_acceleration=False) -> Measurements:
    cut = {k: (None if v is None else v[:n]) for k, v in data._asdict().items()}
    if drop_acceleration:
        cut["theta_accel"] = None
    return Measurements(**cut)


def _relative(estimate, true):
    return np.max(np.abs(np.asarray(estimate) - true) / np.abs(true))


def test_regressor_times_linear_parameters_is_the_inverse_dynamics(samples, truth, measured):
    model, s = samples
    y = regressor_of(model, truth, s).reshape(N, 3, -1)
    pi = np.asarray(linear_parameters(model, truth))
    torque = jax.jit(torques)(model, truth, s)
    # Y pi is the model's own inverse dynamics to round-off (the dynamics is linear in pi)...
    np.testing.assert_allclose(y @ pi, torque, rtol=0, atol=1e-10)
    # ...and the SciPy model's torques, which made the motion, to its integration accuracy.
    np.testing.assert_allclose(y @ pi, measured.tau[:N], rtol=0, atol=1e-8)
    # One sample through `regressor` directly (the stacked form is its vmap).
    first = Observation(*(x[0] for x in s.observation))
    np.testing.assert_allclose(regressor(model, truth, first, s.theta_accel[0]), y[0], atol=1e-12)


def test_least_squares_recovers_base_parameters_and_rank(samples, truth):
    model, s = samples
    result = least_squares(model, truth, s)
    report = result.identifiability
    assert report.rank == 16 and len(report.names) == 17
    true_base = report.base(np.asarray(linear_parameters(model, truth)))
    assert _relative(result.base, true_base) < 1e-6
    # The one unidentifiable direction is the platform mass lumped a third at each C_i:
    # per chain (a, b, f1, f2) change by -(l1^2, l2^2, l1, l2), I_p by sum |c_i|^2, m_p by 3.
    g = truth.geometry
    l1, l2 = np.asarray(g.proximal_length), np.asarray(g.distal_length)
    lumped = np.concatenate(
        [-(l1**2), -(l2**2), -l1, -l2, [np.sum(np.asarray(g.platform) ** 2)], np.zeros(3), [3.0]]
    )
    null = report.null_space[:, 0]
    cosine = abs(null @ lumped) / np.linalg.norm(lumped)
    assert cosine > 1 - 1e-9
    assert report.expressions[-4] == "platform_inertia - 0.12 platform_mass"


def test_equation_error_recovers_base_parameters_and_agrees_with_least_squares(measured, truth):
    # accelerations from a quintic spline of the measured rates, not from the CSV
    data = _short(measured, drop_acceleration=True)
    options = IdentifyOptions(estimators=("least_squares", "equation_error"))
    result = identify(prior_sim(), data, options)
    true_base = result.base_of(truth)
    ee, ls = result.estimates["equation_error"], result.estimates["least_squares"]
    assert _relative(ee.base, true_base) < 1e-4
    assert _relative(ls.base, true_base) < 1e-4
    assert _relative(ee.base, ls.base) < 1e-5
    # The Gauss-Newton Fisher information of the gradient estimate is the closed-form
    # least-squares covariance (same residuals, noise level estimated from them); 5 %
    # because on noiseless data the residuals are ~1e-10 N m and the two minimizers'
    # residual sums differ by about a percent.
    np.testing.assert_allclose(ee.base_standard_errors, ls.base_standard_errors, rtol=0.05)


def test_output_error_recovers_base_parameters(measured, truth):
    data = _short(measured, drop_acceleration=True)
    options = IdentifyOptions(estimators=("equation_error", "output_error"))
    result = identify(prior_sim(), data, options)
    true_base = result.base_of(truth)
    oe = result.estimates["output_error"]
    assert _relative(oe.base, true_base) < 1e-4
    # the output error moved off its warm start onto its own optimum
    assert oe.iterations >= 1
    simulated = result.fit["output_error"]
    np.testing.assert_allclose(simulated, measured.theta[: simulated.shape[0]], atol=1e-7)


def test_unidentifiable_free_parameters_are_refused(measured):
    data = _short(measured, drop_acceleration=True)
    options = IdentifyOptions(
        estimators=("equation_error",),
        free=("rotor", "proximal_inertia", "distal_mass", "distal_inertia", "joint_damping"),
    )
    with pytest.raises(ValueError, match="rotor_1.*proximal_inertia_1|proximal_inertia_1.*rotor_1"):
        identify(prior_sim(), data, options)


def test_fisher_intervals_cover_the_truth(measured, truth):
    # torque noise only: the linear model is exact, so the intervals should be too
    options = STUDY_OPTIONS.replace(estimators=("least_squares",))
    studies = noise_study(
        prior_sim(), _short(measured), truth, Noise(tau=0.02), 12, options, seed=3
    )
    study = studies["least_squares"]
    z = study.z_scores  # (12 datasets, 16 base parameters)
    assert 0.85 <= study.coverage(2.0) <= 1.0
    assert np.max(np.abs(z)) < 4.5
    assert 0.8 < np.std(z) < 1.25  # the Fisher sigmas match the spread over datasets
    assert np.max(np.abs(np.mean(z, 0))) < 3.0 / np.sqrt(12) * 1.5  # no bias beyond noise


def _write(path: Path, header: str, rows) -> Path:
    path.write_text(header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return path


@pytest.fixture()
def good_rows(measured):
    table = np.concatenate([measured.t[:12, None], measured.theta[:12], measured.tau[:12]], 1)
    return [list(map(repr, map(float, row))) for row in table]


HEADER = "t,theta1,theta2,theta3,tau1,tau2,tau3"


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda h, r: (h.replace(",theta2", ""), [x[:2] + x[3:] for x in r]),
         r"missing column\(s\) theta2"),
        (lambda h, r: (h + ",foo", [x + ["1"] for x in r]),
         r"row 1, column 8: unknown column 'foo'"),
        (lambda h, r: (h + ",thetadot1", [x + ["0"] for x in r]),
         r"missing column\(s\) thetadot2, thetadot3"),
        (lambda h, r: (h, r[:3] + [r[4], r[3]] + r[5:]), r"row 6, column t: .* is before"),
        (lambda h, r: (h, r[:4] + [r[3]] + r[5:]), r"row 6, column t: .* repeats"),
        (lambda h, r: (h, r[:2] + [r[2][:2] + ["nan"] + r[2][3:]] + r[3:]),
         r"row 4, column theta2: 'nan' is not a finite number"),
        (lambda h, r: (h, r[:5]), r"5 samples are too few"),
        (lambda h, r: (h, r[:6] + [r[6][:3]] + r[7:]), r"row 8 has 3 values"),
    ],
)  # fmt: skip
def test_bad_csv_names_row_and_column(tmp_path, good_rows, edit, message):
    header, rows = edit(HEADER, good_rows)
    path = _write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(ValueError, match=message) as error:
        read_measurements(path)
    assert "\n" not in str(error.value)


def test_unreachable_joint_angles_name_the_row(tmp_path, good_rows):
    rows = [list(r) for r in good_rows]
    rows[6][1:4] = ["0.0", "0.0", "0.0"]  # all proximal links along +x: no pose closes them
    path = _write(tmp_path / "far.csv", HEADER, rows)
    data = read_measurements(path)
    sim = prior_sim()
    with pytest.raises(DataError) as error:
        prepare(sim.model, sim.params, data, sim.initial.pose)
    # in arrays the sample is named by its index; for the file, by its CSV row
    assert str(error.value).startswith("<arrays>: sample 6, columns theta1-theta3: no pose")
    located = str(error.value.at(str(path), csv_rows=True))
    assert re.search(r"row 8, columns theta1-theta3: no pose", located)
    assert located.startswith(f"{path}: row 8,") and "\n" not in located


def test_cli_names_the_csv_row_of_a_problem_found_by_the_estimator(tmp_path, good_rows, capsys):
    rows = [list(r) for r in good_rows]
    rows[6][1:4] = ["0.0", "0.0", "0.0"]
    path = _write(tmp_path / "far.csv", HEADER, rows)
    argv = ["identify", str(canonical_path()), "--data", str(path), "--out", str(tmp_path / "o")]
    assert main([*argv, "--estimators", "least_squares"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{path}: row 8, columns theta1-theta3: no pose" in err


def test_cli_reports_bad_data_with_exit_code_2(tmp_path, good_rows, capsys):
    path = _write(tmp_path / "bad.csv", HEADER + ",bogus", [r + ["0"] for r in good_rows])
    code = main(
        ["identify", str(canonical_path()), "--data", str(path), "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and "unknown column 'bogus'" in err


def test_cli_writes_a_report(tmp_path, measured, capsys):
    data = tmp_path / "traj.csv"
    write_measurements(data, _short(measured, drop_acceleration=True))
    out = tmp_path / "ident"
    code = main(
        ["identify", str(canonical_path()), "--data", str(data), "--out", str(out),
         "--estimators", "least_squares,equation_error"]
    )  # fmt: skip
    assert code == 0
    summary = (out / "identification.md").read_text()
    assert "rank 16 of 17" in summary and "platform_inertia - 0.12 platform_mass" in summary
    assert (out / "estimates.json").exists() and (out / "fit_torque.png").exists()
    assert "rank 16 of 17" in capsys.readouterr().out


def test_paper_model_least_squares(prior):
    from rrr3jax.robots.config import config_from_dict, config_to_dict

    data = config_to_dict(prior)
    data["model"] = {"kind": "paper", "reading": "eq31"}
    data["controller"] = {"kind": "pd", "kp": 5.0, "kd": 1.0, "joint_step": [0.05, -0.03, 0.02]}
    data["simulation"] = {"duration": 0.2, "dt": 0.001}
    sim = Simulation.from_config(config_from_dict(data))
    run = simulate(sim)
    theta0 = np.asarray(sim.model.linearization(sim.params)[0])
    measured = Measurements(
        t=np.asarray(run.t), theta=np.asarray(run.theta) + theta0,
        theta_rate=np.asarray(run.theta_rate), tau=np.asarray(run.tau),
    )  # fmt: skip
    data["inertia"] = dict(data["inertia"], rotor=[0.12, 0.08, 0.1], platform_mass=0.4)
    options = IdentifyOptions(estimators=("least_squares",))
    result = identify(Simulation.from_config(config_from_dict(data)), measured, options)
    # D_q qddot - J^T (m_p g, 0) = tau: the rotors and the platform mass; I_zz does not enter
    assert result.identifiability.base_names == ("rotor_1", "rotor_2", "rotor_3", "platform_mass")
    true_base = result.base_of(sim.params)
    np.testing.assert_allclose(true_base, [0.1, 0.1, 0.1, 0.3], rtol=1e-12)
    assert _relative(result.estimates["least_squares"].base, true_base) < 1e-6


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(estimators=("least_squares", "kalman")), r"unknown estimator\(s\) \['kalman'\]"),
        (dict(estimators=()), r"unknown estimator\(s\) \[\]: choose from least_squares"),
        (dict(estimators="least_squares"), r"estimators = 'least_squares': give a tuple"),
        (dict(free="rotor"), r"free = 'rotor': give a tuple of names, e\.g\. \('rotor',\)"),
        (dict(noise=Noise(tau=-0.1)), r"noise\.tau = -0\.1: a standard deviation must be"),
        (dict(noise=0.1), r"noise = 0\.1: give a Noise\("),
        (dict(derivative="finite"), r"derivative = 'finite': choose one of spline, central"),
        (dict(smoothing=-1.0), r"smoothing = -1\.0: give a penalty >= 0"),
        (dict(smoothing=(1e-6, 1e-6)), r"smoothing = \(1e-06, 1e-06\): give a penalty"),
        (dict(segment_duration=0.0), r"segment_duration = 0\.0: give the output-error segment"),
        (dict(segment_duration=float("nan")), r"segment_duration = nan: .* > 0"),
        (dict(substeps=0), r"substeps = 0: give a whole number >= 1"),
        (dict(substeps=2.0), r"substeps = 2\.0: give a whole number >= 1"),
        (dict(control="held"), r"control = 'held': choose one of continuous, sampled"),
        (dict(control="sampled", substeps=2), r"control = 'sampled' with substeps = 2: .* use"),
        (dict(continuity_weight=-1.0), r"continuity_weight = -1\.0: give a finite number >= 0"),
        (dict(replay_controller="yes"), r"replay_controller = 'yes': give True or False"),
        (dict(initial=np.ones(3)), r"initial: give a RobotParams"),
        (dict(max_iterations=0), r"max_iterations = 0: give a whole number >= 1"),
    ],
)
def test_bad_options_name_the_option_and_the_fix(changes, message):
    with pytest.raises(ValueError, match=message) as error:
        IdentifyOptions(**changes)
    assert "\n" not in str(error.value)
    with pytest.raises(ValueError, match=message):  # replace checks its changes too
        IdentifyOptions().replace(**changes)


def test_options_are_normalized():
    options = IdentifyOptions(
        estimators=["least_squares"], free=["rotor"], smoothing=np.array([1.0, 2.0, 3.0]),
        substeps=np.int64(2), noise=Noise(tau=np.float64(0.5)),
    )  # fmt: skip
    assert options.estimators == ("least_squares",) and options.free == ("rotor",)
    assert options.smoothing == (1.0, 2.0, 3.0) and type(options.substeps) is int
    assert options.noise == Noise(tau=0.5) and type(options.noise.tau) is float
    assert IdentifyOptions(smoothing=None).smoothing is None
    assert IdentifyOptions(smoothing=1).smoothing == 1.0
