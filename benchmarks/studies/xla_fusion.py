"""What XLA's CPU fusion costs the gradient, and why rrr3jax does not switch on XLA's remedy.

    python benchmarks/studies/xla_fusion.py    # studies/results/xla_fusion.{json,md} (6 min)
    python benchmarks/studies/xla_fusion.py --report    # rewrite the .md from the .json only

XLA's CPU fusion pass copies every cheap producer (multiply, add, select...) into
each fused kernel that reads it, since a kernel has one output. In the backward
loop of the rollout's gradient this multiplies the arithmetic: its multiplies per
robot-step before and after fusion are counted from XLA's own pass dumps. XLA has a
multi-output fusion pass for CPU, off by default; the backend option
`--xla_backend_extra_options=xla_cpu_use_multi_output_fusion` turns it on. Each
setting runs in its own child process (XLA reads `XLA_FLAGS` once):

- `gradient`: `ours.make_loss("task", 1000, checkpoint=True)` (the 13-leaf loss of
  `throughput.py`), forward and `jax.grad` at batch 1 and 64 (per-robot gradients,
  vmapped): compile, median and fastest of the calls, and the multiplies and adds
  per robot-step of every loop (`gradient_hlo.loop_profile`). At batch 1 the forward
  program and the gradients with `checkpoint=False` and `True` are also counted as
  XLA's fusion pass receives them (`--xla_dump_hlo_pass_re=^fusion$`): the arithmetic
  of the program itself, before any copying.
- `forward`: `simulate_batch` of each model at B = 1024 (compile and run), as in
  `throughput.py`'s grid.
- `abort`: `tests/test_full_dynamics.py -k symmetric`, whose fixture compiles one
  program of the structure tests (the rigid-body terms by two routes).
"""

from __future__ import annotations

import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # the suite's modules: common, ours, hlo
RESULTS = HERE / "results"
MULTI_OUTPUT_FUSION = "--xla_backend_extra_options=xla_cpu_use_multi_output_fusion"
SETTINGS = {"default": "", "multi-output fusion": MULTI_OUTPUT_FUSION}
GRADIENT_BATCHES = (1, 64)
FORWARD_BATCH = 1024


def _loops_before_fusion(dump: str, batch: int) -> list[list[dict]]:
    """Per module of the dump, in order, per `while` body: multiplies and adds per
    robot-step in the HLO that XLA's fusion pass was given."""
    import gradient_hlo

    names = sorted(glob.glob(f"{dump}/*jit_loss*.before_fusion.txt"))
    return [gradient_hlo.loop_profile(Path(name).read_text(), batch) for name in names]


def worker_gradient() -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import gradient_hlo
    import jax.numpy as jnp
    import ours
    from common import measure

    p = jnp.asarray(ours.parameter_vector())
    loss = ours.make_loss("task", 1000, checkpoint=True)
    rows = []
    for batch in GRADIENT_BATCHES:
        points = (
            p
            if batch == 1
            else jnp.tile(p, (batch, 1)) * (1.0 + 0.01 * jnp.linspace(0, 1, batch))[:, None]
        )
        total = loss if batch == 1 else jax.vmap(loss)
        row = dict(batch=batch)
        gradient = jax.grad(loss) if batch == 1 else jax.vmap(jax.grad(loss))
        for name, fn in (("forward", total), ("gradient", gradient)):
            start = time.perf_counter()
            compiled = jax.jit(fn).lower(points).compile()
            row[f"{name}_compile_s"] = time.perf_counter() - start
            timing = measure(
                lambda c=compiled, x=points: jax.block_until_ready(c(x)), 15 if batch == 1 else 5
            )
            row[f"{name}_s"], row[f"{name}_min_s"] = timing["median_s"], timing["min_s"]
            row[f"{name}_loops"] = gradient_hlo.loop_profile(compiled.as_text(), batch)
            row[f"{name}_value"] = jnp.ravel(compiled(points))[:13].tolist()
        row["gradient_over_forward"] = row["gradient_s"] / row["forward_s"]
        row["gradient_over_forward_fastest"] = row["gradient_min_s"] / row["forward_min_s"]
        rows.append(row)
    return dict(rows=rows)


def worker_unfused() -> dict:
    """The forward and both gradients' loops as XLA's fusion pass receives them (run with
    a pass dump, so the modules come in this order)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import ours

    p = jnp.asarray(ours.parameter_vector())
    jax.jit(ours.make_loss("task", 1000)).lower(p).compile()
    for checkpoint in (False, True):
        loss = ours.make_loss("task", 1000, checkpoint=checkpoint)
        jax.jit(jax.grad(loss)).lower(p).compile()
    forward, plain, checkpointed = _loops_before_fusion(os.environ["RRR3JAX_DUMP"], 1)
    return dict(forward=forward, gradient=plain, gradient_checkpoint=checkpointed)


def worker_forward() -> dict:
    import jax

    jax.config.update("jax_enable_x64", True)
    import ours
    from common import measure

    rows = []
    for kind in ours.KINDS:
        sim, values = ours.batched(kind, "float64", FORWARD_BATCH, num_steps=1000)
        compiled, compile_times = ours.compile_rollout(sim, values)
        timing = measure(lambda c=compiled, s=sim, v=values: jax.block_until_ready(c(s, v)), 3)
        rows.append(
            dict(
                kind=kind,
                batch=FORWARD_BATCH,
                **compile_times,
                run_s=timing["median_s"],
                robot_steps_per_s=FORWARD_BATCH * 1000 / timing["median_s"],
            )
        )
    return dict(rows=rows)


def _child(section: str, flags: str, extra_env: dict | None = None) -> dict:
    env = dict(os.environ, **(extra_env or {}), XLA_FLAGS=flags)
    out = subprocess.run(
        [sys.executable, __file__, "--worker", section],
        env=env,
        capture_output=True,
        text=True,
        cwd=HERE,
    )
    if out.returncode != 0:
        raise RuntimeError(f"{section} worker failed ({out.returncode}): {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _abort(flags: str) -> dict:
    from common import REPO

    env = dict(os.environ, XLA_FLAGS=flags, RRR3JAX_COMPILE_CACHE="off")
    command = [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider"]
    command += ["tests/test_full_dynamics.py", "-k", "symmetric"]
    out = subprocess.run(command, env=env, cwd=REPO, capture_output=True, text=True)
    check = re.findall(r"Check failed: .*", out.stdout + out.stderr)
    return dict(command=" ".join(command[1:]), returncode=out.returncode, check=check[:1])


def main() -> None:
    from common import load_average, provenance, write_json

    start, before = time.perf_counter(), load_average()
    results = {}
    for name, flags in SETTINGS.items():
        results[name] = dict(flags=flags)
        results[name]["gradient"] = _child("gradient", flags)["rows"]
        print(name, "gradient", results[name]["gradient"], flush=True)
        results[name]["forward"] = _child("forward", flags)["rows"]
        print(name, "forward", results[name]["forward"], flush=True)
        results[name]["abort"] = _abort(flags)
        print(name, "abort", results[name]["abort"], flush=True)
    with tempfile.TemporaryDirectory() as dump:
        flags = f"--xla_dump_to={dump} --xla_dump_hlo_pass_re=^fusion$"
        results["default"]["before_fusion"] = _child("unfused", flags, dict(RRR3JAX_DUMP=dump))
    payload = dict(
        settings=results,
        load_average_before=before,
        load_average_after=load_average(),
        wall_s=time.perf_counter() - start,
        script=Path(__file__).name,
        **provenance(),
    )
    write_json("xla_fusion", payload, RESULTS)
    (RESULTS / "xla_fusion.md").write_text(report(payload))


def report(payload: dict) -> str:
    """Markdown tables of `xla_fusion.json`."""
    s = payload["settings"]
    lines = [
        "# XLA's CPU fusion and the gradient",
        "",
        f"`python benchmarks/studies/{payload['script']}`, {payload['wall_s']:.0f} s, load "
        f"average {payload['load_average_before']} before, {payload['load_average_after']} "
        "after"
        + (f", commit {payload['commit']}, {payload['date']}." if payload.get("commit") else "."),
        'Loss: `ours.make_loss("task", 1000, checkpoint=True)` (13 leaves, 1 s, RK4 at 1 ms).',
        "",
        "## Gradient against forward",
        "",
        "| XLA setting | batch | forward [s] | gradient [s] | ratio (medians) | ratio (fastest) "
        "| compile fwd+grad [s] | backward loop: kernels, multiplies per robot-step |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for name, r in s.items():
        for row in r["gradient"]:
            back = row["gradient_loops"][-1]
            lines.append(
                f"| {name} | {row['batch']} | {row['forward_s']:.3g} | {row['gradient_s']:.3g} "
                f"| {row['gradient_over_forward']:.2f} "
                f"| {row['gradient_over_forward_fastest']:.2f} "
                f"| {row['forward_compile_s']:.1f}+{row['gradient_compile_s']:.1f} "
                f"| {back['kernels_per_step']}, {back['multiplies_per_robot_step']:.0f} |"
            )
    unfused = s["default"].get("before_fusion")
    if unfused:
        forward = unfused["forward"][0]["multiplies_per_robot_step"]
        lines += [
            "",
            "Multiplies per robot-step at batch 1 as XLA's fusion pass receives them (the "
            "program's arithmetic before any copying), per loop, and their sum over the "
            "forward program's:",
            "",
            "| program | loops | sum / forward |",
            "|---|---|---:|",
        ]
        for name, key in (
            ("forward", "forward"),
            ("gradient, checkpoint=False", "gradient"),
            ("gradient, checkpoint=True", "gradient_checkpoint"),
        ):
            loops = [loop["multiplies_per_robot_step"] for loop in unfused[key]]
            lines.append(
                f"| {name} | {' + '.join(f'{m:.0f}' for m in loops)} | {sum(loops) / forward:.2f} |"
            )
    lines += [
        "",
        f"## Forward rollouts at B = {FORWARD_BATCH} (float64, 1000 steps, one device)",
        "",
        "| XLA setting | model | trace+lower [s] | XLA compile [s] | run [s] | robot-steps/s |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for name, r in s.items():
        for row in r["forward"]:
            lines.append(
                f"| {name} | {row['kind']} | {row['lower_s']:.2f} | {row['compile_s']:.2f} "
                f"| {row['run_s']:.3f} | {row['robot_steps_per_s']:.3g} |"
            )
    lines += ["", "## Compiling the structure tests' program", ""]
    for name, r in s.items():
        a = r["abort"]
        outcome = "passes" if a["returncode"] == 0 else f"exits {a['returncode']}"
        detail = f": `{a['check'][0]}`" if a["check"] else ""
        lines.append(f"- {name}: `{a['command']}` {outcome}{detail}")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--worker":
        workers = dict(gradient=worker_gradient, forward=worker_forward, unfused=worker_unfused)
        print(json.dumps(workers[sys.argv[2]]()))
    elif sys.argv[1:] == ["--report"]:
        (RESULTS / "xla_fusion.md").write_text(
            report(json.loads((RESULTS / "xla_fusion.json").read_text()))
        )
    elif sys.argv[1:] in (["-h"], ["--help"]):
        print(__doc__)
    elif len(sys.argv) > 1:
        sys.exit(f"unknown arguments {sys.argv[1:]}: see --help")
    else:
        main()
