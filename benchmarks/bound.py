"""The `bound` section of `throughput.py`: what one step costs and why.

- `transcendental_costs`: CPU ns per element of sin, cos, atan2, sqrt and divide
  (and of a multiply-add, the loop's floor) on a cache-resident (4096,) batch,
  1e7 elements each, float64 and float32. XLA's CPU backend (jax 0.10.2) calls
  glibc's scalar `sin`/`cos`/`atan2` per element (seen with `perf`), so these
  set a floor under any step that needs them.
- `step_costs`: XLA's `cost_analysis()` (flops, transcendentals, bytes) of one
  step of one robot, `rrr3jax.simulation.step`, of its parts (`PARTS`) and of
  the model's and controller's functions it calls.
- `hlo_counts`: per robot and step, the transcendental and divide elements and
  the kernels (fusions and unfused ops: separate loops) of the optimized HLO of
  the batch-1024 rollout's loop body.
- `parts`: `PARTS`, each scanned over the rollout's steps and vmapped over batch 1024,
  timed; `replica_check` compares the scan of `step` with `rollout`'s final state.
- `prototypes`: measured effect of candidate optimizations, each against its
  baseline in the same process: `ConstrainedModel(projection_iterations=1, 3)`,
  and rollout with every `dot_general` rewritten as multiply-and-sum (`rewrite.py`).
"""

from __future__ import annotations

import dataclasses
import time

import hlo
import jax
import jax.numpy as jnp
import numpy as np
import ours
from common import NUM_STEPS, cpu_seconds, load_average, measure
from rewrite import without_dots

from rrr3jax import integrators
from rrr3jax.dynamics.base import OK, Model
from rrr3jax.dynamics.constrained import ConstrainedModel
from rrr3jax.simulation import Simulation, State, batch_axes, init, rollout, step
from rrr3jax.simulation._xla import stage_loop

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


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Unsettled:
    """`model` whose `settle` leaves the state as it is, status OK: `step` without the
    projection and the status check (its finiteness check and freeze stay)."""

    model: Model

    def initial_state(self, params, pose, pose_rate):
        return self.model.initial_state(params, pose, pose_rate)

    def status(self, params, state):
        return self.model.status(params, state)

    def observe(self, params, state):
        return self.model.observe(params, state)

    def controlled_rates(self, params, state, torque):
        return self.model.controlled_rates(params, state, torque)

    def settle(self, params, state):
        return state, jnp.asarray(OK, jnp.int32)


def _unchecked_step(sim: Simulation, state: State) -> State:
    looped = stage_loop(sim.model, sim.stage_loop)
    return step(sim.replace(model=Unsettled(sim.model), stage_loop=looped), state)


def _field_step(sim: Simulation, state: State) -> State:
    """One integrator step of the closed-loop rate alone: no work integral, no checks."""
    model, params, limit = sim.model, sim.params, sim.actuation.torque_limit
    dt = jnp.asarray(sim.dt, state.work.dtype)

    @jax.jit  # as in `step`: traced once for all the integrator's stages
    def rate(time, phase):
        def torque(observation):
            tau = sim.controller.torque(sim.gains, params, observation, sim.reference, time)
            return jnp.clip(tau, -limit, limit)

        return model.controlled_rates(params, phase, torque)[0]

    stepper = integrators.get(sim.integrator)
    looped = stage_loop(model, sim.stage_loop)
    phase = stepper(rate, state.phase, state.index * dt, dt, stage_loop=looped)
    return state._replace(phase=phase, index=state.index + 1)


PARTS = {"full": step, "no_checks": _unchecked_step, "field": _field_step}
"""Parts of a step, `part(sim, state) -> State`: `rrr3jax.simulation.step`; the same
without the model's `settle` (`Unsettled`); the integrator's step of the closed-loop
rate alone."""


def final_state(sim: Simulation, part: str = "full"):
    """The model state after `sim.num_steps` steps of a part from `init(sim)` (vmap it)."""
    advance = PARTS[part]
    state, _ = jax.lax.scan(lambda s, _: (advance(sim, s), None), init(sim), length=sim.num_steps)
    return state.phase


def _one_robot_step(kind, dtype_name):
    """`(parts, state, extras)`: each part as `fn(state)` for the scenario's robot, its
    state at t = 0, and the model's and controller's functions a step calls."""
    sim = ours.simulation(kind, dtype_name)
    model, params = sim.model, sim.params
    dtype = params.gravity.dtype
    parts = {p: (lambda state, part=part: part(sim, state)) for p, part in PARTS.items()}
    state = init(sim)
    phase = state.phase
    extras = dict(
        vector_field=(lambda s: model.vector_field(params, s, jnp.zeros(3, dtype)), phase),
        controller=(
            lambda s: sim.controller.torque(
                sim.gains, params, model.observe(params, s), sim.reference, jnp.zeros((), dtype)
            ),
            phase,
        ),
        project=(lambda s: model.project(params, s), phase),
        status=(lambda s: model.status(params, s), phase),
        diagnostics=(lambda s: model.diagnostics(params, s), phase),
    )
    return parts, state, extras


def _cost(fn, *args) -> dict:
    analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
    analysis = analysis[0] if isinstance(analysis, list) else analysis
    return {k: float(analysis.get(k, 0.0)) for k in ("flops", "transcendentals", "bytes accessed")}


def step_costs() -> dict:
    out = {}
    for kind in ("task", "constrained", "paper"):
        parts, state, extras = _one_robot_step(kind, "float64")
        out[kind] = {f"step_{p}": _cost(fn, state) for p, fn in parts.items()}
        out[kind] |= {name: _cost(fn, arg) for name, (fn, arg) in extras.items()}
    return out


def hlo_counts(quick: bool) -> dict:
    out = {}
    for dtype in ("float64",) if quick else ("float64", "float32"):
        for kind in ours.KINDS:
            sim, values = ours.batched(kind, dtype, PART_BATCH, num_steps=10)
            compiled, _ = ours.compile_rollout(sim, values)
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


def _robots(kind: str, batch: int = PART_BATCH, model=None) -> tuple[Simulation, Simulation]:
    """`(sims, axes)`: the scenario's batch as one `Simulation` whose set points carry a
    leading axis, and its `in_axes` for `jax.vmap` (`batch_axes`)."""
    sim, values = ours.batched(kind, "float64", batch)
    sim = sim if model is None else sim.replace(model=model)
    return ours.stacked(sim, values), batch_axes(sim, values)


def _time_batched(fn, robots, repeats) -> dict:
    """`fn(sim)` vmapped over `robots` (see `_robots`), compiled, then timed."""
    sims, axes = robots
    compiled = jax.jit(jax.vmap(fn, in_axes=(axes,))).lower(sims).compile()
    jax.block_until_ready(compiled(sims))
    timing = measure(lambda: jax.block_until_ready(compiled(sims)), repeats, warmup=0)
    timing["cpu_us_per_robot_step"] = (
        timing["cpu_per_wall"] * timing["median_s"] * 1e6 / (PART_BATCH * NUM_STEPS)
    )
    timing["wall_us_per_robot_step"] = timing["median_s"] * 1e6 / (PART_BATCH * NUM_STEPS)
    timing["load_average"] = load_average()
    return timing


def _rollout_final(sim: Simulation):
    return rollout(sim).final_state


def parts_and_prototypes(quick: bool) -> dict:
    repeats = 1 if quick else 3
    results = {}
    for kind in ("task", "constrained"):
        robots = _robots(kind)
        for part in PARTS:
            key = f"{kind}.{part}"
            results[key] = _time_batched(lambda sim, p=part: final_state(sim, p), robots, repeats)
            print(
                f"   part {key}: {results[key]['cpu_us_per_robot_step']:.3g} cpu-us/robot-step",
                flush=True,
            )
    for iterations in (1, 3):
        robots = _robots("constrained", model=ConstrainedModel(projection_iterations=iterations))
        results[f"constrained.projection_iterations={iterations}"] = _time_batched(
            final_state, robots, repeats
        )
    robots = _robots("task")
    results["task.without_dots"] = _time_batched(without_dots(_rollout_final), robots, repeats)
    results["task.rollout"] = _time_batched(_rollout_final, robots, repeats)
    for key, value in results.items():
        print(f"   {key}: {value['cpu_us_per_robot_step']:.3g} cpu-us/robot-step", flush=True)
    return results


def replica_check() -> dict:
    """Largest difference between the scan of `step` (`final_state`) and rollout's final
    state, at batch 4."""
    out = {}
    for kind in ("task", "constrained"):
        sims, axes = _robots(kind, batch=4)
        scanned = jax.jit(jax.vmap(final_state, in_axes=(axes,)))(sims)
        rolled = jax.jit(jax.vmap(_rollout_final, in_axes=(axes,)))(sims)
        out[kind] = float(jnp.max(jnp.abs(scanned.position - rolled.position)))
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
    vmapped chunks run one after another (the choice of `rrr3jax.simulation.DEFAULT_CHUNK`)."""
    batch = CHUNK_BATCH
    results = {}
    for kind in ("task", "constrained"):
        sim, values = ours.batched(kind, "float64", batch)
        reference = None
        for chunk in CHUNKS[::2] if quick else CHUNKS:
            compiled, _ = ours.compile_rollout(sim, values, chunk_size=chunk)
            out = ours.final_pose(jax.block_until_ready(compiled(sim, values)))
            reference = out if reference is None else reference
            timing = measure(
                lambda c=compiled, s=sim, v=values: jax.block_until_ready(c(s, v)),
                1 if quick else 3,
                warmup=0,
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
sim, values = ours.batched("task", "float64", 1024)
start = time.perf_counter()
compiled, times = ours.compile_rollout(sim, values)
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
