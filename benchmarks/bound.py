"""The `bound` section of `throughput.py`: what one step costs and why.

- `transcendental_costs`: CPU ns per element of sin, cos, atan2, sqrt and divide
  (and of a multiply-add, the loop's floor) on a cache-resident (4096,) batch,
  1e7 elements each, float64 and float32. XLA's CPU backend (jax 0.10.2) calls
  glibc's scalar `sin`/`cos`/`atan2` per element (seen with `perf`), so these
  set a floor under any step that needs them.
- `step_costs`: XLA's `cost_analysis()` (flops, transcendentals, bytes) of one
  step of one robot, for the replica of rollout's step (`steps.py`, checked
  against rollout) and for the prototype, and of its parts (vector field,
  project, status).
- `hlo_counts`: per robot and step, the transcendental and divide elements and
  the kernels (fusions and unfused ops: separate loops) of the optimized HLO of
  the batch-1024 rollout's loop body.
- `parts`: the step with and without its checks (`steps.PARTS`), timed at batch 1024.
- `prototypes`: measured effect of candidate optimizations, each against its
  baseline in the same process: `ConstrainedModel(projection_iterations=1, 3)`,
  and rollout with every `dot_general` rewritten as multiply-and-sum (`rewrite.py`).
"""

from __future__ import annotations

import functools
import time

import hlo
import jax
import jax.numpy as jnp
import numpy as np
import ours
import steps
from common import DT, NUM_STEPS, cpu_seconds, load_average, measure
from rewrite import without_dots

from rrr3jax.controllers import PD
from rrr3jax.dynamics.constrained import ConstrainedModel

ELEMENTS = 4096
PART_BATCH = 1024


def _loop(op, dtype, iterations):
    def body(_, x):
        return op(x)

    return jax.jit(lambda x: jax.lax.fori_loop(0, iterations, body, x))


def transcendental_costs(quick: bool) -> dict:
    iterations = (10**6 if quick else 10**7) // ELEMENTS
    ops = dict(
        multiply_add=lambda x: x * 0.999 + 0.001,
        sin=lambda x: jnp.sin(x) + 0.5,
        cos=lambda x: jnp.cos(x) * 0.9,
        atan2=lambda x: jnp.arctan2(x, 1.3) + 0.4,
        sqrt=lambda x: jnp.sqrt(x + 0.3),
        divide=lambda x: 1.0 / (x + 1.7),
    )
    result = {}
    for dtype in (jnp.float64, jnp.float32):
        x = jnp.linspace(0.1, 1.0, ELEMENTS, dtype=dtype)
        for name, op in ops.items():
            compiled = _loop(op, dtype, iterations).lower(x).compile()
            jax.block_until_ready(compiled(x))
            cpu, wall = [], []
            for _ in range(3):
                c0, w0 = cpu_seconds(), time.perf_counter()
                jax.block_until_ready(compiled(x))
                wall.append(time.perf_counter() - w0)
                cpu.append(cpu_seconds() - c0)
            count = iterations * ELEMENTS
            result[f"{jnp.dtype(dtype).name}.{name}"] = dict(
                cpu_ns_per_element=1e9 * float(np.median(cpu)) / count,
                wall_ns_per_element=1e9 * float(np.median(wall)) / count,
            )
    for key, value in result.items():  # net of the loop and the multiply-add around each op
        floor = result[key.split(".")[0] + ".multiply_add"]["cpu_ns_per_element"]
        value["cpu_ns_net"] = max(value["cpu_ns_per_element"] - floor, 0.0)
    return dict(elements=ELEMENTS, evaluations=iterations * ELEMENTS, costs=result)


def _one_robot_step(kind, dtype_name):
    args = ours.batched_arguments(kind, dtype_name, 1)
    model, controller, params, gains, reference, pose, rate, actuation, dt = args
    one = lambda tree: jax.tree_util.tree_map(lambda x: x[0], tree)  # noqa: E731
    params, gains, reference, pose, rate, actuation = map(
        one, (params, gains, reference, pose, rate, actuation)
    )
    dtype = params.gravity.dtype
    carry = steps.initial_carry(model, params, pose, rate)
    parts = {
        p: steps.step_function(
            model, controller, params, gains, reference, actuation, jnp.asarray(dt, dtype), p
        )
        for p in steps.PARTS
    }
    state = carry[0][0]
    extras = dict(
        vector_field=(lambda s: model.vector_field(params, s, jnp.zeros(3, dtype)), state),
        controller=(
            lambda s: controller.torque(
                gains, params, model.observe(params, s), reference, jnp.zeros((), dtype)
            ),
            state,
        ),
        project=(lambda s: model.project(params, s), state),
        status=(lambda s: model.status(params, s), state),
        diagnostics=(lambda s: model.diagnostics(params, s), state),
    )
    return parts, carry, extras


def _cost(fn, *args) -> dict:
    analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
    analysis = analysis[0] if isinstance(analysis, list) else analysis
    return {k: float(analysis.get(k, 0.0)) for k in ("flops", "transcendentals", "bytes accessed")}


def step_costs() -> dict:
    out = {}
    for kind in ("task", "constrained", "paper"):
        parts, carry, extras = _one_robot_step(kind, "float64")
        index = jnp.asarray(0)
        out[kind] = {f"step_{p}": _cost(fn, carry, index) for p, fn in parts.items()}
        out[kind] |= {name: _cost(fn, arg) for name, (fn, arg) in extras.items()}
    return out


def hlo_counts(quick: bool) -> dict:
    out = {}
    for dtype in ("float64",) if quick else ("float64", "float32"):
        for kind in ours.KINDS:
            args = ours.batched_arguments(kind, dtype, PART_BATCH)
            compiled, _ = ours.compile_rollout(kind, args, 10)
            text = compiled.as_text()
            counts = hlo.loop_body_counts(text)
            out[f"{kind}.{dtype}"] = dict(
                kernels_per_step=counts["kernels"],
                per_robot_step=hlo.transcendentals(counts, PART_BATCH),
                multiplies_per_robot_step=counts["elements"].get("multiply", 0) / PART_BATCH,
                dots_per_step=counts["ops"].get("dot", 0),
                f64_ops_in_f32_program=(text.count("f64[") if dtype == "float32" else None),
            )
    return out


def _time_batched(fn, args, repeats) -> dict:
    compiled = jax.jit(fn).lower(*args).compile()
    jax.block_until_ready(compiled(*args))
    timing = measure(lambda: jax.block_until_ready(compiled(*args)), repeats, warmup=0)
    timing["cpu_us_per_robot_step"] = (
        timing["cpu_per_wall"] * timing["median_s"] * 1e6 / (PART_BATCH * NUM_STEPS)
    )
    timing["wall_us_per_robot_step"] = timing["median_s"] * 1e6 / (PART_BATCH * NUM_STEPS)
    timing["load_average"] = load_average()
    return timing


def _final_state_fn(model, part="full"):
    def run(params, gains, reference, pose, rate, actuation):
        return steps.final_state(
            model,
            PD(),
            params,
            gains,
            reference,
            pose,
            rate,
            actuation,
            DT,
            num_steps=NUM_STEPS,
            part=part,
        )

    return jax.vmap(run)


def parts_and_prototypes(quick: bool) -> dict:
    repeats = 1 if quick else 3
    results = {}
    for kind in ("task", "constrained"):
        args = ours.batched_arguments(kind, "float64", PART_BATCH)[2:8]
        model = ours.model_of(kind, "float64")
        for part in steps.PARTS:
            results[f"{kind}.{part}"] = _time_batched(_final_state_fn(model, part), args, repeats)
            print(
                f"   part {kind}.{part}: {results[f'{kind}.{part}']['cpu_us_per_robot_step']:.3g}"
                " cpu-us/robot-step",
                flush=True,
            )
    args = ours.batched_arguments("task", "float64", PART_BATCH)[2:8]
    for iterations in (1, 3):
        model = ConstrainedModel(projection_iterations=iterations)
        cargs = ours.batched_arguments("constrained", "float64", PART_BATCH)[2:8]
        results[f"constrained.projection_iterations={iterations}"] = _time_batched(
            _final_state_fn(model), cargs, repeats
        )
    task = ours.model_of("task", "float64")
    results["task.without_dots"] = _time_batched(
        jax.vmap(without_dots(functools.partial(_rollout_final, task))), args, repeats
    )
    results["task.rollout"] = _time_batched(
        jax.vmap(functools.partial(_rollout_final, task)), args, repeats
    )
    for key, value in results.items():
        print(f"   {key}: {value['cpu_us_per_robot_step']:.3g} cpu-us/robot-step", flush=True)
    return results


def _rollout_final(model, params, gains, reference, pose, rate, actuation):
    from rrr3jax.simulate import rollout

    return rollout(
        model,
        PD(),
        params,
        gains,
        reference,
        pose,
        rate,
        actuation,
        DT,
        num_steps=NUM_STEPS,
        save_every=NUM_STEPS,
    ).final_state


def replica_check() -> dict:
    """Largest difference between `steps.final_state("full")` and rollout's final state."""
    out = {}
    for kind in ("task", "constrained"):
        args = ours.batched_arguments(kind, "float64", 4)[2:8]
        model = ours.model_of(kind, "float64")
        replica = jax.jit(_final_state_fn(model))(*args)
        rolled = jax.jit(jax.vmap(functools.partial(_rollout_final, model)))(*args)
        out[kind] = float(jnp.max(jnp.abs(replica.position - rolled.position)))
    return out


def section_bound(quick: bool) -> dict:
    result = dict(replica_check=replica_check())
    print(f"   replica check {result['replica_check']}", flush=True)
    result["transcendental_costs"] = transcendental_costs(quick)
    result["step_costs"] = step_costs()
    result["hlo_counts"] = hlo_counts(quick)
    result["parts_and_prototypes"] = parts_and_prototypes(quick)
    return result


CHUNK_BATCH = 1024
CHUNKS = (None, 64, 128, 256, 512, 1024)


def chunking(quick: bool) -> dict:
    """`simulate_batch(chunk_size=...)` on one device: the batch in one vmap (None) against
    vmapped chunks run one after another (the choice of `rrr3jax.simulate.DEFAULT_CHUNK`)."""
    batch = CHUNK_BATCH
    results = {}
    for kind in ("task", "constrained"):
        args = ours.batched_arguments(kind, "float64", batch)
        reference = None
        for chunk in CHUNKS[::2] if quick else CHUNKS:
            compiled, _ = ours.compile_rollout(kind, args, NUM_STEPS, chunk_size=chunk)
            out = ours.final_pose(kind, jax.block_until_ready(compiled(*args)))
            reference = out if reference is None else reference
            timing = measure(
                lambda c=compiled, a=args: jax.block_until_ready(c(*a)), 1 if quick else 3, warmup=0
            )
            label = f"{kind}.{'one_vmap' if chunk is None else f'chunks_of_{chunk}'}"
            results[label] = dict(
                batch=batch,
                chunk=chunk,
                median_s=timing["median_s"],
                robot_steps_per_s=batch * NUM_STEPS / timing["median_s"],
                cpu_per_wall=timing["cpu_per_wall"],
                load_average=load_average(),
                difference=float(np.max(np.abs(out - reference))),
            )
            print(
                f"   {label}: {results[label]['robot_steps_per_s']:.3g} robot-steps/s", flush=True
            )
    return results


_CACHE_SCRIPT = """
import sys, time, json
sys.path.insert(0, {folder!r})
import jax
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", {cache!r})
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
import ours
args = ours.batched_arguments("task", "float64", 1024)
start = time.perf_counter()
compiled, times = ours.compile_rollout("task", args, 1000)
times["total_s"] = time.perf_counter() - start
print(json.dumps(times))
"""


def compilation_cache() -> dict:
    """Compile time of the task rollout in a fresh process, cold and with JAX's persistent
    compilation cache filled by the previous process."""
    import json
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as cache:
        script = _CACHE_SCRIPT.format(folder=str(Path(__file__).resolve().parent), cache=cache)
        runs = []
        for _ in range(2):
            done = subprocess.run(
                [sys.executable, "-c", script], capture_output=True, text=True, check=True
            )
            runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    return dict(cold=runs[0], warm_cache=runs[1], load_average=load_average())


def section_extras(quick: bool) -> dict:
    result = dict(chunking=chunking(quick), compilation_cache=compilation_cache())
    print(f"   compilation cache: {result['compilation_cache']}", flush=True)
    return result
