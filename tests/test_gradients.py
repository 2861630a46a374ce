"""Gradients of simulated trajectories against central finite differences.

The loss is `sum theta^2` [rad^2] over the saved samples of a rollout of the
constrained model (RK4, dt = 1e-3 s) under the paper's PD law, in two cases:

- "held": stiff gains hold the robot near a step target, the loss over 0.2 s;
- "free fall": zero gains, the robot falls through a type I singularity (the chain
  of the top base joint, at t = 0.379 s) and a type II one (0.423 s), the loss over
  0.45 s.

Gradients with respect to every inertia leaf and both gains come from one compiled
`jax.grad`; the finite differences from the jitted `simulate` of `pd_simulation`, the
simulation `tests/test_full_dynamics.py` runs for its PD case.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import canonical_params, home_pose

from rrr3jax.controllers import PD, Gains, JointSetpoint
from rrr3jax.dynamics.base import OK
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.simulation import InitialState, Simulation, ideal_actuation, rollout, simulate

DT = 1e-3  # [s]
NUM_STEPS = 450  # 0.45 s: through both singularities of the free fall
HELD_SAMPLES = 201  # 0.2 s of the held case enter its loss
HELD_GAINS = (np.full(3, 30.0), np.full(3, 3.0))  # [N m / rad], [N m s / rad]
TARGET_STEP = np.array([0.1, -0.1, 0.05])  # [rad] target minus home angles

FD_STEP = 1e-5  # relative to each leaf's scale (central differences: error ~ h^2, eps / h)
FD_TOLERANCE = {"held": 2e-6, "free fall": 2e-6}  # of the largest entry; measured <= 5e-7

LEAVES = (
    "rotor",
    "proximal_mass",
    "distal_mass",
    "proximal_inertia",
    "distal_inertia",
    "proximal_com",
    "distal_com",
    "platform_mass",
    "platform_inertia",
    "joint_damping",
)


def pd_simulation(params, gains, target) -> Simulation:
    """PD from home at rest to the joint angles `target` (3,) [rad], `NUM_STEPS` of RK4
    (shared with `test_full_dynamics.py`)."""
    return Simulation(
        ConstrainedModel(),
        PD(),
        params,
        gains,
        JointSetpoint(target),
        InitialState(home_pose(), jnp.zeros(3, jnp.float64)),
        ideal_actuation(),
        jnp.asarray(DT, jnp.float64),
        num_steps=NUM_STEPS,
    )


def home_theta():
    model, params = ConstrainedModel(), canonical_params()
    return np.asarray(
        model.observe(params, model.initial_state(params, home_pose(), jnp.zeros(3))).theta
    )


def _gains(case):
    kp, kd = HELD_GAINS if case == "held" else (np.zeros(3), np.zeros(3))
    return Gains(jnp.asarray(kp), jnp.asarray(kd))


def _samples(case):
    return HELD_SAMPLES if case == "held" else NUM_STEPS + 1


def _with_inertia(inertia):
    return canonical_params()._replace(inertia=inertia)


def _loss_of(theta, samples):
    return jnp.sum(theta[:samples] ** 2)


def _traced_loss(inertia, gains, target, samples):
    theta = rollout(pd_simulation(_with_inertia(inertia), gains, target)).theta
    weights = (jnp.arange(theta.shape[0]) < samples).astype(theta.dtype)
    return jnp.sum(weights[:, None] * theta**2)


_value_and_grad = jax.jit(jax.value_and_grad(_traced_loss, argnums=(0, 1)))


def _loss(inertia, gains, samples):
    """The loss from the jitted `simulate` of `pd_simulation`."""
    target = jnp.asarray(home_theta() + TARGET_STEP)
    trajectory = simulate(pd_simulation(_with_inertia(inertia), gains, target))
    return float(_loss_of(trajectory.theta, samples))


@pytest.fixture(scope="module", params=["held", "free fall"])
def case(request):
    """`(name, value, inertia gradient, gains gradient)` of one case."""
    target = jnp.asarray(home_theta() + TARGET_STEP)
    name = request.param
    value, (inertia, gains) = _value_and_grad(
        canonical_params().inertia, _gains(name), target, _samples(name)
    )
    return name, float(value), inertia, gains


def _central_differences(f, x):
    """Central differences of `f` at each entry of `x` (n,), step `FD_STEP` of its scale."""
    x = np.asarray(x, dtype=float)
    h = FD_STEP * max(np.max(np.abs(x)), 0.1)  # the floor: round-off of the loss (~1e3)
    out = []
    for i in range(x.size):
        up, down = x.copy(), x.copy()
        up.flat[i] += h
        down.flat[i] -= h
        out.append((f(up) - f(down)) / (2.0 * h))
    return np.reshape(out, x.shape)


def test_free_fall_crosses_the_singularities():
    target = jnp.asarray(home_theta() + TARGET_STEP)
    run = simulate(pd_simulation(canonical_params(), _gains("free fall"), target))
    modes, sign = np.asarray(run.working_modes), np.asarray(run.assembly_sign)
    assert np.all(np.asarray(run.status) == OK)
    # a sign change: the trajectory passes through the singularity between two samples
    # 1 ms apart (the nearest samples have margins 0.0056 and 0.0012)
    assert np.any(modes != modes[0]), "no working-mode change: no type I singularity crossed"
    assert np.any(sign != sign[0]), "no assembly change: no type II singularity crossed"
    assert np.min(np.asarray(run.type_i_margin)) < 1e-2
    assert np.min(np.asarray(run.type_ii_margin)) < 1e-2


def test_loss_of_simulate_equals_the_differentiated_loss(case):
    name, value, _, _ = case
    assert value == pytest.approx(
        _loss(canonical_params().inertia, _gains(name), _samples(name)), rel=1e-13
    )


@pytest.mark.parametrize("leaf", LEAVES)
def test_inertia_gradients_match_finite_differences(case, leaf):
    name, _, gradient, _ = case
    ours = np.asarray(getattr(gradient, leaf))
    assert np.all(np.isfinite(ours))
    inertia, gains, samples = canonical_params().inertia, _gains(name), _samples(name)

    def loss_at(value):
        return _loss(inertia._replace(**{leaf: jnp.asarray(value)}), gains, samples)

    fd = _central_differences(loss_at, getattr(inertia, leaf))
    scale = np.max(np.abs(fd))
    assert scale > 0
    np.testing.assert_allclose(ours, fd, rtol=0, atol=FD_TOLERANCE[name] * scale)


def test_gain_gradients_match_finite_differences(case):
    name, _, _, gradient = case
    inertia, gains, samples = canonical_params().inertia, _gains(name), _samples(name)
    for field in ("kp", "kd"):
        ours = np.asarray(getattr(gradient, field))
        assert np.all(np.isfinite(ours))

        def loss_at(value, field=field):
            return _loss(inertia, gains._replace(**{field: jnp.asarray(value)}), samples)

        fd = _central_differences(loss_at, getattr(gains, field))
        scale = np.max(np.abs(fd))
        np.testing.assert_allclose(ours, fd, rtol=0, atol=FD_TOLERANCE[name] * scale)
