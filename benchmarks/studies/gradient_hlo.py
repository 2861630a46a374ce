"""Why the gradient costs more than 4x the forward pass: XLA's optimized HLO of both.

    python benchmarks/studies/gradient_hlo.py    # writes studies/results/gradient_hlo.json

For the 13-leaf loss of `ours.make_loss("task", 1000)` at batch 1 and 64 (per-robot
gradients, vmapped), forward and `jax.grad` with and without `checkpoint=True`:
for every `while` loop of the program (the rollout's scans, forward and backward),
the kernels (fusions and dots) its body launches per step, and the multiplies and
adds per robot and step (elements of those ops over the batch). At batch 1 a step
is bound by the kernels launched (each costs about the same, whatever its size);
at batch 64 by the arithmetic.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the suite's modules: common, ours, hlo
RESULTS = HERE / "results"

import hlo  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import ours  # noqa: E402
from common import load_average, provenance, write_json  # noqa: E402


def loop_profile(text: str, batch: int) -> list[dict]:
    """Per `while` body of an HLO module: kernels per step, multiplies and adds per robot."""
    comps = hlo.computations(text)
    rows = []
    for body in dict.fromkeys(re.findall(r"body=%?([\w.\-]+)", text)):
        reachable = hlo._reachable(comps, body)
        _, elements = hlo._count([line for c in reachable for line in comps[c]])
        kernels = sum(1 for line in comps[body] if " fusion(" in line or " dot(" in line)
        rows.append(
            dict(
                kernels_per_step=kernels,
                multiplies_per_robot_step=elements.get("multiply", 0) / batch,
                adds_per_robot_step=elements.get("add", 0) / batch,
            )
        )
    return rows


def main() -> None:
    p = jnp.asarray(ours.parameter_vector())
    results = []
    for batch in (1, 64):
        points = p if batch == 1 else jnp.tile(p, (batch, 1))
        for checkpoint in (False, True):
            loss = ours.make_loss("task", 1000, checkpoint=checkpoint)
            total = loss if batch == 1 else (lambda q, f=loss: jnp.sum(jax.vmap(f)(q)))
            for name, fn in (("forward", total), ("gradient", jax.grad(total))):
                if name == "forward" and checkpoint:
                    continue  # checkpointing changes only the gradient
                text = jax.jit(fn).lower(points).compile().as_text()
                loops = loop_profile(text, batch)
                results.append(dict(batch=batch, checkpoint=checkpoint, program=name, loops=loops))
                print(batch, checkpoint, name, loops, flush=True)
    payload = dict(rows=results, load_average=load_average(), script=Path(__file__).name)
    print(write_json("gradient_hlo", payload | provenance(), RESULTS))


if __name__ == "__main__":
    argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    ).parse_args()
    main()
