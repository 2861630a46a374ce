"""Steps in groups of up to 4 per innermost loop, against groups of 8 and one loop.

    python benchmarks/studies/loop_groups.py    # studies/results/loop_groups.json (8 min)

XLA's CPU runtime runs a loop body's kernels one after another only if none touches
a buffer over 512 bytes; otherwise it dispatches them to its thread pool. A rollout's
reverse-mode gradient stores RK4's 4 stage inputs per step (4 x 3 floats a leaf for the
task model), so without grouping the backward loop reads from buffers over that size,
and groups of 8 steps (768 bytes) are over it too. (A model whose stages are inlined, the
paper model, keeps groups of 8: `rrr3jax.simulation._xla.INLINED_STEPS_PER_LOOP`.)
`rrr3jax.simulation._xla.STEPS_PER_LOOP` is set to 4 (as shipped), 8 or 1 (no
grouping) before each program is traced, in this one process. Per case, the forward
pass and the gradient of `ours.make_loss` (13 leaves, 1 s, batch 1) under each setting,
the calls alternated: median and fastest wall time, median CPU time (both cores count),
kernels per step of every loop, and the largest difference of the gradients. Last,
the task model's forward rollout at B = 1024 (`ours.compile_rollout`) under each,
to show that grouping costs nothing there.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the suite's modules: common, ours, hlo
RESULTS = HERE / "results"

import gradient_hlo  # noqa: E402
import ours  # noqa: E402
from common import (  # noqa: E402
    NUM_STEPS,
    alternated,
    load_average,
    machine,
    provenance,
    throughput,
    write_json,
)

from rrr3jax.simulation import _xla  # noqa: E402  (`_xla.steps_per_loop` reads STEPS_PER_LOOP)

SETTINGS = {"groups of 4": 4, "groups of 8": 8, "one loop": 1}
SHIPPED = "groups of 4"  # the setting of rrr3jax.simulation._xla.STEPS_PER_LOOP
assert SETTINGS[SHIPPED] == _xla.STEPS_PER_LOOP, "SHIPPED must name the shipped setting"
CASES = (("task", True), ("task", False), ("constrained", True))  # (model, checkpoint)
ROUNDS = 30
BATCH = 1024
RUNS = 5


def _traced_with(steps_per_loop: int, compile_program):
    """`compile_program()` traced from cleared caches with `STEPS_PER_LOOP` set."""
    jax.clear_caches()
    shipped, _xla.STEPS_PER_LOOP = _xla.STEPS_PER_LOOP, steps_per_loop
    try:
        return compile_program()
    finally:
        _xla.STEPS_PER_LOOP = shipped


def _compiled(fn, args, steps_per_loop):
    start = time.perf_counter()
    compiled = _traced_with(steps_per_loop, lambda: jax.jit(fn).lower(*args).compile())
    return compiled, time.perf_counter() - start


def gradient_case(kind: str, checkpoint: bool) -> dict:
    p = jnp.asarray(ours.parameter_vector())
    loss = ours.make_loss(kind, NUM_STEPS, checkpoint=checkpoint)
    programs, rows = {}, {}
    for setting, steps in SETTINGS.items():
        for name, fn in (("forward", loss), ("gradient", jax.grad(loss))):
            compiled, compile_s = _compiled(fn, (p,), steps)
            programs[(setting, name)] = compiled
            loops = gradient_hlo.loop_profile(compiled.as_text(), 1)
            rows[f"{setting} {name}"] = dict(
                compile_s=compile_s, kernels_per_step=[loop["kernels_per_step"] for loop in loops]
            )
    calls = {
        f"{setting} {name}": (lambda c=c: jax.block_until_ready(c(p)))
        for (setting, name), c in programs.items()
    }
    for key, timing in alternated(calls, ROUNDS).items():
        rows[key].update(timing)
    gradients = [np.asarray(programs[(s, "gradient")](p)) for s in SETTINGS]
    summary = {}
    for setting in SETTINGS:
        forward, gradient = rows[f"{setting} forward"], rows[f"{setting} gradient"]
        summary[setting] = dict(
            gradient_over_forward=gradient["median_s"] / forward["median_s"],
            gradient_over_forward_fastest=gradient["fastest_s"] / forward["fastest_s"],
        )
    shipped = rows[f"{SHIPPED} gradient"]
    return dict(
        kind=kind,
        checkpoint=checkpoint,
        batch=1,
        programs=rows,
        summary=summary,
        shipped_gradient_over={
            other: dict(
                wall=shipped["median_s"] / rows[f"{other} gradient"]["median_s"],
                cpu=shipped["cpu_median_s"] / rows[f"{other} gradient"]["cpu_median_s"],
            )
            for other in SETTINGS
            if other != SHIPPED
        },
        max_gradient_difference=float(max(np.max(np.abs(g - gradients[0])) for g in gradients[1:])),
        load_average=load_average(),
    )


def forward_batch_case() -> dict:
    sim, values = ours.batched("task", "float64", BATCH)
    programs = {}
    for setting, steps in SETTINGS.items():
        start = time.perf_counter()
        compiled, _ = _traced_with(steps, lambda: ours.compile_rollout(sim, values))
        programs[setting] = (compiled, time.perf_counter() - start)
    calls = {
        s: (lambda c=c: jax.block_until_ready(c(sim, values))) for s, (c, _) in programs.items()
    }
    timings = alternated(calls, RUNS)
    finals = [ours.final_pose(c(sim, values)) for c, _ in programs.values()]
    return dict(
        kind="task",
        batch=BATCH,
        rows={
            s: dict(compile_s=programs[s][1], **t, **throughput(BATCH, t["median_s"]))
            for s, t in timings.items()
        },
        max_final_pose_difference=float(max(np.max(np.abs(f - finals[0])) for f in finals[1:])),
        load_average=load_average(),
    )


def main() -> None:
    start = time.perf_counter()
    results = dict(
        command="python benchmarks/studies/loop_groups.py",
        machine=machine(),
        **provenance(),
        gradients=[],
    )
    for kind, checkpoint in CASES:
        row = gradient_case(kind, checkpoint)
        ratios = "; ".join(
            f"over {other}: wall {r['wall']:.2f}x, CPU {r['cpu']:.2f}x"
            for other, r in row["shipped_gradient_over"].items()
        )
        over_forward = ", ".join(
            f"{s} {row['summary'][s]['gradient_over_forward']:.2f}" for s in SETTINGS
        )
        print(
            f"{kind} checkpoint={checkpoint}: {SHIPPED} gradient {ratios};"
            f" gradient/forward {over_forward}",
            flush=True,
        )
        results["gradients"].append(row)
    results["forward_batch"] = forward_batch_case()
    print({s: f"{r['robot_steps_per_s']:.3g}" for s, r in results["forward_batch"]["rows"].items()})
    results["wall_s"] = time.perf_counter() - start
    print(write_json("loop_groups", results, RESULTS))


if __name__ == "__main__":
    argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    ).parse_args()
    main()
