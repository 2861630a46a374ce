"""RK4's stages in a loop (`Simulation(stage_loop=True)`) against the same stages inlined.

    python benchmarks/studies/stage_loop.py    # studies/results/stage_loop.json (6 min)

rrr3jax's `rk4` runs its stages through `rrr3jax.integrators.chained_stages`. With
`stage_loop` (by default True for the task and constrained models, False for the
paper model: `rrr3jax.simulation._xla.stage_loop`) the four stages are one loop, each
under `jax.checkpoint`, and the program holds one copy of the rate function; without,
the four calls are inlined.
For each model, at float64, this script compares the two:
- `forward`: `simulate_batch` at B = 1024: the cold trace+lower+compile time, the
  variants alternated from cleared caches (`COMPILES` times), the run time with the
  calls alternated, and the largest difference of the final states (rounding level
  expected: the same method);
- `gradient` (task and constrained): the 13-leaf gradient at B = 1 of the benchmark
  loss (`ours.make_loss`, 1 s, `checkpoint=True` and False) against its own forward
  pass, all alternated, and the largest difference of the gradients.
"""

from __future__ import annotations

import argparse
import statistics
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

import ours  # noqa: E402
from common import NUM_STEPS, alternated, load_average, machine, provenance, write_json  # noqa: E402

BATCH = 1024
COMPILES = 3
RUNS = 3
GRADIENT_ROUNDS = 7


VARIANTS = {"inline": False, "loop": True}  # name: the simulation's stage_loop


def _largest_difference(a, b) -> float:
    pairs = zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True)
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in pairs)


def forward(kind: str) -> dict:
    nominal, values = ours.batched(kind, "float64", BATCH)
    sims = {name: nominal.replace(stage_loop=loop) for name, loop in VARIANTS.items()}
    compile_s = {name: [] for name in VARIANTS}
    compiled = {}
    for _ in range(COMPILES):
        for name in VARIANTS:
            jax.clear_caches()
            compiled[name], seconds = ours.compile_rollout(sims[name], values)
            compile_s[name].append(seconds["lower_s"] + seconds["compile_s"])
    finals = {name: jax.block_until_ready(c(sims[name], values)) for name, c in compiled.items()}
    calls = {
        name: (lambda c=c, s=sims[name]: jax.block_until_ready(c(s, values)))
        for name, c in compiled.items()
    }
    run_s = {name: t["times_s"] for name, t in alternated(calls, RUNS).items()}
    row = dict(
        kind=kind,
        batch=BATCH,
        compile_s=compile_s,
        run_s=run_s,
        max_final_state_difference={
            name: _largest_difference(finals["inline"].final_state, f.final_state)
            for name, f in finals.items()
        },
        load_average=load_average(),
    )
    _ratios(row, "compile_s", "run_s")
    return row


def _ratios(row: dict, *keys: str) -> None:
    """Adds `<key>_over_inline`: each variant's median over the inline variant's."""
    for key in keys:
        medians = {name: statistics.median(v) for name, v in row[key].items()}
        row[f"{key}_over_inline"] = {n: m / medians["inline"] for n, m in medians.items()}
        print(
            f"{row['kind']} {key}: "
            + ", ".join(
                f"{n} {m:.4g} s ({row[f'{key}_over_inline'][n]:.2f}x)" for n, m in medians.items()
            ),
            flush=True,
        )


def gradient(kind: str, checkpoint: bool) -> dict:
    """Forward and gradient of the loss at B = 1 for each variant, all calls alternated."""
    p = jnp.asarray(ours.parameter_vector())
    calls, values, compile_s = {}, {}, {}
    for name, loop in VARIANTS.items():
        loss = ours.make_loss(kind, NUM_STEPS, checkpoint=checkpoint, stage_loop=loop)
        for part, fn in (("forward", jax.jit(loss)), ("gradient", jax.jit(jax.grad(loss)))):
            start = time.perf_counter()
            compiled = fn.lower(p).compile()
            compile_s[f"{name} {part}"] = time.perf_counter() - start
            values[f"{name} {part}"] = np.asarray(compiled(p))
            calls[f"{name} {part}"] = lambda c=compiled: jax.block_until_ready(c(p))
    timings = alternated(calls, GRADIENT_ROUNDS)
    row = dict(
        kind=kind,
        checkpoint=checkpoint,
        batch=1,
        compile_s=compile_s,
        median_s={key: t["median_s"] for key, t in timings.items()},
        fastest_s={key: t["fastest_s"] for key, t in timings.items()},
        gradient_over_forward={
            name: timings[f"{name} gradient"]["median_s"] / timings[f"{name} forward"]["median_s"]
            for name in VARIANTS
        },
        gradient_over_inline_gradient={
            name: timings[f"{name} gradient"]["median_s"] / timings["inline gradient"]["median_s"]
            for name in VARIANTS
        },
        max_gradient_difference={
            name: float(np.max(np.abs(values[f"{name} gradient"] - values["inline gradient"])))
            for name in VARIANTS
        },
        load_average=load_average(),
    )
    print(
        f"{kind} gradient checkpoint={checkpoint}: "
        + ", ".join(
            f"{n} {row['median_s'][n + ' gradient']:.3g} s "
            f"({row['gradient_over_inline_gradient'][n]:.2f}x inline, "
            f"{row['gradient_over_forward'][n]:.2f}x its forward)"
            for n in VARIANTS
        ),
        flush=True,
    )
    return row


def main() -> None:
    rows = [forward(kind) for kind in ours.KINDS]
    rows += [gradient(kind, c) for kind in ("task", "constrained") for c in (True, False)]
    path = write_json("stage_loop", dict(machine=machine(), **provenance(), rows=rows), RESULTS)
    print(f"wrote {path}")


if __name__ == "__main__":
    argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    ).parse_args()
    main()
