"""Sweep throughput in robot-steps per second, one device against two host devices.

    python benchmarks/sweep_throughput.py                      # batch 1 .. 16384, full model
    python benchmarks/sweep_throughput.py --model paper --max-batch 4096 --steps 50
    python benchmarks/sweep_throughput.py --report    # rewrite the .md from the .json only

For each batch size (powers of 4) the script sweeps `gains.kp` over that many
elements of canonical-1 in one chunk through `rrr3jax.sweeps.sweep`
(`sweep(sim, batch, SweepOptions(chunk_size=batch))`): the first
call compiles (timed apart, `compile_s`), then `--repeats` calls reuse the
compiled program and the median of their wall times gives the throughput
`batch * steps / median` (argument preparation, transfer and reading back the
metrics included, as a user sees it); small batches repeat until their runs
add up to `--min-time`. The one-device and the two-device runs
are separate subprocesses, the second with
`XLA_FLAGS=--xla_force_host_platform_device_count=2` (two CPU "devices" that
XLA runs on its thread pool; on a GPU machine the first run is the GPU).
Writes `benchmarks/results/sweep_throughput.json` and `.md`.

Models: `full` (constrained full model, PD with gravity compensation, the
robot a sweep of gains is about) or `paper` (the paper's model, PD; compiles
and runs much faster).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

from common import ROBOT, provenance

RESULTS = Path(__file__).resolve().parent / "results"


def _simulation(model: str, steps: int, dt: float):
    """canonical-1 under a PD (paper model) or PD + gravity compensation (full model)."""
    import tomllib

    import jax.numpy as jnp

    from rrr3jax import robots
    from rrr3jax.robots.config import config_from_dict
    from rrr3jax.simulation import Simulation

    data = tomllib.loads(robots.text(ROBOT))
    target = [0.77, 0.45, 0.02]
    if model == "paper":
        data["model"] = {"kind": "paper"}
        data["controller"] = {"kind": "pd", "kp": 5.0, "kd": 1.0, "target_pose": target}
    else:
        data["model"] = {"kind": "full", "formulation": "constrained"}
        data["controller"] = {"kind": "pd_gravity", "kp": 20.0, "kd": 2.0, "target_pose": target}
    data["simulation"] = {"duration": steps * dt, "dt": dt, "integrator": "rk4"}
    return Simulation.from_config(config_from_dict(data), jnp.float64)


def worker(args) -> None:
    """Measures every batch size on this process's devices; prints one JSON line."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    from rrr3jax.sweeps import SweepOptions, sweep
    from rrr3jax.sweeps.batches import samples

    sim = _simulation(args.model, args.steps, args.dt)
    rows = []
    for batch in args.batches:
        gains = {"gains.kp": np.geomspace(5.0, 50.0, batch)}
        options = SweepOptions(chunk_size=batch)
        begin = time.perf_counter()
        first = sweep(sim, samples(gains), options)
        first_s = time.perf_counter() - begin
        runs = []
        while len(runs) < args.repeats or (sum(runs) < args.min_time and len(runs) < 100):
            begin = time.perf_counter()
            again = sweep(sim, samples(gains), options)
            runs.append(time.perf_counter() - begin)
            assert again.traces == 0, "the compiled program was not reused"
        median = statistics.median(runs)
        rows.append(
            dict(
                batch=batch,
                devices=first.num_devices,
                compile_s=first.compile_seconds,
                first_call_s=first_s,
                run_median_s=median,
                run_s=runs,
                steps_per_s=batch * args.steps / median,
                ok=int((first.metrics["status"] == 0).sum()),
            )
        )
        print(
            f"# {first.num_devices} device(s), batch {batch}: {rows[-1]['steps_per_s']:.3g} "
            f"steps/s, compile {first.compile_seconds:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    info = dict(devices=[str(d) for d in jax.devices()], backend=jax.default_backend())
    print(json.dumps(dict(info=info, rows=rows)))


def measure(args, devices: int) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if devices > 1:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
        env["JAX_PLATFORMS"] = "cpu"
    command = [sys.executable, __file__, "--worker", "--model", args.model, "--steps",
               str(args.steps), "--dt", str(args.dt), "--repeats", str(args.repeats),
               "--min-time", str(args.min_time),
               "--batches", ",".join(map(str, args.batches))]  # fmt: skip
    done = subprocess.run(command, env=env, stdout=subprocess.PIPE, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def markdown(report: dict) -> str:
    s = report["settings"]
    one, two = (report["runs"][k]["rows"] for k in ("1", "2"))
    lines = [
        "# Sweep throughput",
        "",
        f"`python benchmarks/sweep_throughput.py {' '.join(s['argv'])}` on {s['machine']} "
        f"({s['cpus']} CPUs), jax {s['jax']}"
        + (f", commit {s['commit']}, {s['date']}" if s.get("commit") else "")
        + f": {s['model']} model, {s['steps']} rk4 steps "
        f"of {s['dt']} s an element, median of at least {s['repeats']} runs (and at least "
        f"{s['min_time']} s of them) after a compiling call.",
        "",
        "| batch | 1 device [steps/s] | 2 host devices [steps/s] | 2 / 1 | compile 1 [s] |"
        " compile 2 [s] |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for a, b in zip(one, two, strict=True):
        lines.append(
            f"| {a['batch']} | {a['steps_per_s']:.3g} | {b['steps_per_s']:.3g} | "
            f"{b['steps_per_s'] / a['steps_per_s']:.2f} | {a['compile_s']:.1f} | "
            f"{b['compile_s']:.1f} |"
        )
    before, after = s["load_average"]
    lines += [
        "",
        f"1-minute load average {before:.1f} before and {after:.1f} after, on {s['cpus']} "
        "CPUs (a load above the CPUs means other processes competed for them, and the "
        "ratios are rough).",
    ]
    lines += ["", "Devices: 1: " + ", ".join(report["runs"]["1"]["info"]["devices"])]
    lines += ["2: " + ", ".join(report["runs"]["2"]["info"]["devices"]), ""]
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=("full", "paper"), default="full")
    parser.add_argument("--steps", type=int, default=100, help="integrator steps an element")
    parser.add_argument("--dt", type=float, default=0.002, help="step [s]")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs, at least")
    parser.add_argument(
        "--min-time", type=float, default=2.0, help="repeat until the runs take this long [s]"
    )
    parser.add_argument("--max-batch", type=int, default=16384)
    parser.add_argument("--batches", type=lambda s: [int(b) for b in s.split(",")])
    parser.add_argument(
        "--report", action="store_true", help="rewrite the .md from the .json, measure nothing"
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.report:
        report = json.loads((RESULTS / "sweep_throughput.json").read_text())
        (RESULTS / "sweep_throughput.md").write_text(markdown(report))
        print(markdown(report))
        return
    if args.batches is None:
        args.batches = [4**k for k in range(8) if 4**k <= args.max_batch]
    if args.worker:
        worker(args)
        return
    import jax

    load_before = os.getloadavg()[0]
    runs = {str(n): measure(args, n) for n in (1, 2)}
    report = dict(
        settings=dict(
            argv=sys.argv[1:] if argv is None else list(argv),
            model=args.model,
            steps=args.steps,
            dt=args.dt,
            repeats=args.repeats,
            min_time=args.min_time,
            batches=args.batches,
            machine=platform.machine(),
            cpus=os.cpu_count(),
            jax=jax.__version__,
            load_average=[load_before, os.getloadavg()[0]],
            **provenance(),
        ),
        runs=runs,
    )
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "sweep_throughput.json").write_text(json.dumps(report, indent=2) + "\n")
    (RESULTS / "sweep_throughput.md").write_text(markdown(report))
    print(markdown(report))


if __name__ == "__main__":
    main()
