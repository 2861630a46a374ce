"""Throughput of rrr3jax against MuJoCo, NumPy and SciPy on this machine, in one run.

    python benchmarks/throughput.py            # everything (about 45 min on 2 cores)
    python benchmarks/throughput.py --quick    # smoke run: few batches, one repeat
    python benchmarks/throughput.py --sections grid mujoco report
    python benchmarks/throughput.py --sections report   # rewrite the page, measure nothing

Sections (each writes `benchmarks/results/throughput_<section>.json`, with the machine,
the commit and the date; `report` turns whatever is there into `throughput.md` and
`throughput.png`, see `throughput_report.py`):

- `grid`: rrr3jax's task, constrained and paper models
  (`rrr3jax.simulation.simulate_batch` over the robots' set points, default chunks),
  float64 and float32, batches 1 to 16384, one device: trace+lower and
  compile timed apart from the run; the run's median over repeats.
- `compile`: trace+lower and XLA compile of each model at batch 1024 (float64),
  `COMPILE_REPEATS` times from cleared caches (`jax.clear_caches()`): the compile
  target is judged on their median (one compile can vary by a second from minute to
  minute), each beside a cold compile of a fixed reference program that is not
  rrr3jax, whose ratio compares runs on faster and slower machines.
- `devices`: the same in a subprocess with two host devices
  (`--xla_force_host_platform_device_count=2`), `simulate_batch(mesh=batch_mesh())`
  splitting the batch over both, against one device of that process.
- `mujoco`: `mujoco.rollout` with nthread = 2 (and 1) on the exported robot.
- `numpy`: NumPy loops, vectorized NumPy and SciPy `solve_ivp`, batch 1 and 64.
- `accuracy`: max joint-angle error over 1 s of every simulator at dt = 1e-3
  against rrr3jax's `ConstrainedModel` at dt = 1e-4 (RK4, float64).
- `gradients`: `jax.grad` of a 1 s rollout loss in 13 leaves against the forward
  pass, and against 26 batched MuJoCo rollouts of central finite differences.
- `memory`: XLA's memory analysis of that gradient for 1e3 to 1e5 steps, with
  and without `Simulation(checkpoint=True)`.
- `bound`: see `bound.py` (XLA cost analysis, transcendental costs, HLO op counts,
  step parts, prototypes).
- `extras`: the batch in cache-sized chunks (`lax.map(..., batch_size=)`) against
  one vmap, and JAX's persistent compilation cache (see `bound.py`).

Other processes on the machine disturb the timings: every result records the load
average before and after, and the CPU time per wall second of each run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import baselines  # noqa: E402
import common  # noqa: E402
import ours  # noqa: E402
from common import DT, HORIZON, NUM_STEPS, REFERENCE_DT, load_average, measure  # noqa: E402

SECTIONS = (
    "grid",
    "compile",
    "devices",
    "mujoco",
    "numpy",
    "accuracy",
    "gradients",
    "memory",
    "bound",
    "extras",
    "report",
)
BATCHES = (1, 64, 1024, 4096, 16384)
QUICK_BATCHES = (1, 64)


def timed(run, budget_s: float, max_repeats: int, first: float | None = None) -> dict:
    """A warm-up call (unless its time `first` is given: the caller made it), then as many
    repeats as fit in `budget_s` (1 to `max_repeats`); their median. A warm-up of more
    than half the budget is the one measurement (compiled code is warm after its first
    call, MuJoCo has nothing to warm)."""
    if first is None:
        result = measure(run, 1, warmup=0)
        first = result["median_s"]
        if first > budget_s / 2:
            return result | dict(warmup_s=None)
    repeats = int(min(max_repeats, max(1, budget_s // max(first, 1e-9))))
    result = measure(run, repeats, warmup=0)
    result["warmup_s"] = first
    return result


def _row(simulator: str, batch: int, timing: dict, **extra) -> dict:
    return dict(
        simulator=simulator,
        batch=batch,
        **extra,
        **timing,
        **common.throughput(batch, timing["median_s"]),
        load_average=load_average(),
    )


def _grid_rows(kinds, dtypes, batches, repeats, budget, devices=1, mesh=None):
    rows = []
    for dtype in dtypes:
        for kind in kinds:
            for batch in batches:
                sim, values = ours.batched(kind, dtype, batch)
                if mesh is not None:
                    sim, values = _shard(sim, values, mesh)
                compiled, compile_times = ours.compile_rollout(sim, values, mesh=mesh)
                start = time.perf_counter()
                output = jax.block_until_ready(compiled(sim, values))
                first = time.perf_counter() - start
                timing = timed(
                    lambda c=compiled, s=sim, v=values: jax.block_until_ready(c(s, v)),
                    budget,
                    repeats,
                    first,
                )
                leaf = jax.tree_util.tree_leaves(output)[0]
                rows.append(
                    _row(
                        f"rrr3jax-{kind}",
                        batch,
                        timing,
                        model=kind,
                        dtype=dtype,
                        devices=devices,
                        state_dtype=ours.state_dtype(output),
                        output_devices=len(leaf.sharding.device_set),
                        final_pose_robot0=ours.final_pose(output)[0].tolist(),
                        **compile_times,
                    )
                )
                print(_summary(rows[-1]), flush=True)
    return rows


def _summary(row: dict) -> str:
    keys = ("simulator", "dtype", "batch", "devices", "nthread")
    label = " ".join(f"{row[k]}" for k in keys if k in row)
    extra = f" compile {row['compile_s']:.1f} s" if "compile_s" in row else ""
    return (
        f"{label}: {row['median_s']:.4g} s, {row['robot_steps_per_s']:.3g} robot-steps/s"
        f" (cpu/wall {row['cpu_per_wall']}){extra}, load {row['load_average'][0]}"
    )


def _shard(sim, values, mesh):
    """`sim` replicated over the devices of `mesh`, the batch's `values` split over them."""
    from jax.sharding import NamedSharding, PartitionSpec

    sim = jax.device_put(sim, NamedSharding(mesh, PartitionSpec()))
    values = jax.device_put(values, NamedSharding(mesh, PartitionSpec("batch")))
    return sim, values


def section_grid(quick: bool) -> dict:
    """float64 at every batch; float32 up to batch 4096 (the largest batch of the slow
    models alone would take minutes per row)."""
    batches = QUICK_BATCHES if quick else BATCHES
    repeats, budget = (1, 5.0) if quick else (5, 40.0)
    rows = _grid_rows(ours.KINDS, ("float64",), batches, repeats, budget)
    rows += _grid_rows(ours.KINDS, ("float32",), [b for b in batches if b <= 4096], repeats, budget)
    return dict(rows=rows)


COMPILE_REPEATS = 5
COMPILE_BATCH = 1024


def _double_pendulum_rollout(state):
    """The machine's reference program (never change it): 1000 RK4 steps of dt 1e-3 of a
    unit double pendulum from `state` (4,) = (angles, rates), the scan unrolled 4 times to
    give XLA a program of some size; independent of rrr3jax."""

    def rates(y):
        a, b, va, vb = y
        d = a - b
        den = 3.0 - jnp.cos(2.0 * d)
        acc_a = (-3.0 * 9.81 * jnp.sin(a) - 9.81 * jnp.sin(a - 2.0 * b)) / den - 2.0 * jnp.sin(
            d
        ) * (vb**2 + va**2 * jnp.cos(d)) / den
        acc_b = (
            2.0 * jnp.sin(d) * (2.0 * va**2 + 2.0 * 9.81 * jnp.cos(a) + vb**2 * jnp.cos(d)) / den
        )
        return jnp.stack([va, vb, acc_a, acc_b])

    def step(y, _):
        k1 = rates(y)
        k2 = rates(y + 5e-4 * k1)
        k3 = rates(y + 5e-4 * k2)
        k4 = rates(y + 1e-3 * k3)
        return y + 1e-3 / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), None

    return jax.lax.scan(step, state, None, length=1000, unroll=4)[0]


def _compile_reference() -> float:
    """Cold trace+lower+compile time [s] of the reference program at `COMPILE_BATCH`, float64."""
    states = jnp.zeros((COMPILE_BATCH, 4), jnp.float64)
    start = time.perf_counter()
    jax.jit(jax.vmap(_double_pendulum_rollout)).lower(states).compile()
    return time.perf_counter() - start


def section_compile(quick: bool) -> dict:
    """Cold compiles of each model at `COMPILE_BATCH`, float64, in this warm process, each
    beside a cold compile of a fixed reference program (`_double_pendulum_rollout`), so
    that runs on machines of other speeds compare through the ratio."""
    rows = []
    for kind in ours.KINDS:
        sim, values = ours.batched(kind, "float64", COMPILE_BATCH)
        runs, references = [], []
        for _ in range(1 if quick else COMPILE_REPEATS):
            jax.clear_caches()
            runs.append(ours.compile_rollout(sim, values)[1])
            jax.clear_caches()
            references.append(_compile_reference())
        totals = [r["lower_s"] + r["compile_s"] for r in runs]
        rows.append(
            dict(
                simulator=f"rrr3jax-{kind}",
                batch=COMPILE_BATCH,
                dtype="float64",
                lower_s=[r["lower_s"] for r in runs],
                compile_s=[r["compile_s"] for r in runs],
                total_median_s=float(np.median(totals)),
                total_min_s=min(totals),
                total_max_s=max(totals),
                reference_s=references,
                over_reference_median=float(np.median(np.divide(totals, references))),
            )
        )
        print(
            f"compile {kind}: {sorted(round(t, 2) for t in totals)} s "
            f"(reference program {sorted(round(t, 2) for t in references)} s)",
            flush=True,
        )
    return dict(rows=rows)


def section_devices(quick: bool) -> dict:
    """Runs `--worker devices` in a subprocess with two host devices."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    command = [sys.executable, __file__, "--worker", "devices"] + (["--quick"] if quick else [])
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    sys.stderr.write(done.stderr[-4000:])
    if done.returncode:
        raise RuntimeError(f"devices worker failed ({done.returncode})")
    return json.loads(done.stdout.strip().splitlines()[-1])


def worker_devices(quick: bool) -> dict:
    devices = jax.devices()
    if len(devices) < 2:
        raise RuntimeError(
            "the devices worker needs XLA_FLAGS=--xla_force_host_platform_device_count=2"
        )
    from rrr3jax.simulation import batch_mesh

    mesh = batch_mesh(devices[:2])
    batches = (1024,) if quick else (1024, 4096, 16384)
    repeats, budget = (1, 5.0) if quick else (5, 40.0)
    rows = []
    for batch in batches:
        for kind in ("task", "constrained") if batch <= 4096 else ("task",):
            one = _grid_rows((kind,), ("float64",), (batch,), repeats, budget, devices=1)
            two = _grid_rows((kind,), ("float64",), (batch,), repeats, budget, devices=2, mesh=mesh)
            difference = float(
                np.max(
                    np.abs(np.subtract(one[0]["final_pose_robot0"], two[0]["final_pose_robot0"]))
                )
            )
            two[0]["speedup_over_one_device"] = one[0]["median_s"] / two[0]["median_s"]
            two[0]["final_pose_difference"] = difference
            rows += one + two
    return dict(devices=[str(d) for d in devices], rows=rows)


def section_mujoco(quick: bool) -> dict:
    params, home = ours.robot("float64")
    rows = []
    batches = QUICK_BATCHES if quick else BATCHES
    for nthread in (2, 1):
        simulator = baselines.Mujoco(params, np.asarray(home), DT, nthread=nthread)
        try:
            for batch in batches if nthread == 2 else (min(batches[-1], 1024),):
                targets = np.asarray(ours.set_points("float64", batch))
                timing = timed(
                    lambda s=simulator, t=targets: s.final_theta(t, NUM_STEPS),
                    5.0 if quick else 40.0,
                    1 if quick else 5,
                )
                final = simulator.final_theta(targets, NUM_STEPS)
                rows.append(
                    _row(
                        "mujoco",
                        batch,
                        timing,
                        nthread=nthread,
                        dtype="float64",
                        final_theta_robot0=final[0].tolist(),
                    )
                )
                print(_summary(rows[-1]), flush=True)
        finally:
            simulator.close()
    return dict(
        rows=rows,
        integrator="RK4",
        timestep=DT,
        xml_actuators="position kp=20 kv=2",
        chunk=baselines.MUJOCO_CHUNK,
    )


def section_numpy(quick: bool) -> dict:
    params, home = ours.robot("float64")
    home = np.asarray(home)
    robot = baselines.reference_robot()
    theta_home = ours.joint_angles(home[None])[0]
    rows = []
    plans = [
        ("numpy-loop", (1,) if quick else (1, 64)),
        ("numpy-vectorized", (1, 64) if quick else (1, 64, 1024)),
        ("numpy-reference-rk4", (1,)),
        ("scipy-rk45", (1,) if quick else (1, 64)),
    ]
    for simulator, batches in plans:
        for batch in batches:
            targets = np.asarray(ours.set_points("float64", batch))
            info = {}

            def run(simulator=simulator, targets=targets, info=info):
                if simulator == "numpy-loop":
                    return baselines.numpy_loop(params, home, targets, DT, NUM_STEPS)
                if simulator == "numpy-vectorized":
                    return baselines.numpy_vectorized(params, home, targets, DT, NUM_STEPS)
                if simulator == "numpy-reference-rk4":
                    return baselines.reference_rk4(robot, home, theta_home, targets, DT, NUM_STEPS)
                final, info["nfev"] = baselines.scipy_rk45(
                    robot, home, theta_home, targets, HORIZON
                )
                return final

            timing = measure(run, 1 if quick or batch > 1 else 3, warmup=0)
            final = run() if batch == 1 else None
            rows.append(
                _row(
                    simulator,
                    batch,
                    timing,
                    dtype="float64",
                    nfev_mean=float(np.mean(info["nfev"])) if info else None,
                    final_theta_robot0=None if final is None else final[0].tolist(),
                )
            )
            print(_summary(rows[-1]), flush=True)
    return dict(rows=rows)


def section_accuracy(quick: bool) -> dict:
    """Max |theta - theta_reference| over 1 s, sampled every 1 ms."""
    reference = ours.theta_trajectory(
        "constrained", "float64", REFERENCE_DT, int(round(HORIZON / REFERENCE_DT)), 10
    )
    params, home = ours.robot("float64")
    home = np.asarray(home)
    target = np.asarray(ours.set_points("float64", 1))[-1]
    theta_home = ours.joint_angles(home[None])[0]
    robot = baselines.reference_robot()
    times = np.arange(NUM_STEPS + 1) * DT
    results = {}

    def record(name, theta, **extra):
        error = np.abs(np.asarray(theta, np.float64) - reference)
        results[name] = dict(
            max_theta_error_rad=float(np.max(error)),
            final_theta_error_rad=float(np.max(error[-1])),
            **extra,
        )
        print(f"accuracy {name}: {results[name]['max_theta_error_rad']:.3g} rad", flush=True)

    for kind in ours.KINDS:
        for dtype in ("float64", "float32"):
            record(f"rrr3jax-{kind}-{dtype}", ours.theta_trajectory(kind, dtype, DT, NUM_STEPS, 1))
    simulator = baselines.Mujoco(params, home, DT)
    record("mujoco", simulator.trajectory(target, NUM_STEPS))
    simulator.close()
    record("numpy-task-rk4", baselines.numpy_trajectory(params, home, target, DT, NUM_STEPS))
    if not quick:
        record(
            "numpy-reference-rk4",
            baselines.reference_rk4(robot, home, theta_home, [target], DT, NUM_STEPS, save=True),
        )
    theta, nfev = baselines.scipy_rk45(robot, home, theta_home, [target], HORIZON, t_eval=times)
    record("scipy-rk45-rtol1e-8", theta, nfev=nfev[0])
    theta, nfev = baselines.scipy_rk45(
        robot,
        home,
        theta_home,
        [target],
        HORIZON,
        t_eval=times,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    record("scipy-dop853-rtol1e-12 (checks the reference)", theta, nfev=nfev[0])
    return dict(
        reference=f"rrr3jax ConstrainedModel, RK4, dt = {REFERENCE_DT} s, float64",
        samples=len(times),
        results=results,
    )


GRADIENT_VARIANTS = (  # (model, reverse/forward mode, checkpoint, batch)
    ("task", "reverse", False, 1),
    ("task", "reverse", True, 1),
    ("task", "forward", False, 1),
    ("constrained", "reverse", False, 1),
    ("constrained", "reverse", True, 1),
    ("task", "reverse", True, 64),
)


def _gradient_row(kind, mode, checkpoint, batch, quick):
    """Forward and gradient times of the loss; per-robot gradients vmapped for batch > 1."""
    p = jnp.asarray(ours.parameter_vector())
    points = (
        jnp.broadcast_to(p, (batch, p.size)) * (1.0 + 0.01 * jnp.linspace(0, 1, batch))[:, None]
    )
    loss = ours.make_loss(kind, NUM_STEPS, checkpoint=checkpoint)
    gradient = jax.grad(loss) if mode == "reverse" else jax.jacfwd(loss)
    if batch == 1:
        points = p
        functions = (("forward", jax.jit(loss)), ("gradient", jax.jit(gradient)))
    else:
        functions = (
            ("forward", jax.jit(jax.vmap(loss))),
            ("gradient", jax.jit(jax.vmap(gradient))),
        )
    row = dict(
        kind=kind,
        mode=mode,
        checkpoint=checkpoint,
        batch=batch,
        leaves=list(ours.GRADIENT_LEAVES),
        parameters=int(p.size),
    )
    calls, first = {}, 0.0
    for name, fn in functions:
        start = time.perf_counter()
        compiled = fn.lower(points).compile()
        row[f"{name}_compile_s"] = time.perf_counter() - start
        start = time.perf_counter()
        value = np.asarray(jax.block_until_ready(compiled(points)))
        first += time.perf_counter() - start
        row[f"{name}_value"] = (value if batch == 1 else value[0]).tolist()
        calls[name] = lambda c=compiled: jax.block_until_ready(c(points))
    # forward and gradient alternated: the machine's speed drifts, and a forward median
    # timed in a block of its own can come out 2x its usual and make the ratio look met
    rounds = 1 if quick else int(min(15, max(3, 20.0 // first)))
    for name, timing in common.alternated(calls, rounds).items():
        row[f"{name}_s"], row[f"{name}_times_s"] = timing["median_s"], timing["times_s"]
        row[f"{name}_fastest_s"] = timing["fastest_s"]
    row["gradient_over_forward"] = row["gradient_s"] / row["forward_s"]
    row["gradient_over_forward_fastest"] = row["gradient_fastest_s"] / row["forward_fastest_s"]
    row["load_average"] = load_average()
    print(
        f"gradient {kind} {mode} checkpoint={checkpoint} B={batch}: forward "
        f"{row['forward_s']:.3g} s, gradient {row['gradient_s']:.3g} s "
        f"({row['gradient_over_forward']:.2f}x)",
        flush=True,
    )
    return row


def _own_fd(kind, quick) -> dict:
    """Central differences of our rollout: the 26 perturbed rollouts as one batch."""
    p = np.asarray(ours.parameter_vector())
    loss = ours.make_loss(kind, NUM_STEPS)
    steps = 1e-5 * np.maximum(np.abs(p), 1e-3)
    points = jnp.asarray(np.concatenate([p + np.diag(steps), p - np.diag(steps)]))
    batched = jax.jit(jax.vmap(loss)).lower(points).compile()
    values = np.asarray(batched(points))
    timing = timed(
        lambda: jax.block_until_ready(batched(points)), 5.0 if quick else 20.0, 1 if quick else 7
    )
    gradient = np.asarray(jax.jit(jax.grad(loss))(jnp.asarray(p)))
    fd = (values[:13] - values[13:]) / (2 * steps)
    return dict(
        kind=f"{kind}-fd",
        rollouts=26,
        fd26_batched_s=timing["median_s"],
        fd_gradient=fd.tolist(),
        autodiff_gradient=gradient.tolist(),
        fd_relative_difference=float(np.max(np.abs(fd - gradient)) / np.max(np.abs(fd))),
    )


def section_gradients(quick: bool) -> dict:
    variants = GRADIENT_VARIANTS[:2] if quick else GRADIENT_VARIANTS
    rows = [_gradient_row(*variant, quick) for variant in variants]
    rows += [_own_fd(kind, quick) for kind in ("task", "constrained")]
    rows.append(_mujoco_fd(quick))
    mujoco_fd, task_gradient = (
        np.asarray(rows[-1]["fd_gradient"]),
        np.asarray(rows[-3]["autodiff_gradient"]),
    )
    rows[-1]["relative_difference_to_task_autodiff"] = float(
        np.max(np.abs(mujoco_fd - task_gradient)) / np.max(np.abs(task_gradient))
    )
    return dict(rows=rows, loss="|theta(1 s) - theta_set|^2 + 0.01 |thetadot(1 s)|^2")


def _mujoco_fd(quick: bool) -> dict:
    params, home = ours.robot("float64")
    p = ours.parameter_vector()
    target = np.asarray(ours.set_points("float64", 1))[-1]
    steps = 1e-5 * np.maximum(np.abs(p), 1e-3)
    points = np.concatenate([p + np.diag(steps), p - np.diag(steps)])
    simulator = baselines.Mujoco(params, np.asarray(home), DT)
    try:
        models = simulator.perturbed_models(points)

        def run():
            final = simulator.final_states(models, target, NUM_STEPS)
            return np.sum((final[:, :3] - target) ** 2, 1) + 0.01 * np.sum(final[:, 3:] ** 2, 1)

        timing = timed(run, 5.0 if quick else 20.0, 1 if quick else 7)
        values = run()
        forward = timed(lambda: simulator.final_states(models[:1], target, NUM_STEPS), 2.0, 5)
    finally:
        simulator.close()
    row = dict(
        kind="mujoco-fd",
        rollouts=26,
        nthread=2,
        fd26_batched_s=timing["median_s"],
        forward_s=forward["median_s"],
        fd_gradient=((values[:13] - values[13:]) / (2 * steps)).tolist(),
    )
    print(f"mujoco finite differences: 26 rollouts {row['fd26_batched_s']:.3g} s", flush=True)
    return row


def section_memory(quick: bool) -> dict:
    p = jnp.asarray(ours.parameter_vector())
    horizons = (1000, 10000) if quick else (1000, 10000, 100000)
    rows = []
    for num_steps in horizons:
        for checkpoint, save_every in ((False, num_steps), (True, num_steps), (True, 100)):
            loss = ours.make_loss("task", num_steps, checkpoint=checkpoint, save_every=save_every)
            start = time.perf_counter()
            compiled = jax.jit(jax.grad(loss)).lower(p).compile()
            compile_s = time.perf_counter() - start
            analysis = compiled.memory_analysis()
            sizes = {
                name: int(getattr(analysis, name))
                for name in (
                    "temp_size_in_bytes",
                    "argument_size_in_bytes",
                    "output_size_in_bytes",
                    "alias_size_in_bytes",
                    "generated_code_size_in_bytes",
                )
            }
            run_s = None
            if num_steps <= (10000 if quick else 100000):
                run_s = measure(lambda c=compiled: jax.block_until_ready(c(p)), 1, warmup=0)[
                    "median_s"
                ]
            rows.append(
                dict(
                    num_steps=num_steps,
                    checkpoint=checkpoint,
                    save_every=save_every,
                    compile_s=compile_s,
                    run_s=run_s,
                    **sizes,
                    total_bytes=sizes["temp_size_in_bytes"]
                    + sizes["argument_size_in_bytes"]
                    + sizes["output_size_in_bytes"],
                )
            )
            print(
                f"memory {num_steps} steps checkpoint={checkpoint} save_every={save_every}: "
                f"temp {sizes['temp_size_in_bytes'] / 1e6:.1f} MB, run {run_s} s",
                flush=True,
            )
    return dict(rows=rows, model="task", what="jax.grad of the 13-leaf loss, compiled")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few batches, one repeat")
    parser.add_argument("--sections", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    parser.add_argument("--worker", choices=("devices",), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker == "devices":
        print(json.dumps(worker_devices(args.quick), default=common._plain))
        return 0
    import bound
    import throughput_report

    functions = dict(
        grid=section_grid,
        compile=section_compile,
        devices=section_devices,
        mujoco=section_mujoco,
        numpy=section_numpy,
        accuracy=section_accuracy,
        gradients=section_gradients,
        memory=section_memory,
        bound=bound.section_bound,
        extras=bound.section_extras,
    )
    command = "python benchmarks/throughput.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    for name in args.sections:
        if name == "report":
            continue
        before, start = load_average(), time.perf_counter()
        print(f"== {name} (load {before})", flush=True)
        payload = functions[name](args.quick)
        payload.update(
            command=command.strip(),
            quick=args.quick,
            machine=common.machine(),
            load_average_before=before,
            load_average_after=load_average(),
            wall_s=time.perf_counter() - start,
            **common.provenance(),
        )
        print(f"   wrote {common.write_json(f'throughput_{name}', payload)}", flush=True)
    if "report" in args.sections:
        print(f"   wrote {throughput_report.write()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
