"""Simulation layer: the XLA knobs of the rollout programs, in one place.

How the compiled loops are shaped for the CPU: compiler options, the integrator's stage
loop, steps per innermost loop, robots per vmapped chunk. None of them changes a result.
"""

from __future__ import annotations

from rrr3jax.dynamics.paper import PaperModel

COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
"""XLA options of the rollout programs (`simulate`, `simulate_batch`, `sweep`'s).

On the CPU, XLA's older loop emitters instead of its MLIR fusion emitters: they compile
the batched task and constrained rollouts in less time and run them faster
(`docs/performance.md`). An `xla_cpu_` option, which XLA's GPU
compiler does not read. A function that calls `rollout` inside its own `jax.jit` can pass
`compiler_options=COMPILER_OPTIONS`."""

INLINED_STAGE_MODELS = (PaperModel,)
"""Models whose integrator stages are inlined; every other model's stages loop.

A multi-stage integrator evaluates the rate in a loop over one compiled copy of it
(`rrr3jax.integrators.chained_stages`): for a large rate (the task and constrained
models) compile time falls and the forward pass runs as fast. The paper model's rate is
a few 3x3 products, which take less time than the loop's iterations
(`python benchmarks/studies/stage_loop.py`)."""


def stage_loop(model, choice: bool | None = None) -> bool:
    """Whether a multi-stage integrator loops over `model`'s rate: `choice` (a
    `Simulation.stage_loop`) where given, else all but `INLINED_STAGE_MODELS`."""
    return not isinstance(model, INLINED_STAGE_MODELS) if choice is None else choice


STEPS_PER_LOOP = 4
"""Most steps of a block that one innermost loop runs (a divisor of `save_every`).

XLA's CPU runtime runs a loop body's kernels one after another only where none touches a
buffer over 512 bytes, and otherwise dispatches them to its thread pool, which for one
robot costs more than the kernels: groups of 4 steps keep what a reverse-mode gradient
stacks per group (RK4's 4 stage inputs, 4 x 4 x 3 floats a leaf for the task model; a
checkpointed step's state, 4 x 9 floats for the constrained model) under that size
(`python benchmarks/studies/loop_groups.py`)."""

INLINED_STEPS_PER_LOOP = 8
"""`STEPS_PER_LOOP` for a model whose stages are inlined (the paper model).

Its gradient stores 3 floats a leaf per step, so groups of 8 stay under 512 bytes, and
its steps are so cheap that groups of 4 slow its batched forward rollout."""

DEFAULT_CHUNK = 128
"""Robots per vmapped chunk of `simulate_batch`.

A chunk's working set must stay in cache: in chunks of about 128 the batched task model
ran up to twice as fast as in one vmap of 1024 robots
(`python benchmarks/throughput.py --sections extras`)."""


def steps_per_loop(save_every: int, looped_stages: bool) -> int:
    """The largest divisor of `save_every` not over `STEPS_PER_LOOP` (or the inlined limit)."""
    limit = STEPS_PER_LOOP if looped_stages else INLINED_STEPS_PER_LOOP
    return max(d for d in range(1, limit + 1) if save_every % d == 0)
