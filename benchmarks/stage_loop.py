"""RK4 with its four stages in a loop against rrr3jax's unrolled RK4: compile and run.

    python benchmarks/stage_loop.py    # writes results/stage_loop.json (about 3 min)

Unrolled, the four stages put four copies of the rate function in the program
XLA compiles. In a `lax.fori_loop` the program holds one. This script registers
that variant under the name `rk4-stage-loop` (in this process only) and compares
the two on `simulate_batch` at B = 1024, float64, for each model:
- the trace+lower+compile time, alternating the two from cleared caches;
- the run time, with the calls alternated;
- the largest difference of the final states. The variant is the same method, so
  the difference should be at rounding level.

The variant is not in rrr3jax. Its run on this machine (`results/stage_loop.json`): the
task model compiled in 0.80x the time and ran in 0.95x; the constrained model compiled
in 0.81x but ran in 1.06x (1.18x in an earlier scratch run); the paper model compiled in
1.14x and ran in 2.0x. How it changes the gradient was not measured.
"""

from __future__ import annotations

import statistics

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

import ours  # noqa: E402
from common import NUM_STEPS, alternated, load_average, machine, write_json  # noqa: E402

from rrr3jax.integrators.base import register  # noqa: E402

BATCH = 1024
COMPILES = 3
RUNS = 3
NODES = (0.0, 0.5, 0.5, 1.0)
WEIGHTS = (1 / 6, 1 / 3, 1 / 3, 1 / 6)


@register("rk4-stage-loop", order=4)
def rk4_stage_loop(vector_field, state, t, dt):
    """Classic RK4 with stage `i` in iteration `i` of a `fori_loop`:
    `k_i = f(t + c_i dt, y + c_i dt k_{i-1})`, `y + dt sum_i b_i k_i`."""
    leaves = jax.tree_util.tree_leaves(state)
    nodes, weights = (jnp.asarray(v, leaves[0].dtype) for v in (NODES, WEIGHTS))

    def stage(i, carry):
        rate, total = carry
        shift = nodes[i] * dt
        shifted = jax.tree_util.tree_map(lambda y, k: y + shift * k, state, rate)
        rate = vector_field(t + shift, shifted)
        return rate, jax.tree_util.tree_map(lambda s, k: s + weights[i] * k, total, rate)

    zeros = jax.tree_util.tree_map(jnp.zeros_like, state)
    _, total = jax.lax.fori_loop(0, 4, stage, (zeros, zeros))
    return jax.tree_util.tree_map(lambda y, s: (y + dt * s).astype(y.dtype), state, total)


def compare(kind: str) -> dict:
    args = ours.batched_arguments(kind, "float64", BATCH)
    names = ("rk4", "rk4-stage-loop")
    compile_s = {name: [] for name in names}
    compiled = {}
    for _ in range(COMPILES):
        for name in names:
            jax.clear_caches()
            compiled[name], seconds = ours.compile_rollout(kind, args, NUM_STEPS, integrator=name)
            compile_s[name].append(seconds["lower_s"] + seconds["compile_s"])
    finals = {name: jax.block_until_ready(compiled[name](*args)) for name in names}
    calls = {name: (lambda c=compiled[name]: jax.block_until_ready(c(*args))) for name in names}
    run_s = {name: t["times_s"] for name, t in alternated(calls, RUNS).items()}
    difference = max(
        float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
        for a, b in zip(
            jax.tree_util.tree_leaves(finals["rk4"].final_state),
            jax.tree_util.tree_leaves(finals["rk4-stage-loop"].final_state),
            strict=True,
        )
    )
    median = {name: statistics.median(v) for name, v in run_s.items()}
    row = dict(
        kind=kind,
        batch=BATCH,
        dtype="float64",
        compile_s=compile_s,
        run_s=run_s,
        compile_ratio=statistics.median(compile_s["rk4-stage-loop"])
        / statistics.median(compile_s["rk4"]),
        run_ratio=median["rk4-stage-loop"] / median["rk4"],
        max_final_state_difference=difference,
        load_average=load_average(),
    )
    print(
        f"{kind}: compile {statistics.median(compile_s['rk4']):.2f} s -> "
        f"{statistics.median(compile_s['rk4-stage-loop']):.2f} s ({row['compile_ratio']:.2f}x), "
        f"run {median['rk4']:.3f} s -> {median['rk4-stage-loop']:.3f} s ({row['run_ratio']:.2f}x), "
        f"final states differ by {difference:.1e}",
        flush=True,
    )
    return row


def main() -> None:
    rows = [compare(kind) for kind in ours.KINDS]
    path = write_json("stage_loop", dict(machine=machine(), rows=rows))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
