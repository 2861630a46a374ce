"""Fixed-step integrators and the rollout, checked against closed-form oscillators."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax import lax

from rrr3jax import integrators
from rrr3jax.algebra.phase import Phase

# Two independent damped, harmonically forced oscillators, one per entry:
# q'' = -w^2 q - 2 z w q' + F cos(W t).
NATURAL_FREQUENCY = np.array([2.0, 1.3])  # w [rad/s]
DAMPING_RATIO = np.array([0.1, 0.3])  # z
FORCE = np.array([1.0, 0.5])  # F [1/s^2]
FORCING_FREQUENCY = np.array([3.0, 0.7])  # W [rad/s]
T0 = 0.3  # not 0, so a step that ignores `t` fails the order test [s]
T_END = 2.3  # [s]
INITIAL = Phase(np.array([1.0, -0.5]), np.array([0.0, 0.8]))


def forced_oscillator(t, state: Phase) -> Phase:
    w, z = NATURAL_FREQUENCY, DAMPING_RATIO
    acceleration = (
        -(w**2) * state.position
        - 2 * z * w * state.velocity
        + FORCE * jnp.cos(FORCING_FREQUENCY * t)
    )
    return Phase(state.velocity, acceleration)


def forced_oscillator_solution(t: float) -> Phase:
    """Closed form of `forced_oscillator` from `INITIAL` at `T0` (underdamped)."""
    w, z, f, om = NATURAL_FREQUENCY, DAMPING_RATIO, FORCE, FORCING_FREQUENCY
    # Steady state A cos(W t) + B sin(W t).
    det = (w**2 - om**2) ** 2 + (2 * z * w * om) ** 2
    a, b = f * (w**2 - om**2) / det, f * 2 * z * w * om / det

    def steady(time):
        return Phase(
            a * np.cos(om * time) + b * np.sin(om * time),
            om * (-a * np.sin(om * time) + b * np.cos(om * time)),
        )

    # Transient exp(-z w s) (c1 cos(wd s) + c2 sin(wd s)), s = t - T0.
    wd = w * np.sqrt(1 - z**2)
    c1 = INITIAL.position - steady(T0).position
    c2 = (INITIAL.velocity - steady(T0).velocity + z * w * c1) / wd
    s = t - T0
    decay, cos, sin = np.exp(-z * w * s), np.cos(wd * s), np.sin(wd * s)
    transient = Phase(
        decay * (c1 * cos + c2 * sin),
        decay * ((wd * c2 - z * w * c1) * cos - (wd * c1 + z * w * c2) * sin),
    )
    return Phase(steady(t).position + transient.position, steady(t).velocity + transient.velocity)


def harmonic_oscillator(frequency):
    def vector_field(t, state: Phase) -> Phase:
        return Phase(state.velocity, -(frequency**2) * state.position)

    return vector_field


@functools.cache
def _final_forced_state(name: str):
    """Jitted `(num_steps, dt) -> state` for `forced_oscillator`; a traced step
    count so the whole dt sweep of one integrator compiles once."""
    step = integrators.get(name)

    @jax.jit
    def run(num_steps, dt):
        def body(k, state):
            return step(forced_oscillator, state, T0 + k * dt, dt)

        return lax.fori_loop(0, num_steps, body, jax.tree_util.tree_map(jnp.asarray, INITIAL))

    return run


# Step counts over [T0, T_END] per integrator: small enough dt to be in the
# asymptotic regime, large enough that rk4's error (>= 1e-10) stays far above
# float64 round-off.
ORDER_STEP_COUNTS = {
    "euler": [200, 400, 800, 1600, 3200],
    "semi_implicit_euler": [200, 400, 800, 1600, 3200],
    "heun": [50, 100, 200, 400, 800],
    "rk4": [20, 40, 80, 160, 320],
}


def test_registry():
    assert integrators.NAMES == ("euler", "heun", "rk4", "semi_implicit_euler")
    assert integrators.ORDER == {"euler": 1, "heun": 2, "rk4": 4, "semi_implicit_euler": 1}
    assert integrators.get("rk4") is integrators.rk4
    assert set(ORDER_STEP_COUNTS) == set(integrators.NAMES)
    with pytest.raises(ValueError, match="unknown integrator 'rk5': choose one of euler, heun"):
        integrators.get("rk5")


def empirical_order(name: str) -> float:
    """Slope of log(max error at T_END) against log(dt)."""
    run = _final_forced_state(name)
    exact = forced_oscillator_solution(T_END)
    dts, errors = [], []
    for num_steps in ORDER_STEP_COUNTS[name]:
        dt = (T_END - T0) / num_steps
        final = run(num_steps, dt)
        error = max(
            np.max(np.abs(final.position - exact.position)),
            np.max(np.abs(final.velocity - exact.velocity)),
        )
        dts.append(dt)
        errors.append(error)
    slope, _ = np.polyfit(np.log(dts), np.log(errors), 1)
    return float(slope)


@pytest.mark.parametrize("name", ["euler", "semi_implicit_euler", "heun", "rk4"])
def test_empirical_order(name):
    # Tolerance: 0.2 on the log-log slope.
    assert empirical_order(name) == pytest.approx(integrators.ORDER[name], abs=0.2)


def test_forced_oscillator_solution_satisfies_ode():
    # The closed form is the reference above, so check it independently:
    # initial values, and the ODE residual by central differences (tol 1e-6).
    start = forced_oscillator_solution(T0)
    np.testing.assert_allclose(start.position, INITIAL.position, atol=1e-14)
    np.testing.assert_allclose(start.velocity, INITIAL.velocity, atol=1e-14)
    t, h = 1.1, 1e-4
    before, now, after = (forced_oscillator_solution(t + d) for d in (-h, 0.0, h))
    np.testing.assert_allclose(
        (after.position - before.position) / (2 * h), now.velocity, atol=1e-6
    )
    rate = forced_oscillator(t, now)
    np.testing.assert_allclose(
        (after.velocity - before.velocity) / (2 * h), np.asarray(rate.velocity), atol=1e-6
    )


@functools.cache
def _harmonic_rollout(name: str, num_steps: int, save_every: int):
    """Jitted `(state, dt, frequency) -> integrate(...)` for a harmonic oscillator."""

    @jax.jit
    def run(state, dt, frequency):
        return integrators.integrate(
            integrators.get(name),
            harmonic_oscillator(frequency),
            state,
            0.0,
            dt,
            num_steps,
            save_every,
        )

    return run


def test_energy_semi_implicit_bounded_explicit_grows():
    # For q'' = -w^2 q, with E = v^2 + w^2 q^2 and h = dt (closed forms of the maps):
    # explicit Euler: E_n = E_0 (1 + (h w)^2)^n exactly;
    # semi-implicit Euler: I = E - h w^2 q v is conserved exactly, hence
    # I / (1 + h w / 2) <= E <= I / (1 - h w / 2) for all time.
    frequency, dt, num_steps, save_every = 1.3, 0.05, 4000, 20
    state = Phase(jnp.array([1.0]), jnp.array([0.2]))

    def energy(s):
        return s.velocity[..., 0] ** 2 + frequency**2 * s.position[..., 0] ** 2

    def invariant(s):
        return energy(s) - dt * frequency**2 * s.position[..., 0] * s.velocity[..., 0]

    _, saved, _ = _harmonic_rollout("semi_implicit_euler", num_steps, save_every)(
        state, dt, frequency
    )
    i0 = invariant(state)
    np.testing.assert_allclose(invariant(saved), i0, rtol=1e-11)
    hw = dt * frequency
    assert np.all(energy(saved) <= i0 / (1 - hw / 2) * (1 + 1e-12))
    assert np.all(energy(saved) >= i0 / (1 + hw / 2) * (1 - 1e-12))

    _, saved, _ = _harmonic_rollout("euler", num_steps, save_every)(state, dt, frequency)
    steps = np.arange(1, num_steps // save_every + 1) * save_every
    np.testing.assert_allclose(energy(saved), energy(state) * (1 + hw**2) ** steps, rtol=1e-10)
    assert energy(saved)[-1] > 100 * energy(state)


def test_integrate_matches_manual_stepping():
    # Time-dependent field and a post-step hook; manual steps at t0 + k dt (tol 1e-13).
    t0, dt, num_steps, save_every = 0.3, 0.05, 12, 3

    def post_step(s):
        return Phase(s.position, 0.9 * s.velocity)

    final, saved, times = jax.jit(
        lambda s: integrators.integrate(
            integrators.rk4, forced_oscillator, s, t0, dt, num_steps, save_every, post_step
        )
    )(INITIAL)

    state, manual = INITIAL, []
    for k in range(num_steps):
        state = post_step(integrators.rk4(forced_oscillator, state, t0 + k * dt, dt))
        if (k + 1) % save_every == 0:
            manual.append(state)
    assert saved.position.shape == (num_steps // save_every, 2)
    for i, expected in enumerate(manual):
        np.testing.assert_allclose(saved.position[i], expected.position, rtol=0, atol=1e-13)
        np.testing.assert_allclose(saved.velocity[i], expected.velocity, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(final.position, saved.position[-1])
    np.testing.assert_allclose(times, t0 + dt * np.array([3, 6, 9, 12]), rtol=1e-15)


def test_integrate_times_do_not_drift():
    # Times come from the integer step count: exact where summing dt would drift.
    dt, num_steps = 0.1, 1000
    _, _, times = _harmonic_rollout("euler", num_steps, 100)(Phase(1.0, 0.0), dt, 1.0)
    assert float(times[-1]) == 0.1 * 1000 == 100.0
    assert sum([0.1] * 1000) != 100.0  # what accumulating would give


@pytest.mark.parametrize(
    ("num_steps", "save_every", "message"),
    [
        (10, 3, "must divide"),
        (0, 1, "num_steps must be >= 1"),
        (4, 0, "save_every must be >= 1"),
        (2.5, 1, "static Python int"),
    ],
)
def test_integrate_rejects_bad_counts(num_steps, save_every, message):
    with pytest.raises(ValueError, match=message):
        integrators.integrate(
            integrators.euler, forced_oscillator, INITIAL, 0.0, 0.1, num_steps, save_every
        )


def test_integrate_rejects_traced_num_steps():
    def run(num_steps):
        return integrators.integrate(
            integrators.euler, forced_oscillator, INITIAL, 0.0, 0.1, num_steps
        )

    with pytest.raises(ValueError, match="static Python int"):
        jax.jit(run)(4)


def test_jit_compiles_once_and_vmap_matches_loop():
    traces = []

    @jax.jit
    def run(state, dt):
        traces.append(None)
        return integrators.integrate(integrators.heun, forced_oscillator, state, T0, dt, 20, 5)

    batch = Phase(
        jnp.array([[1.0, -0.5], [0.2, 0.0], [-1.0, 0.3]]),
        jnp.array([[0.0, 0.8], [1.0, 0.0], [0.5, 0.5]]),
    )
    final, saved, times = jax.vmap(run, in_axes=(0, None))(batch, 0.01)
    assert final.position.shape == (3, 2)
    assert saved.velocity.shape == (3, 4, 2)
    for i in range(3):
        one = jax.tree_util.tree_map(lambda x, i=i: x[i], batch)
        one_final, one_saved, _ = run(one, 0.01)
        np.testing.assert_allclose(final.position[i], one_final.position, rtol=1e-14)
        np.testing.assert_allclose(saved.velocity[i], one_saved.velocity, rtol=1e-14)
        if i == 0:
            traced = len(traces)
    run(jax.tree_util.tree_map(lambda x: x[2], batch), 0.5)
    # Same shapes, other states and dt: no retrace.
    assert len(traces) == traced
    np.testing.assert_allclose(times[0], T0 + 0.01 * np.array([5, 10, 15, 20]), rtol=1e-15)


@pytest.mark.parametrize("name", ["euler", "semi_implicit_euler", "heun", "rk4"])
def test_grad_of_final_position(name):
    # q'' = -w^2 q from (q0, 0): q(T) = q0 cos(w T), so dq(T)/dq0 = cos(w T).
    # The discrete map is linear too, so the gradient must equal the rollout
    # from (1, 0) to round-off (tol 1e-12); rk4 must also match the closed form
    # (dt = 0.01, T = 2: global error ~1e-9, tol 1e-7), over 200 steps.
    frequency, dt, num_steps = 1.3, 0.01, 200
    run = _harmonic_rollout(name, num_steps, num_steps)

    def final_position(q0):
        final, _, _ = run(Phase(q0, jnp.zeros_like(q0)), dt, frequency)
        return final.position

    gradient = jax.grad(final_position)(0.7)
    assert np.isfinite(gradient)
    np.testing.assert_allclose(gradient, final_position(1.0), rtol=1e-12)
    if name == "rk4":
        np.testing.assert_allclose(gradient, np.cos(frequency * dt * num_steps), atol=1e-7)


@pytest.mark.parametrize("name", ["euler", "semi_implicit_euler", "heun", "rk4"])
def test_float32_in_float32_out(name):
    # A float64 dt and a field that promotes to float64 must not promote the state.
    step = integrators.get(name)
    state = Phase(jnp.ones((2, 3), jnp.float32), jnp.zeros((2, 3), jnp.float32))

    def promoting_field(t, s):
        return Phase(s.velocity, -jnp.asarray(2.0, jnp.float64) * s.position + t)

    for dt in (0.1, jnp.asarray(0.1, jnp.float64)):
        out = step(promoting_field, state, jnp.asarray(0.0, jnp.float64), dt)
        assert out.position.dtype == out.velocity.dtype == jnp.float32
        assert out.position.shape == (2, 3)
    final, saved, _ = integrators.integrate(step, promoting_field, state, 0.0, 0.1, 2)
    assert final.position.dtype == saved.velocity.dtype == jnp.float32


@pytest.mark.parametrize("name, stages", [("heun", 2), ("rk4", 4)])
def test_stage_loop_is_the_inlined_method_with_one_copy_of_the_rate(name, stages):
    """`stage_loop=True` gives the state and the gradient of the inlined stages (to
    1e-14), in a program with a loop a step, each holding the rate's one tanh, where the
    inlined program has no loop and a tanh per stage."""
    step = integrators.get(name)

    def field(t, state):
        rates = forced_oscillator(t, state)
        return Phase(rates.position, rates.velocity - 0.1 * jnp.tanh(state.position))

    def final_position(q0, t0, stage_loop):
        state = Phase(q0, jnp.asarray(INITIAL.velocity))
        for k in range(3):
            state = step(field, state, t0 + 0.1 * k, 0.1, stage_loop=stage_loop)
        return jnp.sum(state.position**2 + state.velocity**2)

    q0, t0 = jnp.asarray(INITIAL.position), jnp.asarray(T0)
    programs = {}
    for loop in (True, False):
        fn = jax.jit(functools.partial(final_position, stage_loop=loop))
        programs[loop] = fn.lower(q0, t0).compile().as_text()
        np.testing.assert_allclose(fn(q0, t0), final_position(q0, t0, not loop), rtol=1e-14)
        gradient = jax.grad(final_position)(q0, t0, loop)
        expected = jax.grad(final_position)(q0, t0, not loop)
        np.testing.assert_allclose(gradient, expected, rtol=1e-14)
    assert programs[True].count(" while(") == 3
    assert programs[True].count(" tanh(") == 3
    assert programs[False].count(" while(") == 0
    assert programs[False].count(" tanh(") == 3 * stages
