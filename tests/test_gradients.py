"""Gradients of simulated trajectories against central finite differences.

The loss is `sum theta^2` over a rollout of the constrained model (RK4, dt = 1e-3 s)
under the paper's PD law: with stiff gains the robot holds near home (regular
motion); with zero gains it falls freely through a type I singularity (chain 2
at t = 0.379 s) and a type II one (0.423 s). The gradient with respect to every
inertia leaf and the gains comes from one compiled `jax.grad`; finite differences
from one compiled loss.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import canonical_params, home_pose

from rrr3jax.controllers import PD, Gains, JointSetpoint
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.simulate import ideal_actuation, rollout

DT = 1e-3  # [s]
NUM_STEPS = 450  # 0.45 s: through both singularities of the free fall
HOLD_STEPS = 200  # 0.2 s of the held case are in the loss
GAINS = Gains(jnp.full(3, 30.0), jnp.full(3, 3.0))  # [N m / rad], [N m s / rad]
NO_GAINS = Gains(jnp.zeros(3), jnp.zeros(3))
TARGET_STEP = np.array([0.1, -0.1, 0.05])  # [rad] target minus home angles
FD_RELATIVE_STEP = 1e-5  # of each leaf's scale
FD_TOLERANCE = 1e-5  # relative to the largest gradient entry of the leaf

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


def _target():
    model, params = ConstrainedModel(), canonical_params()
    state = model.initial_state(params, home_pose(), jnp.zeros(3))
    return model.observe(params, state).theta + TARGET_STEP


def _trajectory(inertia, gains, target):
    params = canonical_params()._replace(inertia=inertia)
    zero = jnp.zeros(3)
    return rollout(
        ConstrainedModel(),
        PD(),
        params,
        gains,
        JointSetpoint(target),
        home_pose(),
        zero,
        ideal_actuation(),
        DT,
        num_steps=NUM_STEPS,
    )


def _loss(inertia, gains, target, samples):
    """`sum theta^2` [rad^2] over the first `samples` saved samples."""
    theta = _trajectory(inertia, gains, target).theta
    weights = (jnp.arange(theta.shape[0]) < samples).astype(theta.dtype)
    return jnp.sum(weights[:, None] * theta**2)


loss = jax.jit(_loss)
loss_and_grad = jax.jit(jax.value_and_grad(_loss, argnums=(0, 1)))
trajectory = jax.jit(_trajectory)


def _inertia():
    return canonical_params().inertia


@pytest.fixture(scope="module", params=["held", "free fall"])
def case(request):
    """`(gains, samples, value, gradients)` of one case."""
    gains, samples = (GAINS, HOLD_STEPS + 1) if request.param == "held" else (NO_GAINS, NUM_STEPS + 1)
    value, gradients = loss_and_grad(_inertia(), gains, _target(), samples)
    return request.param, gains, samples, value, gradients


def _central_difference(f, x, h):
    return (f(x + h) - f(x - h)) / (2.0 * h)


def _leaf_difference(name, index, gains, samples):
    inertia = _inertia()
    value = getattr(inertia, name)
    scale = max(float(jnp.max(jnp.abs(value))), 1e-2)
    h = FD_RELATIVE_STEP * scale

    def at(x):
        changed = jnp.asarray(value).at[index].set(x) if value.ndim else jnp.asarray(x)
        return float(loss(inertia._replace(**{name: changed}), gains, _target(), samples))

    return _central_difference(at, float(value[index] if value.ndim else value), h)


def test_free_fall_passes_the_singularities():
    theta_modes = trajectory(_inertia(), NO_GAINS, _target())
    modes = np.asarray(theta_modes.working_modes)
    sign = np.asarray(theta_modes.assembly_sign)
    assert np.all(np.asarray(theta_modes.status) == 0)
    assert np.any(modes != modes[0]), "no working-mode change: no type I singularity crossed"
    assert np.any(sign != sign[0]), "no assembly change: no type II singularity crossed"
    # the margins pass through 0 between samples 1 ms apart: the closest samples are
    assert np.min(np.asarray(theta_modes.type_i_margin)) < 1e-2
    assert np.min(np.asarray(theta_modes.type_ii_margin)) < 1e-2


@pytest.mark.parametrize("name", LEAVES)
def test_inertia_gradients_match_finite_differences(case, name):
    label, gains, samples, value, (gradient, _) = case
    assert np.isfinite(float(value))
    ours = np.atleast_1d(np.asarray(getattr(gradient, name)))
    assert np.all(np.isfinite(ours))
    size = ours.size
    fd = np.array(
        [_leaf_difference(name, i if size > 1 else None, gains, samples) for i in range(size)]
    )
    scale = np.max(np.abs(fd))
    assert scale > 0
    np.testing.assert_allclose(ours, fd, rtol=0, atol=FD_TOLERANCE * scale * (10 if label == "free fall" else 1))


def test_gain_gradients_match_finite_differences(case):
    label, gains, samples, value, (_, gradient) = case
    inertia, target = _inertia(), _target()
    for field in ("kp", "kd"):
        ours = np.asarray(getattr(gradient, field))
        assert np.all(np.isfinite(ours))
        base = np.asarray(getattr(gains, field))
        h = FD_RELATIVE_STEP * max(np.max(np.abs(base)), 1.0)
        fd = []
        for i in range(3):
            def at(x, i=i):
                changed = gains._replace(**{field: jnp.asarray(base).at[i].set(x)})
                return float(loss(inertia, changed, target, samples))
            fd.append(_central_difference(at, float(base[i]), h))
        fd = np.array(fd)
        np.testing.assert_allclose(ours, fd, rtol=0, atol=FD_TOLERANCE * np.max(np.abs(fd)) * 10)
