"""Gradient tuning: loss gradients, convergence to an independent optimum, robustness.

Independent checks:
- the gradient of the tuning loss (every smooth term active) against central finite
  differences of the same compiled loss (paper model, PD with gravity compensation,
  per-joint gains), and along random directions of the samples of an open-loop torque;
- L-BFGS on the paper model without gravity (`D_q qddot = tau`, a double integrator
  per joint) with an ISE-plus-effort loss, against a SciPy minimization of the same
  sampled loss on the exact linear response (matrix exponentials, no simulator code),
  and against its infinite-horizon limit, the LQR gains `Kp = sqrt(q / r)`,
  `Kd = sqrt(2 D_q Kp)`;
- finite, non-zero gradients when the constrained model falls past a type II and a
  type I singularity (margins below 1e-3 at saved samples);
- the smooth settling time against the closed-form settling time of a first-order
  response, `tau ln(1 / band)`, and the overshoot term against its definition;
- positivity of the gains for any value of the optimizer's variables;
- the evaluations each `tune` call reports against a count the loss keeps itself, for
  calls one after another on one compiled step.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import importlib
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
import scipy.linalg
import scipy.optimize
from helpers import canonical_path

from rrr3jax.controllers import Gains, OpenLoop
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import Simulation
from rrr3jax.tuning import TuneOptions, format_iteration, tune
from rrr3jax.tuning.losses import Loss, overshoot, settling_time
from rrr3jax.tuning.objective import (
    Parametrization,
    batch_rollout,
    objective,
    scenario_terms,
    with_variables,
)
from rrr3jax.tuning.scenarios import make_scenarios

STEP = 0.005  # [rad] the paper's step of every joint
ROTOR = 0.1  # [kg m^2] D_q of canonical-1
DT = 1e-3  # [s]
FD_STEP = 1e-5  # in the optimizer's variables: central differences, error ~ h^2 and eps / h
FD_TOLERANCE = 1e-6  # relative to the largest gradient entry compared


@functools.cache
def canonical() -> dict:
    with canonical_path().open("rb") as f:
        return tomllib.load(f)


def simulation_of(
    model: dict, controller: dict, duration, save_every, integrator="rk4", gravity=None
) -> Simulation:
    data = copy.deepcopy(canonical())
    data["model"] = model
    data["controller"] = controller
    data["simulation"] = dict(
        duration=duration, dt=DT, save_every=save_every, integrator=integrator
    )
    if gravity is not None:
        data["environment"]["gravity"] = gravity
    return Simulation.from_config(config_from_dict(data), jnp.float64)


def loss_and_terms(z, sim, loss, scenarios, parametrization):
    trajectories = batch_rollout(with_variables(sim, z, parametrization), scenarios)
    terms = scenario_terms(loss, trajectories, scenarios)
    total = sum(w * terms[name][0] for name, w in loss.weights().items())
    return total, (terms, trajectories)


# Every smooth term on; at the point tested each one is non-zero.
FULL_LOSS = Loss(
    ise=1.0,
    itae=3.0,
    effort=0.01,
    overshoot=100.0,
    torque_limit=10.0,
    settling=1.0,
    status=1.0,
    error_scale=STEP,
    torque_scale=0.1,
    limit=0.8,
)


def test_gain_gradient_matches_finite_differences():
    # joint 1 underdamped (overshoots); joint 2's torque starts above the soft limit
    sim = simulation_of(
        {"kind": "paper"},
        dict(kind="pd_gravity", joint_step=STEP, kp=[20.0, 30.0, 10.0], kd=[0.3, 3.0, 2.0]),
        duration=0.5,
        save_every=5,
        integrator="euler",  # the scan is differentiated the same way; compiles faster
    )
    parametrization = Parametrization()
    scenarios = make_scenarios(sim)
    z = parametrization.initial(sim.gains, sim.controller)
    run = jax.jit(
        jax.value_and_grad(
            functools.partial(
                loss_and_terms,
                sim=sim,
                loss=FULL_LOSS,
                scenarios=scenarios,
                parametrization=parametrization,
            ),
            has_aux=True,
        )
    )
    (value, (terms, _)), grad = run(z)
    for name in ("ise", "itae", "effort", "overshoot", "torque_limit", "settling"):
        assert float(terms[name][0]) > 1e-9, name
    assert float(terms["status"][0]) == 0.0
    analytic = np.concatenate([np.asarray(grad["kp"]), np.asarray(grad["kd"])])
    numeric = []
    for name in ("kp", "kd"):
        for i in range(3):
            step = jnp.zeros(3).at[i].set(FD_STEP)
            up = run({**z, name: z[name] + step})[0][0]
            down = run({**z, name: z[name] - step})[0][0]
            numeric.append((float(up) - float(down)) / (2 * FD_STEP))
    numeric = np.asarray(numeric)
    scale = np.max(np.abs(numeric))
    np.testing.assert_allclose(analytic, numeric, rtol=0, atol=FD_TOLERANCE * scale)


def test_open_loop_torque_gradient_matches_finite_differences():
    base = simulation_of(
        {"kind": "paper"},
        dict(kind="pd", joint_step=STEP),
        duration=0.3,
        save_every=5,
        integrator="euler",
    )
    times = jnp.linspace(0.0, 0.3, 7)
    torques = jnp.asarray(np.random.default_rng(0).normal(0.0, 0.5, (7, 3)))
    sim = base.replace(controller=OpenLoop(times, torques))
    parametrization = Parametrization(gains=(), controller_fields=("torques",))
    scenarios = make_scenarios(sim)
    z = parametrization.initial(sim.gains, sim.controller)
    loss = Loss(ise=1.0, effort=0.1, overshoot=10.0, error_scale=STEP)
    run = jax.jit(jax.value_and_grad(lambda z: objective(z, sim, loss, scenarios, parametrization)))
    _, grad = run(z)
    rng = np.random.default_rng(1)
    for _ in range(2):
        direction = jnp.asarray(rng.normal(size=(7, 3)))
        shift = lambda s, d=direction: {"controller": {"torques": torques + s * d}}  # noqa: E731
        numeric = (float(run(shift(FD_STEP))[0]) - float(run(shift(-FD_STEP))[0])) / (2 * FD_STEP)
        analytic = float(jnp.sum(grad["controller"]["torques"] * direction))
        assert analytic == pytest.approx(numeric, rel=FD_TOLERANCE, abs=1e-12)


# ISE + effort on the gravity-free paper model: q = 1 / STEP^2 on e^2, r = 0.01 / 0.1^2 on tau^2.
LQR_LOSS = Loss(ise=1.0, effort=0.01, error_scale=STEP, torque_scale=0.1)
LQR_DURATION = 0.5  # [s] about 15 time constants of the optimum's envelope


def sampled_linear_loss(log_gains: np.ndarray, loss: Loss, t: np.ndarray) -> float:
    """The loss of one joint of `D_q qddot = tau`, `tau = Kp (r - q) - Kd qdot`, from
    the exact response at the samples `t` (a matrix exponential), trapezoid rule."""
    kp, kd = np.exp(log_gains)
    a = np.array([[0.0, 1.0], [-kp / ROTOR, -kd / ROTOR]])  # state (q - r, qdot)
    transition = scipy.linalg.expm(a * (t[1] - t[0]))
    x = np.empty((t.size, 2))
    x[0] = (-STEP, 0.0)
    for k in range(1, t.size):
        x[k] = transition @ x[k - 1]
    tau = -kp * x[:, 0] - kd * x[:, 1]
    integrand = (
        loss.ise * (x[:, 0] / loss.error_scale) ** 2 + loss.effort * (tau / loss.torque_scale) ** 2
    )
    return float(np.trapezoid(integrand, t))


@functools.cache
def independent_optimum() -> scipy.optimize.OptimizeResult:
    """Nelder-Mead on `sampled_linear_loss` of `LQR_LOSS` over `LQR_DURATION`: the optimum
    in `(log Kp, log Kd)` of one joint, from matrix exponentials instead of the simulator."""
    t = np.arange(round(LQR_DURATION / DT) + 1) * DT
    return scipy.optimize.minimize(
        sampled_linear_loss,
        np.log([100.0, 5.0]),
        args=(LQR_LOSS, t),
        method="Nelder-Mead",
        options=dict(xatol=1e-9, fatol=1e-15, maxiter=4000),
    )


@pytest.fixture(scope="module")
def lbfgs_result():
    sim = simulation_of(
        {"kind": "paper"},
        dict(kind="pd", joint_step=STEP, kp=[50.0, 80.0, 400.0], kd=[2.0, 3.0, 10.0]),
        duration=LQR_DURATION,
        save_every=1,
        gravity=[0.0, 0.0],
    )
    lines = []
    result = tune(
        sim,
        LQR_LOSS,
        options=TuneOptions(optimizer="lbfgs", iterations=60),
        callback=lambda record: lines.append(format_iteration(record)),
    )
    return result, lines


def test_lbfgs_reaches_the_independent_optimum(lbfgs_result):
    result, lines = lbfgs_result
    reference = independent_optimum()
    kp_star, kd_star = np.exp(reference.x)
    assert result.converged, result.message
    # RK4 at wn dt = 0.045 against the exact response, and L-BFGS's loss tolerance: 1e-4
    np.testing.assert_allclose(result.gains.kp, kp_star, rtol=1e-4)
    np.testing.assert_allclose(result.gains.kd, kd_star, rtol=1e-4)
    # the three joints' losses add up: the optimum of the sum is each joint's
    assert result.loss == pytest.approx(3 * reference.fun, rel=1e-6)
    # the infinite-horizon, continuous-time limit: LQR; the trapezoid rule at 1 ms moves it
    q = LQR_LOSS.ise / LQR_LOSS.error_scale**2
    r = LQR_LOSS.effort / LQR_LOSS.torque_scale**2
    kp_lqr = np.sqrt(q / r)
    np.testing.assert_allclose(result.gains.kp, kp_lqr, rtol=1e-2)
    np.testing.assert_allclose(result.gains.kd, np.sqrt(2 * ROTOR * kp_lqr), rtol=1e-2)
    assert len(lines) == len(result.history) and lines[0].startswith("iter    0")


def test_lbfgs_history_decreases_and_gains_stay_positive(lbfgs_result):
    result, _ = lbfgs_result
    losses = [r["loss"] for r in result.history]
    assert all(b <= a * (1 + 1e-12) for a, b in zip(losses, losses[1:], strict=False))
    assert result.loss < 0.9 * result.initial_loss
    assert all(min(r["kp"] + r["kd"]) > 0 for r in result.history)
    # one evaluation per line-search step, each simulating the one scenario
    assert len(result.history) <= result.evaluations == result.simulations


def test_tuning_again_reuses_the_compiled_step(lbfgs_result):
    tune_module = importlib.import_module("rrr3jax.tuning._tune")

    sim = simulation_of(
        {"kind": "paper"},
        dict(kind="pd", joint_step=STEP, kp=[150.0, 250.0, 190.0], kd=[5.0, 7.0, 6.0]),
        duration=LQR_DURATION,
        save_every=1,
        gravity=[0.0, 0.0],
    )
    compiled = tune_module._step._cache_size()
    again = tune(sim, LQR_LOSS, options=TuneOptions(iterations=2))
    assert tune_module._step._cache_size() == compiled
    assert again.history[-1]["loss"] < again.initial_loss


EVALUATED: list[int] = []
"""One entry per evaluation of a `CountedLoss` (of its one scenario), noted on the host."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CountedLoss(Loss):
    """A `Loss` that notes each of its evaluations in `EVALUATED`, a count independent of
    the one `tune` reports."""

    def __call__(self, trajectory, reference, params):
        value = super().__call__(trajectory, reference, params)
        jax.debug.callback(lambda _: EVALUATED.append(1), value)
        return value


def test_each_tune_call_counts_its_own_evaluations():
    tune_module = importlib.import_module("rrr3jax.tuning._tune")
    sim = simulation_of(
        {"kind": "paper"},
        dict(kind="pd", joint_step=STEP, kp=[50.0, 80.0, 400.0], kd=[2.0, 3.0, 10.0]),
        duration=0.1,
        save_every=1,
        integrator="euler",
        gravity=[0.0, 0.0],
    )
    loss = CountedLoss(ise=1.0, effort=0.01, error_scale=STEP, torque_scale=0.1)
    counts, compiled = [], []
    for iterations in (8, 3):
        EVALUATED.clear()
        result = tune(sim, loss, options=TuneOptions(iterations=iterations))
        assert result.evaluations == len(EVALUATED) == result.history[-1]["evaluations"]
        counts.append(result.evaluations)
        compiled.append(tune_module._step._cache_size())
    assert counts[0] > counts[1] >= 3  # each call's own count, none carried over
    assert compiled[0] == compiled[1]  # the count is returned, not baked into the step


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(optimizer="sgd"), "unknown optimizer 'sgd'"),
        (dict(optimizer=0.1), "optax.GradientTransformation, got float"),
        (dict(gradient="central"), "unknown gradient 'central'"),
        (dict(gains=("ki",)), r"unknown gain\(s\) \['ki'\]"),
        (dict(gains=()), "nothing to tune"),
        (dict(positivity="square"), "unknown positivity 'square'"),
        (dict(iterations=0), "iterations=0; give at least 1"),
        (dict(iterations=2.5), "iterations must be an int"),
        (dict(learning_rate=0.0), "learning_rate=0.0; give a positive step size"),
        (dict(loss_tolerance=-1.0), "loss_tolerance=-1.0; give a tolerance >= 0"),
        (dict(gradient_tolerance=float("nan")), "gradient_tolerance=nan"),
    ],
)
def test_tune_options_are_checked(options, message):
    with pytest.raises(ValueError, match=message) as error:
        TuneOptions(**options)
    assert str(error.value).startswith("tune: ") and "\n" not in str(error.value)


def test_tune_options_keep_their_names_as_tuples():
    options = TuneOptions(optax.sgd(0.1), gains=["kp"], controller_fields=[], tie_joints=True)
    assert options.gains == ("kp",) and options.controller_fields == ()
    assert options.parametrization == Parametrization(("kp",), (), True, "log")
    hash(options.parametrization)  # a static argument of the compiled step


@pytest.mark.parametrize("positivity", ["log", "softplus"])
def test_gains_are_positive_for_any_variables(positivity):
    parametrization = Parametrization(positivity=positivity)
    gains = Gains(jnp.array([1e-3, 1.0, 1e3]), jnp.array([0.5, 2.0, 7.0]))
    z = parametrization.initial(gains, None)
    back, _ = parametrization.apply(z, gains, None)
    np.testing.assert_allclose(back.kp, gains.kp, rtol=1e-12)  # round trip
    np.testing.assert_allclose(back.kd, gains.kd, rtol=1e-12)
    extreme = {
        "kp": jnp.array([-700.0, -30.0, 30.0]),
        "kd": jnp.array([-50.0, 0.0, 5.0]),
        "controller": {},
    }
    tuned, _ = parametrization.apply(extreme, gains, None)
    assert np.all(np.asarray(tuned.kp) > 0) and np.all(np.asarray(tuned.kd) > 0)
    assert np.all(np.isfinite(np.asarray(tuned.kp)))


def test_gradient_is_finite_through_singularities():
    # weak gains on the full model: the robot falls through a type I singularity
    # (chain 2 changes its working mode at t = 0.397 s) and a type II one (its assembly
    # mode changes at 0.447 s)
    sim = simulation_of(
        {"kind": "full", "formulation": "constrained"},
        dict(kind="pd", kp=0.17, kd=0.1),
        duration=0.45,
        save_every=1,
        integrator="euler",
    )
    loss = dataclasses.replace(FULL_LOSS, error_scale=0.1, torque_scale=0.01, limit=0.005)
    parametrization = Parametrization()
    scenarios = make_scenarios(sim)
    z = parametrization.initial(sim.gains, sim.controller)
    run = jax.jit(
        jax.value_and_grad(
            functools.partial(
                loss_and_terms,
                sim=sim,
                loss=loss,
                scenarios=scenarios,
                parametrization=parametrization,
            ),
            has_aux=True,
        )
    )
    (value, (_, trajectories)), grad = run(z)
    assert np.all(np.asarray(trajectories.status) == 0)
    modes, assembly = np.asarray(trajectories.working_modes[0]), trajectories.assembly_sign[0]
    assert np.any(modes[-1] != modes[0]) and float(assembly[-1]) == -float(assembly[0])
    flat = np.concatenate([np.asarray(grad["kp"]), np.asarray(grad["kd"])])
    assert np.isfinite(float(value)) and np.all(np.isfinite(flat)) and np.any(flat != 0)


def test_settling_time_of_a_first_order_response():
    # theta = 1 - exp(-t / tc) settles (2%) at tc ln 50; the smooth time is within the
    # soft band's width (10% of the band: |d(theta)/dt| there is 0.02 / tc)
    tc = 0.05
    t = jnp.linspace(0.0, 1.0, 2001)
    theta = jnp.broadcast_to((1.0 - jnp.exp(-t / tc))[:, None], (t.size, 3))
    target = jnp.ones((t.size, 3))
    exact = tc * np.log(50.0)
    smooth = float(settling_time(t, theta, target, band=0.02, softness=0.1))
    assert smooth == pytest.approx(exact, abs=tc * 0.1 + float(t[1]))
    # no overshoot: at most the softplus floor, (softness ln 2)^2 per joint and second
    floor = 3 * (1e-3 * np.log(2.0)) ** 2 * float(t[-1])
    assert float(overshoot(t, theta, target, band=0.02, softness=1e-3)) <= floor
    # 10% overshoot held for 0.1 s: int (0.1)^2 dt = 1e-3 s, per stepped joint
    bump = theta + 0.1 * ((t > 0.5) & (t <= 0.6))[:, None]
    assert float(overshoot(t, bump, target, band=0.02, softness=1e-3)) == pytest.approx(
        3 * 1e-3, rel=0.05
    )


def test_bad_input_is_refused_before_tracing():
    sim = simulation_of({"kind": "paper"}, dict(kind="pd", kp=0.0, kd=0.1), 0.1, 10)
    with pytest.raises(ValueError, match="must be positive"):
        tune(sim, LQR_LOSS, options=TuneOptions(iterations=1))
    good = sim.replace(gains=Gains(jnp.ones(3), jnp.ones(3)))
    with pytest.raises(ValueError, match="no array field 'torques'"):
        tune(good, LQR_LOSS, options=TuneOptions(controller_fields=("torques",), iterations=1))
    with pytest.raises(ValueError, match="unknown optimizer"):
        tune(good, LQR_LOSS, options=TuneOptions(optimizer="sgd", iterations=1))
    with pytest.raises(ValueError, match="settling_target"):
        Loss(settling_target=-1.0)


def test_cli_refuses_a_config_with_nothing_to_tune(tmp_path, capsys):
    from rrr3jax.cli import main

    # canonical-1's controller is "none": refused with one line before anything compiles
    assert main(["tune", str(canonical_path()), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("rrr3jax tune: error:") and "nothing to tune" in error
    assert "\n" not in error
