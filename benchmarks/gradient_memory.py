"""Memory of the gradient through the simulation against the horizon, with and without
checkpointing the scan.

    python benchmarks/gradient_memory.py [--quick]
    python benchmarks/gradient_memory.py --report    # rewrite the .md from the .json only

The gradient is that of the tuning loss (`rrr3jax.tuning.losses.Loss`, ISE + effort) with
respect to the per-joint gains, through `rrr3jax.simulation.rollout` (RK4, dt = 1 ms,
a saved sample every 10 steps), for

- the paper's model (eq. 31) under PD + gravity compensation, horizons 0.25-8 s;
- the full constrained model of canonical-1 under PD + gravity compensation,
  horizons 0.25 s and 1 s (each compilation takes about a minute on 2 cores).

Memory is XLA's `memory_analysis()` of the compiled gradient: `temp_size_in_bytes`
(the buffers live during the call: the scan's stored residuals dominate), which
is what checkpointing bounds. `Simulation(..., checkpoint=True)` stores one state per
step and recomputes the step from it, and keeps one state per saved sample,
recomputing the 10 steps between them (`jax.checkpoint` on the step and on the
block), so memory grows with the saved samples, not the steps.
Run time: median of 5 calls after compilation (`block_until_ready`).

Writes `benchmarks/results/gradient_memory.json` and `.md`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from common import ROBOT, provenance  # noqa: E402

from rrr3jax import robots  # noqa: E402
from rrr3jax.robots.config import config_from_dict, config_to_dict  # noqa: E402
from rrr3jax.simulation import Simulation  # noqa: E402
from rrr3jax.tuning.losses import Loss  # noqa: E402
from rrr3jax.tuning.objective import Parametrization, objective  # noqa: E402
from rrr3jax.tuning.scenarios import make_scenarios  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
DT, SAVE_EVERY = 1e-3, 10
LOSS = Loss(ise=1.0, effort=0.01, error_scale=0.005, torque_scale=0.1)
HORIZONS = {"paper": (0.25, 0.5, 1.0, 2.0, 4.0, 8.0), "full": (0.25, 1.0)}
QUICK = {"paper": (0.25, 1.0), "full": (0.25,)}


def simulation_for(model: str, horizon: float) -> Simulation:
    """canonical-1 in `model` ("paper" or "full") under PD + gravity compensation."""
    data = config_to_dict(robots.load(ROBOT))
    if model == "paper":
        data["model"] = {"kind": "paper", "reading": "eq31"}
        data["controller"] = dict(kind="pd_gravity", kp=20.0, kd=3.0, joint_step=0.005)
    else:
        data["model"] = {"kind": "full", "formulation": "constrained"}
        data["controller"] = dict(
            kind="pd_gravity", kp=20.0, kd=3.0, target_pose=[0.76, 0.44, 0.02]
        )
    data["simulation"] = dict(duration=horizon, dt=DT, save_every=SAVE_EVERY, integrator="rk4")
    return Simulation.from_config(config_from_dict(data), jnp.float64)


def measure(model: str, horizon: float, checkpoint: bool) -> dict:
    sim = simulation_for(model, horizon).replace(checkpoint=checkpoint)
    parametrization = Parametrization()
    scenarios = make_scenarios(sim)
    z = parametrization.initial(sim.gains, sim.controller)

    def loss(z, sim, scenarios):
        return objective(z, sim, LOSS, scenarios, parametrization)

    start = time.perf_counter()
    compiled = jax.jit(jax.grad(loss)).lower(z, sim, scenarios).compile()
    compile_seconds = time.perf_counter() - start
    memory = compiled.memory_analysis()
    times = []
    for _ in range(5):
        start = time.perf_counter()
        jax.block_until_ready(compiled(z, sim, scenarios))
        times.append(time.perf_counter() - start)
    grad = compiled(z, sim, scenarios)
    return dict(
        model=model,
        horizon_s=horizon,
        num_steps=sim.num_steps,
        checkpoint=checkpoint,
        temp_bytes=int(memory.temp_size_in_bytes),
        argument_bytes=int(memory.argument_size_in_bytes),
        output_bytes=int(memory.output_size_in_bytes),
        compile_s=compile_seconds,
        run_median_s=statistics.median(times),
        grad_kp=np.asarray(grad["kp"]).tolist(),
    )


def markdown(document: dict) -> str:
    """`gradient_memory.md` from the document `main` writes to `gradient_memory.json`."""
    rows = document["rows"]
    lines = [
        "# Gradient memory against the horizon (`benchmarks/gradient_memory.py`)",
        "",
        f"RK4, dt = {document['dt_s'] * 1e3:g} ms, a saved sample every "
        f"{document['save_every']} steps; XLA CPU temp bytes of the compiled gradient of "
        "ISE + effort with respect to the per-joint gains.",
        "",
        "| model | horizon [s] | steps | temp, no checkpoint [MiB] | temp, checkpoint [MiB] "
        "| ratio | run, no checkpoint [ms] | run, checkpoint [ms] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row["checkpoint"]:
            continue
        twin = next(
            r for r in rows
            if (r["model"], r["horizon_s"]) == (row["model"], row["horizon_s"]) and r["checkpoint"]
        )  # fmt: skip
        lines.append(
            f"| {row['model']} | {row['horizon_s']:g} | {row['num_steps']} "
            f"| {row['temp_bytes'] / 2**20:.3f} | {twin['temp_bytes'] / 2**20:.3f} "
            f"| {row['temp_bytes'] / max(twin['temp_bytes'], 1):.1f} "
            f"| {row['run_median_s'] * 1e3:.1f} | {twin['run_median_s'] * 1e3:.1f} |"
        )
    machine = document["machine"]
    run = f"Machine: {machine['platform']}, jax {machine['jax']}"
    if document.get("commit"):
        run += f"; commit {document['commit']}, {document['date']}"
    if document.get("load_average"):
        before, after = document["load_average"]
        run += f"; 1-minute load average {before:.1f} before, {after:.1f} after"
    return "\n".join(lines + ["", run + ".", ""])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer horizons (a smoke run)")
    parser.add_argument(
        "--report", action="store_true", help="rewrite the .md from the .json, measure nothing"
    )
    args = parser.parse_args(argv)
    if args.report:
        document = json.loads((RESULTS / "gradient_memory.json").read_text())
        (RESULTS / "gradient_memory.md").write_text(markdown(document))
        print(markdown(document))
        return 0
    horizons = QUICK if args.quick else HORIZONS
    load_before = os.getloadavg()[0]
    rows = []
    for model, values in horizons.items():
        for horizon in values:
            for checkpoint in (False, True):
                row = measure(model, horizon, checkpoint)
                rows.append(row)
                print(
                    f"{model:5s} T = {horizon:5.2f} s ({row['num_steps']:5d} steps) checkpoint "
                    f"{checkpoint!s:5s}: temp {row['temp_bytes'] / 2**20:9.3f} MiB, run "
                    f"{row['run_median_s'] * 1e3:8.1f} ms, compile {row['compile_s']:.1f} s",
                    flush=True,
                )
    for row in rows:  # the same gradient either way
        twin = next(
            r for r in rows
            if (r["model"], r["horizon_s"]) == (row["model"], row["horizon_s"])
            and r["checkpoint"] != row["checkpoint"]
        )  # fmt: skip
        row["grad_matches_other"] = bool(np.allclose(row["grad_kp"], twin["grad_kp"], rtol=1e-10))
    document = dict(
        description=__doc__.splitlines()[0],
        dt_s=DT,
        save_every=SAVE_EVERY,
        machine=dict(
            platform=platform.platform(),
            processor=platform.processor(),
            jax=jax.__version__,
            backend=jax.default_backend(),
        ),
        load_average=[load_before, os.getloadavg()[0]],
        **provenance(),
        rows=rows,
    )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "gradient_memory.json").write_text(json.dumps(document, indent=2) + "\n")
    (RESULTS / "gradient_memory.md").write_text(markdown(document))
    print(markdown(document))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
