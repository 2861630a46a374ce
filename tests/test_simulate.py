"""The closed-loop rollout: compilation, jit against eager, decimation, frozen status, energy.

Most checks use the paper model (cheap to compile); the status check drives the task
model into a type I singularity, the energy check runs the constrained model with the
same config structure the CLI tests use (so the two share one compilation).
"""

from __future__ import annotations

import copy
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_model
from helpers import canonical_data, canonical_params, canonical_path, home_pose
from jax import monitoring

from rrr3jax.controllers import PD, Gains, JointSetpoint, JointStep, NoTorque
from rrr3jax.dynamics.base import OK, TYPE_I_SINGULAR
from rrr3jax.dynamics.paper import PaperModel
from rrr3jax.dynamics.task import TaskModel
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import (
    InitialState,
    Simulation,
    batch_mesh,
    ideal_actuation,
    rollout,
    simulate,
    simulate_batch,
    with_values,
)

DT = 1e-3  # [s]
SHORT = 20  # steps of the short runs
BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


@functools.cache
def reference_robot():
    return reference_model.ReferenceRobot.from_toml(canonical_path())


def home_theta() -> np.ndarray:
    """canonical-1's actuated angles (3,) at home [rad], from the reference model."""
    robot = reference_robot()
    return reference_model.assemble(robot, np.asarray(home_pose()))[reference_model.THETA]


def paper_sim(
    kp=(2.0, 3.0, 4.0), kd=(0.2, 0.3, 0.4), pose_offset=(0.0, 0.0, 0.0), **static
) -> Simulation:
    """The paper model under PD for `SHORT` steps (strong float64 leaves throughout, so new
    values never change the compiled signature); `static` replaces static fields."""
    pose = home_pose()
    return Simulation(
        PaperModel(pose),
        PD(),
        canonical_params(),
        Gains(jnp.asarray(np.asarray(kp, float)), jnp.asarray(np.asarray(kd, float))),
        JointSetpoint(jnp.asarray(home_theta() + np.array([0.005, -0.004, 0.003]))),
        InitialState(
            pose + jnp.asarray(np.asarray(pose_offset, float)),
            jnp.asarray(np.array([0.01, 0.0, -0.02])),
        ),
        ideal_actuation(),
        jnp.asarray(DT),
        **(dict(num_steps=SHORT) | static),
    )


class CompileCounter:
    """Counts XLA backend compilations (by function name) while active."""

    def __init__(self):
        self.names = []

    def __call__(self, event, duration, **kwargs):
        if event == BACKEND_COMPILE:
            self.names.append(kwargs.get("fun_name", ""))

    def __enter__(self):
        monitoring.register_event_duration_secs_listener(self)
        return self

    def __exit__(self, *exc):
        monitoring.unregister_event_duration_listener(self)


def as_numpy(trajectory) -> dict:
    return jax.tree_util.tree_map(np.asarray, trajectory._asdict())


@functools.cache
def short_run():
    return as_numpy(simulate(paper_sim()))


# --- Compilation ------------------------------------------------------------------------------


TRACES = []


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TracedPD:
    """The paper's PD, noting every time it is traced (a Python side effect)."""

    def torque(self, gains, params, observation, reference, t):
        TRACES.append(1)
        return PD().torque(gains, params, observation, reference, t)


def gain_batch(scale: float) -> tuple[Simulation, dict]:
    """The paper-model simulation under a traced PD and a batch of 3 gains (first: the
    default gains) for `simulate_batch`."""
    kp = np.array([[2.0, 3.0, 4.0], [1.0, 1.0, 1.0], [5.0, 0.5, 2.0]])
    kd = 0.1 * kp
    kp[1:] *= scale
    return paper_sim().replace(controller=TracedPD()), {"gains.kp": kp, "gains.kd": kd}


def test_a_gain_sweep_under_vmap_compiles_once():
    """`simulate_batch` (rollout under `jax.vmap`) over a batch of gains: traced and
    compiled once; a second batch of new values (same shapes) is neither traced nor
    compiled; every member equals its unbatched `simulate` run (1e-12)."""
    TRACES.clear()
    with CompileCounter() as first:
        out = simulate_batch(*gain_batch(1.0))
    traced = len(TRACES)
    with CompileCounter() as second:
        again = simulate_batch(*gain_batch(3.0))
    assert first.names.count("jit(simulate_batch)") == 1
    assert traced > 0 and len(TRACES) == traced
    assert second.names == []
    np.testing.assert_allclose(out.theta[0], short_run()["theta"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(again.theta[0], out.theta[0])
    assert not np.allclose(again.theta[1], out.theta[1])
    single = simulate(paper_sim(kp=[5.0, 0.5, 2.0], kd=[0.5, 0.05, 0.2]))
    np.testing.assert_allclose(out.theta[2], single.theta, rtol=0, atol=1e-12)


def test_chunks_and_a_mesh_give_the_one_vmap_result():
    """Chunks of 2 of a batch of 3 (one full chunk and a remainder, `lax.map`) and a
    one-device mesh (`shard_map`) give what one vmap gives (1e-12); 2 devices: see
    `test_distributed.py`."""
    sim, batch = gain_batch(2.0)
    whole = simulate_batch(sim, batch, chunk_size=None)
    chunked = simulate_batch(sim, batch, chunk_size=2)
    sharded = simulate_batch(sim, batch, chunk_size=2, mesh=batch_mesh())
    for other in (chunked, sharded):
        np.testing.assert_allclose(other.theta, whole.theta, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(other.status, whole.status)
    assert whole.theta.shape == (3, SHORT + 1, 3)


def test_simulate_does_not_recompile_for_new_values():
    """New gains, poses, rates and dt of the same shapes reuse the compiled `simulate`."""
    short_run()  # compiled here, if no other test did
    with CompileCounter() as counter:
        sim = paper_sim(kp=[5.0, 1.0, 2.0], pose_offset=[0.01, 0.0, 0.02])
        sim = sim.replace(
            initial=sim.initial._replace(pose_rate=jnp.asarray(np.array([0.1, 0.2, 0.3]))),
            dt=jnp.asarray(2e-3),
        )
        moved = simulate(sim)
    assert counter.names == []
    assert not np.allclose(moved.theta, short_run()["theta"])


# --- Semantics of the rollout -----------------------------------------------------------------


def test_jitted_simulate_equals_eager_rollout():
    """`rollout` under `jax.disable_jit()` (op by op, the scan a Python loop; 5 steps, as
    eager dispatch is slow) agrees with the first samples of the jitted `simulate` to
    1e-12, every saved field and the final state."""
    steps = 5
    jitted = short_run()
    with jax.disable_jit():
        eager = as_numpy(rollout(paper_sim(num_steps=steps)))
    for name, value in eager.items():
        if name != "final_state":
            expected = jitted[name][: steps + 1]
            np.testing.assert_allclose(value, expected, rtol=1e-12, atol=1e-12, err_msg=name)
    final = eager["final_state"]  # deviations q from theta0, saved as theta0 + q
    theta0 = home_theta()
    np.testing.assert_allclose(
        final.position, jitted["theta"][steps] - theta0, rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(final.velocity, jitted["theta_rate"][steps], rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(eager["theta"][-1] - eager["theta"][0])) > 1e-5  # it moved


def test_save_every_takes_every_kth_sample():
    """`save_every=5` saves samples 0, 5, 10, ... of the `save_every=1` run (1e-13), and the
    same final state; the work integral too."""
    every = short_run()
    decimated = as_numpy(simulate(paper_sim(save_every=5)))
    assert decimated["t"].shape == (SHORT // 5 + 1,)
    for name, value in decimated.items():
        if name == "final_state":
            for a, b in zip(value, every[name], strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-15, err_msg=name)
        else:
            np.testing.assert_allclose(
                value, every[name][::5], rtol=1e-13, atol=1e-15, err_msg=name
            )
    np.testing.assert_allclose(decimated["t"], DT * np.arange(0, SHORT + 1, 5), rtol=1e-15)


def _gain_gradient_program(save_every: int, checkpoint: bool):
    """Compiled `d/dkp sum(theta^2)` over the saved samples of the short paper-model run."""
    sim = paper_sim(save_every=save_every, checkpoint=checkpoint)

    def loss(kp):
        trajectory = rollout(sim.replace(gains=sim.gains._replace(kp=kp)))
        return jnp.sum(trajectory.theta**2)

    return jax.jit(jax.grad(loss)).lower(sim.gains.kp).compile(), sim.gains.kp


@pytest.mark.parametrize("save_every, loops", [(SHORT, 4), (5, 5)])
def test_checkpointing_keeps_the_gradient_and_recomputes_only_with_several_blocks(
    save_every, loops
):
    """`checkpoint=True` gives the gradient of `checkpoint=False` (to 1e-12 of its
    largest entry). With one saved block of 20 steps its program has four loops: the
    steps forward, storing each step's state, and backward, recomputing each step from
    it, each a loop over groups of 5 steps around a loop over a group. With blocks of 5
    steps it has five: the blocks and their steps forward, then the blocks backward,
    each recomputing its steps from its first state and going back over them."""
    plain, kp = _gain_gradient_program(save_every, False)
    checkpointed, _ = _gain_gradient_program(save_every, True)
    expected = np.asarray(plain(kp))
    scale = np.max(np.abs(expected))
    assert scale > 1e-9
    np.testing.assert_allclose(np.asarray(checkpointed(kp)), expected, rtol=0, atol=1e-12 * scale)
    assert checkpointed.as_text().count(" while(") == loops


@pytest.mark.parametrize(
    "options, message",
    [
        (dict(num_steps=0), "num_steps=0 must be a positive multiple of save_every=1"),
        (dict(num_steps=10, save_every=3), "num_steps=10 must be a positive multiple"),
        (dict(num_steps=10, control="held"), "unknown control mode 'held'"),
    ],
)
def test_bad_static_options_are_value_errors(options, message):
    with pytest.raises(ValueError, match=message):
        paper_sim(**options)


# --- A status freezes the state ---------------------------------------------------------------


@functools.cache
def falling_task_model():
    """canonical-1 falling from home with zero torque, task model, 0.4 s."""
    pose = home_pose()
    sim = Simulation(
        TaskModel(),
        NoTorque(),
        canonical_params(),
        Gains(jnp.zeros(3), jnp.zeros(3)),
        JointSetpoint(jnp.zeros(3)),
        InitialState(pose, jnp.zeros(3)),
        ideal_actuation(),
        jnp.asarray(DT),
        num_steps=400,
    )
    trajectory = simulate(sim)
    return as_numpy(trajectory)


@functools.cache
def reference_fall():
    """The independent SciPy model of the same fall: samples up to 0.3 s and the type I
    event times of each chain."""
    robot = reference_model.ReferenceRobot.from_toml(canonical_path())
    pose, rate = reference_model.read_initial_state(canonical_path())
    q0 = reference_model.assemble(robot, pose)
    qd0 = reference_model.velocities(robot, q0, rate)
    return reference_model.simulate(
        robot, q0, qd0, np.array([0.0, 0.3, 0.39]), rtol=1e-11, atol=1e-11
    )


def test_a_status_freezes_the_state():
    """The task model stops at chain 3's type I singularity (the SciPy model crosses it at
    t = 0.3794 s): its status turns TYPE_I_SINGULAR when the margin falls below
    `type_i_threshold`, a few ms before, and from that sample on the status is kept and
    the state is the last good one, finite, in every later sample."""
    run = falling_task_model()
    status = run["status"]
    bad = np.flatnonzero(status != OK)
    assert bad.size, "the fall never left OK"
    first = bad[0]
    event = reference_fall()["type_i_times"]
    assert [len(times) for times in event] == [0, 0, 1]  # chain 3 alone
    assert event[2][0] - 0.015 < run["t"][first] <= event[2][0] + 1e-3
    assert status[first] == TYPE_I_SINGULAR
    np.testing.assert_array_equal(status[first:], status[first])
    assert np.all(status[:first] == OK)
    for name in ("theta", "theta_rate", "pose", "pose_rate", "energy", "work", "tau"):
        frozen = run[name][first - 1 :]
        assert np.all(np.isfinite(frozen)), name
        # The state (pose, pose_rate, work) is kept bit for bit; what is computed from it
        # may differ in the last bit between SIMD lanes of the vmapped samples.
        exact = name in ("pose", "pose_rate", "work")
        np.testing.assert_allclose(
            frozen,
            np.broadcast_to(frozen[0], frozen.shape),
            rtol=0 if exact else 1e-14,
            atol=0,
            err_msg=name,
        )
    np.testing.assert_array_equal(run["final_state"].position, run["pose"][first - 1])
    np.testing.assert_array_equal(run["final_state"].velocity, run["pose_rate"][first - 1])
    # Chain 3 is the one at its threshold: its elbow |sin(psi - theta)| is the smallest,
    # within one step's change (about 0.015) of the threshold.
    robot = reference_model.ReferenceRobot.from_toml(canonical_path())
    margins = np.abs(np.sin(reference_model.assemble(robot, run["pose"][first - 1])[3:6]))
    threshold = TaskModel().type_i_threshold
    assert np.argmin(margins) == 2 and threshold <= margins[2] < threshold + 0.03
    # Before the singularity the motion is the reference model's (1e-8 m at t = 0.3 s).
    np.testing.assert_allclose(run["pose"][300], reference_fall()["pose"][1], rtol=0, atol=1e-8)


# --- Energy balance ---------------------------------------------------------------------------


def pd_config(**controller) -> dict:
    """canonical-1 (constrained full model) under PD for 0.05 s; the CLI tests run the same."""
    data = copy.deepcopy(canonical_data())
    data["controller"] = dict(kind="pd", kp=2.0, kd=0.2, **controller)
    data["simulation"] = dict(duration=0.05, dt=0.001)
    return data


def test_constrained_model_energy_balance_under_pd():
    """`E - E0 = int tau . thetadot dt` for the constrained model under PD (1e-9 J; RK4's
    error on this 50-step run is far below), and E changes by far more than that."""
    run = as_numpy(simulate(Simulation.from_config(config_from_dict(pd_config()))))
    change = run["energy"] - run["energy"][0]
    np.testing.assert_allclose(change, run["work"], rtol=0, atol=1e-9)
    assert np.max(np.abs(change)) > 1e-3
    assert np.all(run["status"] == OK) and np.max(run["closure"]) < 1e-12


# --- Simulations built from configs ------------------------------------------------------------


def test_paper_model_set_points_are_absolute():
    """A config's `target_pose` (and the default hold of the initial pose) is the same
    absolute pose for the paper model as for the full model; its joint target is the
    paper model's own map of it, `theta0 + J^-1 (X - X0)` (eq. 19; theta0 and J from the
    reference model, 1e-12)."""
    data = pd_config(target_pose=[0.76, 0.44, 0.01])
    data["model"] = dict(kind="paper")
    sim = Simulation.from_config(config_from_dict(data))
    x0 = np.asarray(home_pose())
    robot = reference_robot()
    jq, jx = reference_model.reciprocal_jacobians(robot, reference_model.assemble(robot, x0))
    deviation = np.array([0.76, 0.44, 0.01]) - x0
    np.testing.assert_allclose(sim.reference.pose_target, [0.76, 0.44, 0.01], rtol=0, atol=0)
    np.testing.assert_allclose(
        sim.reference.theta,
        home_theta() + np.linalg.solve(np.diag(jq), jx @ deviation),
        rtol=0,
        atol=1e-12,
    )
    del data["controller"]["target_pose"]
    held = Simulation.from_config(config_from_dict(data)).reference
    np.testing.assert_allclose(held.pose_target, x0, atol=0)
    np.testing.assert_allclose(held.theta, home_theta(), atol=1e-12)


def test_joint_step_is_the_same_step_for_the_paper_and_the_full_model():
    """`controller.joint_step` aims both models at the initial joint angles plus the step
    (theta0 from the reference model, 1e-12), and a swept initial pose moves the target
    with it (`with_values` refreshes `JointStep.theta`)."""
    data = pd_config(joint_step=[0.005, -0.004, 0.003])
    targets = []
    for model in (dict(kind="paper"), dict(kind="full", formulation="task")):
        data["model"] = model
        sim = Simulation.from_config(config_from_dict(data))
        assert isinstance(sim.reference, JointStep)
        targets.append(np.asarray(sim.reference.theta))
    for target in targets:
        np.testing.assert_allclose(
            target, home_theta() + [0.005, -0.004, 0.003], rtol=0, atol=1e-12
        )
    moved_pose = np.asarray(home_pose()) + [0.02, -0.01, 0.03]
    moved = with_values(sim, {"initial.pose": moved_pose}).reference.theta
    robot = reference_robot()
    moved_theta = reference_model.assemble(robot, moved_pose)[reference_model.THETA]
    np.testing.assert_allclose(moved, moved_theta + [0.005, -0.004, 0.003], rtol=0, atol=1e-12)


def test_paper_model_tracks_a_trajectory():
    """The paper model takes a circle trajectory: its PD torque at t = 0, from rest, is
    `Kp (theta_d - theta0) + Kd thetadot_d` with the exact inverse kinematics of the
    circle's start and its rates, against the absolute start angles (reference model,
    1e-12)."""
    circle = dict(kind="circle", center=[0.75, 0.43], radius=0.02, period=1.0)
    data = pd_config(trajectory=circle)
    data["model"] = dict(kind="paper")
    data["simulation"] = dict(duration=0.005, dt=0.001)
    trajectory = as_numpy(simulate(Simulation.from_config(config_from_dict(data))))
    robot, theta = reference_robot(), reference_model.THETA
    start = reference_model.assemble(robot, [0.77, 0.43, 0.0])
    rate = reference_model.velocities(robot, start, [0.0, 0.02 * 2 * np.pi, 0.0])[theta]
    np.testing.assert_allclose(trajectory["theta"][0], home_theta(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        trajectory["tau"][0], 2.0 * (start[theta] - home_theta()) + 0.2 * rate, rtol=0, atol=1e-12
    )
    assert np.all(trajectory["status"] == OK)
