"""The `Simulation` pytree: its public `step` against `rollout`, leaves by dotted name, batches.

The paper model under PD keeps the compilations cheap; the reference's joint angles after
a changed geometry are checked against a config built with that geometry.
"""

from __future__ import annotations

import copy
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model
from helpers import canonical_data, canonical_path

from rrr3jax.controllers import JointSetpoint
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import (
    Simulation,
    batch_axes,
    init,
    leaf_names,
    resolve,
    rollout,
    simulate,
    simulate_batch,
    step,
    with_values,
)

HOME_THETA = reference_model.assemble(
    reference_model.ReferenceRobot.from_toml(canonical_path()), canonical_data()["initial"]["pose"]
)[reference_model.THETA]
"""canonical-1's actuated angles at home [rad] (the independent reference model)."""
TARGET = (HOME_THETA + [0.005, -0.004, 0.003]).tolist()  # [rad]


def config_data(kind="paper", **controller) -> dict:
    data = copy.deepcopy(canonical_data())
    data["model"] = dict(kind=kind)
    data["controller"] = dict(kind="pd", kp=[2.0, 3.0, 4.0], kd=[0.2, 0.3, 0.4], **controller)
    data["simulation"] = dict(duration=0.006, dt=0.001, save_every=2)
    return data


@functools.cache
def paper_sim() -> Simulation:
    """canonical-1, paper model, PD to a joint target, 6 steps saved every 2."""
    return Simulation.from_config(config_from_dict(config_data(target_joints=TARGET)))


def test_step_by_step_is_the_rollout():
    """`init` then `step` six times reaches `rollout`'s final state, and its saved samples
    are the states after steps 2, 4 and 6, bit for bit."""
    sim = paper_sim()
    trajectory = simulate(sim)
    jitted = jax.jit(step)
    state = init(sim)
    observed = [sim.model.observe(sim.params, state.phase).theta]
    for k in range(1, sim.num_steps + 1):
        state = jitted(sim, state)
        if k % sim.save_every == 0:
            observed.append(sim.model.observe(sim.params, state.phase).theta)
    assert int(state.index) == sim.num_steps and int(state.status) == 0
    np.testing.assert_allclose(state.phase.position, trajectory.final_state.position, atol=1e-15)
    np.testing.assert_allclose(np.stack(observed), trajectory.theta, rtol=0, atol=1e-15)
    np.testing.assert_allclose(trajectory.t, [0.0, 0.002, 0.004, 0.006], atol=1e-15)
    assert np.max(np.abs(trajectory.theta[-1] - trajectory.theta[0])) > 1e-6  # it moved


def test_names_come_from_the_tree():
    sim = paper_sim()
    names = leaf_names(sim)
    for name in ("geometry.base", "inertia.platform_mass", "gravity", "gains.kp", "gains.kd"):
        assert name in names
    assert {"initial.pose", "initial.pose_rate", "actuation.torque_limit"} <= set(names)
    # The reference's own fields: a joint set point has `theta` and nothing else.
    assert [n for n in names if n.startswith("reference.")] == ["reference.theta"]
    assert "actuation.key" not in names and "dt" not in names  # not floats / shared
    posed = Simulation.from_config(config_from_dict(config_data(target_pose=[0.76, 0.44, 0])))
    assert [n for n in leaf_names(posed) if n.startswith("reference.")] == [
        "reference.pose_target",
        "reference.theta",
    ]


@pytest.mark.parametrize(
    "name, full, shape",
    [
        ("kp[1]", "gains.kp[1]", ()),
        ("params.inertia.platform_mass", "inertia.platform_mass", ()),
        ("geometry.base[2]", "geometry.base[2]", (2,)),
        ("initial_pose", "initial.pose", (3,)),  # the name of earlier releases
    ],
)
def test_resolve_accepts_short_prefixed_and_old_names(name, full, shape):
    leaf = resolve(paper_sim(), name)
    assert (leaf.name, leaf.shape) == (full, shape)


@pytest.mark.parametrize(
    "name, message",
    [
        ("gains.kq", "unknown leaf 'gains.kq'; did you mean 'gains.kp'"),
        ("mass", "unknown leaf 'mass'"),  # not a unique last part
        ("gains.kp[3]", r"index \[3\] out of range for gains.kp of shape \(3,\)"),
    ],
)
def test_resolve_rejects_unknown_names_with_a_hint(name, message):
    with pytest.raises(ValueError, match=message):
        resolve(paper_sim(), name)


def test_with_values_sets_parts_broadcasts_and_checks_shapes():
    sim = paper_sim()
    changed = with_values(sim, {"kp[1]": 7.0, "gains.kd": 0.5, "initial.pose_rate": [1, 2, 3]})
    np.testing.assert_array_equal(changed.gains.kp, [2.0, 7.0, 4.0])
    np.testing.assert_array_equal(changed.gains.kd, [0.5, 0.5, 0.5])
    np.testing.assert_array_equal(changed.initial.pose_rate, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(sim.gains.kp, [2.0, 3.0, 4.0])  # the original is kept
    with pytest.raises(ValueError, match=r"gains.kp: the value must be a number or of shape"):
        with_values(sim, {"gains.kp": [1.0, 2.0]})
    with pytest.raises(ValueError, match="a leaf is set twice"):
        with_values(sim, {"kp": 1.0, "gains.kp": 2.0})


def test_a_changed_geometry_moves_the_reference_joints_as_a_config_would():
    """A pose set point of the full model: setting a proximal length recomputes the joint
    target, equal (1e-12 rad) to that of a config written with the new length."""
    data = config_data(kind="full", target_pose=[0.76, 0.44, 0.01])
    sim = Simulation.from_config(config_from_dict(data))
    longer = with_values(sim, {"geometry.proximal_length[0]": 0.45})
    data["geometry"]["proximal"] = [0.45, *data["geometry"]["proximal"][1:]]
    expected = Simulation.from_config(config_from_dict(data)).reference.theta
    np.testing.assert_allclose(longer.reference.theta, expected, rtol=0, atol=1e-12)
    assert np.max(np.abs(longer.reference.theta - sim.reference.theta)) > 1e-3
    kept = with_values(sim, {"geometry.proximal_length[0]": 0.45, "reference.theta": 0.1})
    np.testing.assert_array_equal(kept.reference.theta, [0.1, 0.1, 0.1])


def test_a_batch_is_each_of_its_elements_simulated_alone():
    """`simulate_batch` in one vmap, in chunks (`lax.map`), and `jax.vmap` of `rollout`
    over `batch_axes` all give each element's own `simulate`, to rounding."""
    sim = paper_sim()
    kp = np.array([[2.0, 3.0, 4.0], [1.0, 1.0, 1.0], [5.0, 0.5, 2.0]])
    target = HOME_THETA + np.array([[0.005, -0.004, 0.003], [0.0, 0.0, 0.0], [-0.01, 0.01, 0.0]])
    batch = {"gains.kp": kp, "reference.theta": target}
    alone = [simulate(with_values(sim, {n: v[i] for n, v in batch.items()})) for i in range(3)]
    expected = np.stack([a.theta for a in alone])
    one_vmap = simulate_batch(sim, batch)
    chunked = simulate_batch(sim, batch, chunk_size=2)
    stacked = sim.replace(
        gains=sim.gains._replace(kp=jnp.asarray(kp)), reference=JointSetpoint(jnp.asarray(target))
    )
    axes = batch_axes(sim, ["gains.kp", "reference.theta"])
    mapped = jax.jit(jax.vmap(rollout, in_axes=(axes,)))(stacked)
    for result in (one_vmap, chunked, mapped):
        np.testing.assert_allclose(result.theta, expected, rtol=0, atol=1e-14)
    assert len({float(np.abs(a.theta[-1]).sum()) for a in alone}) == 3  # three outcomes
    with pytest.raises(ValueError, match="values of one leading size B"):
        simulate_batch(sim, {"gains.kp": kp, "gains.kd": kp[:2]})


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(num_steps=0), "num_steps=0 must be a positive multiple of save_every=2"),
        (dict(num_steps=7), "num_steps=7 must be a positive multiple"),
        (dict(control="held"), "unknown control mode 'held'"),
        (dict(integrator="rk5"), "unknown integrator 'rk5'"),
    ],
)
def test_a_simulation_rejects_bad_static_fields(changes, message):
    with pytest.raises(ValueError, match=message):
        paper_sim().replace(**changes)


def test_sensor_noise_in_a_config_makes_the_control_sampled():
    noisy = Simulation.from_config(config_from_dict(config_data(noise_std=[1e-3, 0.0, 0.0])))
    assert (paper_sim().control, noisy.control) == ("continuous", "sampled")
    np.testing.assert_array_equal(noisy.actuation.noise_std, [1e-3, 0.0, 0.0])
