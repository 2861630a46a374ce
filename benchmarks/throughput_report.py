"""`throughput.md` and `throughput.png` from `results/throughput_*.json`, with the targets.

    python benchmarks/throughput.py --sections report   # or python benchmarks/throughput_report.py

The page shows what the JSON files hold, nothing else: the run (command, commit, date,
machine, load average), the targets with PASS/FAIL, and the tables and the figure.

Targets (checked here, reported as PASS/FAIL, never asserted by tests):
- the fast full formulation (`TaskModel`, float64) at 10x or more of MuJoCo's
  throughput (nthread = 2) at every batch of 1024 and up;
- the robust one (`ConstrainedModel`, float64) at 3x or more there;
- the gradient of the 1 s rollout loss (13 leaves) at most 4x the forward time;
- compile time (trace + lower + XLA compile) at most 5 s, at batch 1024, float64
  (the median of the `compile` section's repeats where it ran, else the grid's one);
- two host devices at least 1.8x one, at every batch measured;
- the gradient's memory at 1e5 steps under 2 GB (XLA temp + arguments + outputs).
"""

from __future__ import annotations

import json
import statistics

from common import DT, RESULTS

TARGET_BATCH = 1024


def _load(name: str) -> dict | None:
    path = RESULTS / f"throughput_{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _fmt(value, digits=3) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    return f"{value:.{digits}g}"


def _label(row: dict) -> str:
    if row["simulator"].startswith("rrr3jax"):
        devices = " 2 devices" if row.get("devices", 1) == 2 else ""
        return f"{row['simulator']} {row['dtype']}{devices}"
    if row["simulator"] == "mujoco":
        return f"mujoco nthread={row['nthread']}"
    return row["simulator"]


def _rows(*payloads) -> list[dict]:
    return [row for p in payloads if p for row in p["rows"] if row.get("devices", 1) == 1]


def _throughput_table(rows) -> list[str]:
    batches = sorted({r["batch"] for r in rows})
    labels = list(dict.fromkeys(_label(r) for r in rows))
    lines = [
        "| simulator | " + " | ".join(f"B = {b}" for b in batches) + " |",
        "|---|" + "---:|" * len(batches),
    ]
    for label in labels:
        cells = []
        for b in batches:
            match = [r for r in rows if _label(r) == label and r["batch"] == b]
            cells.append(
                f"{match[0]['robot_steps_per_s']:.3g} ({match[0]['robot_s_per_wall_s']:.3g})"
                if match
                else "-"
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return lines


def _ratio(rows, simulator, dtype, batch, against) -> float | None:
    mine = [
        r
        for r in rows
        if r["simulator"] == simulator and r.get("dtype") == dtype and r["batch"] == batch
    ]
    theirs = [r for r in against if r["batch"] == batch]
    if not mine or not theirs:
        return None
    return mine[0]["robot_steps_per_s"] / theirs[0]["robot_steps_per_s"]


def _times(ratio: float | None) -> str:
    return "not measured" if ratio is None else f"{ratio:.2g}x"


def _gradient_label(row: dict) -> str:
    return f"{row['kind']} {row['mode']}-mode checkpoint={row['checkpoint']} B={row['batch']}"


def _median(values) -> float:
    return float(statistics.median(values))


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("PASS" if ok else "FAIL")


def _reference_note(row: dict) -> str:
    """The machine's reference compile beside a model's, where the section recorded it."""
    if "reference_s" not in row:
        return ""
    return (
        f"; reference program {_median(row['reference_s']):.2f} s, model / reference "
        f"{row['over_reference_median']:.1f}"
    )


def targets(grid, mujoco, gradients, devices, memory, compiles=None) -> list[str]:
    lines = []
    rows = _rows(grid)
    two = [r for r in (devices or {"rows": []})["rows"] if r["devices"] == 2]
    mj = [r for r in (mujoco or {"rows": []})["rows"] if r.get("nthread") == 2]
    big = sorted({r["batch"] for r in mj if r["batch"] >= TARGET_BATCH})
    for simulator, needed in (("rrr3jax-task", 10.0), ("rrr3jax-constrained", 3.0)):
        one_device = {b: _ratio(rows, simulator, "float64", b, mj) for b in big}
        two_devices = {b: _ratio(two, simulator, "float64", b, mj) for b in big}
        judged = two_devices if any(v is not None for v in two_devices.values()) else one_device
        known = [v for v in judged.values() if v is not None]
        ok = (min(known) >= needed) if known else None
        lines.append(
            f"- {_verdict(ok)}: {simulator} float64 >= {needed:g}x MuJoCo (nthread=2) at "
            f"batch >= {TARGET_BATCH}, judged on 2 devices (both cores, as MuJoCo): "
            + ", ".join(
                f"B={b}: {_times(two_devices[b])} (1 device {_times(one_device[b])})" for b in big
            )
        )
    for simulator in ("rrr3jax-task", "rrr3jax-constrained"):
        ratios = {b: _ratio(rows, simulator, "float32", b, mj) for b in big}
        lines.append(
            f"- (information) {simulator} float32, 1 device, against MuJoCo: "
            + ", ".join(f"B={b}: {_times(v)}" for b, v in ratios.items())
        )
    if gradients:
        for row in gradients["rows"]:
            if "gradient_over_forward" in row:
                lines.append(
                    f"- {_verdict(row['gradient_over_forward'] <= 4.0)}: gradient <= 4x "
                    f"forward ({_gradient_label(row)}): "
                    f"{row['gradient_over_forward']:.2f}x ({row['gradient_s']:.3g} s "
                    f"against {row['forward_s']:.3g} s)"
                )
    if compiles:
        for r in compiles["rows"]:
            lines.append(
                f"- {_verdict(r['total_median_s'] <= 5.0)}: compile <= 5 s ({r['simulator']} "
                f"float64, B={r['batch']}): median {r['total_median_s']:.1f} s of "
                f"{len(r['compile_s'])} cold compiles ({r['total_min_s']:.1f}-"
                f"{r['total_max_s']:.1f} s; trace+lower {_median(r['lower_s']):.1f} s, "
                f"XLA {_median(r['compile_s']):.1f} s{_reference_note(r)})"
            )
    else:
        compile_rows = [r for r in rows if r["batch"] == TARGET_BATCH and r["dtype"] == "float64"]
        for r in compile_rows:
            total = r["lower_s"] + r["compile_s"]
            lines.append(
                f"- {_verdict(total <= 5.0)}: compile <= 5 s ({r['simulator']} float64, "
                f"B={TARGET_BATCH}): {total:.1f} s (trace+lower {r['lower_s']:.1f} s, "
                f"XLA {r['compile_s']:.1f} s)"
            )
    if devices:
        for r in (r for r in devices["rows"] if r["devices"] == 2):
            lines.append(
                f"- {_verdict(r['speedup_over_one_device'] >= 1.8)}: 2 devices >= "
                f"1.8x one ({r['simulator']}, B={r['batch']}): "
                f"{r['speedup_over_one_device']:.2f}x"
            )
    if memory:
        for r in memory["rows"]:
            if r["num_steps"] == 100000:
                lines.append(
                    f"- {_verdict(r['total_bytes'] < 2e9)}: gradient memory at 1e5 steps "
                    f"< 2 GB (checkpoint={r['checkpoint']}, save_every={r['save_every']}): "
                    f"{r['total_bytes'] / 1e6:.0f} MB"
                )
    return lines


def _plot(rows, path, cpus):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(8, 5.5))
    for label in dict.fromkeys(_label(r) for r in rows):
        mine = sorted((r["batch"], r["robot_steps_per_s"]) for r in rows if _label(r) == label)
        batches, values = zip(*mine, strict=True)
        style = ":" if "2 devices" in label else ("-" if "rrr3jax" in label else "--")
        axis.plot(batches, values, style, marker="o", label=label)
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel("batch (robots)")
    axis.set_ylabel("robot-steps per wall second (RK4, dt = 1 ms)")
    secondary = axis.secondary_yaxis("right", functions=(lambda s: s * DT, lambda r: r / DT))
    secondary.set_ylabel("robot-seconds per wall second")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=7, loc="lower right")
    axis.set_title(f"Throughput on {cpus} CPU cores: closed-loop PD, 1 s, RK4")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def write() -> str:
    grid, mujoco, numpy_, devices = (_load(n) for n in ("grid", "mujoco", "numpy", "devices"))
    accuracy, gradients, memory, bound, extras, compiles = (
        _load(n) for n in ("accuracy", "gradients", "memory", "bound", "extras", "compile")
    )
    sections = dict(
        grid=grid,
        compile=compiles,
        devices=devices,
        mujoco=mujoco,
        numpy=numpy_,
        accuracy=accuracy,
        gradients=gradients,
        memory=memory,
        bound=bound,
        extras=extras,
    )
    lines = ["# Throughput of rrr3jax against MuJoCo, NumPy and SciPy", ""]
    lines += _run_lines({name: p for name, p in sections.items() if p})
    checks = targets(grid, mujoco, gradients, devices, memory, compiles)
    passed = sum(line.startswith("- PASS") for line in checks)
    failed = sum(line.startswith("- FAIL") for line in checks)
    lines += ["## Targets", "", f"{passed} passed, {failed} failed.", ""] + checks
    rows = _rows(grid, mujoco, numpy_)
    if rows:
        lines += [
            "",
            "## Throughput: robot-steps per second (robot-seconds per wall second)",
            "",
            "One device (rrr3jax) or nthread = 2 (MuJoCo); float64 unless named; median "
            "over repeats; NumPy/SciPy rows are what was run (no extrapolation).",
            "",
        ]
        two = [r for r in (devices or {"rows": []})["rows"] if r["devices"] == 2]
        lines += _throughput_table(rows + two) + ["", "![throughput](throughput.png)", ""]
        cpus = next((p["machine"]["cpus"] for p in sections.values() if p), "?")
        _plot(rows + two, RESULTS / "throughput.png", cpus)
    if grid:
        lines += [
            "## Compile time [s] (trace+lower + XLA compile)",
            "",
            "| simulator | "
            + " | ".join(f"B = {b}" for b in sorted({r["batch"] for r in grid["rows"]}))
            + " |",
            "|---|" + "---:|" * len({r["batch"] for r in grid["rows"]}),
        ]
        batches = sorted({r["batch"] for r in grid["rows"]})
        for label in dict.fromkeys(_label(r) for r in grid["rows"]):
            times = {
                r["batch"]: f"{r['lower_s']:.1f}+{r['compile_s']:.1f}"
                for r in grid["rows"]
                if _label(r) == label
            }
            lines.append(f"| {label} | " + " | ".join(times.get(b, "-") for b in batches) + " |")
        wrong = [r for r in grid["rows"] if r["dtype"] != r["state_dtype"]]
        for r in wrong:
            lines.append(
                f"\nNote: {r['simulator']} asked for {r['dtype']} ran in {r['state_dtype']}."
            )
        lines.append("")
    if devices:
        lines += [
            "## One device against two host devices (same process)",
            "",
            "| simulator | batch | 1 device [steps/s] | 2 devices [steps/s] | speedup |"
            " cpu/wall 1 | cpu/wall 2 |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        for two in (r for r in devices["rows"] if r["devices"] == 2):
            one = next(
                r
                for r in devices["rows"]
                if r["devices"] == 1
                and r["simulator"] == two["simulator"]
                and r["batch"] == two["batch"]
            )
            lines.append(
                f"| {two['simulator']} | {two['batch']} | {one['robot_steps_per_s']:.3g}"
                f" | {two['robot_steps_per_s']:.3g} | {two['speedup_over_one_device']:.2f}"
                f" | {one['cpu_per_wall']} | {two['cpu_per_wall']} |"
            )
        lines.append("")
    if accuracy:
        lines += [
            "## Accuracy at dt = 1 ms over 1 s",
            "",
            f"Reference: {accuracy['reference']}; {accuracy['samples']} samples (every 1 ms).",
            "",
            "| simulator | max joint-angle error [rad] | at 1 s [rad] |",
            "|---|---:|---:|",
        ]
        for name, r in accuracy["results"].items():
            lines.append(
                f"| {name} | {r['max_theta_error_rad']:.2e} | {r['final_theta_error_rad']:.2e} |"
            )
        lines.append("")
    if gradients:
        lines += [
            "## Gradients of the 1 s rollout loss in 13 leaves",
            "",
            f"Loss: {gradients['loss']}; leaves: {', '.join(gradients['rows'][0]['leaves'])}.",
            "",
            "| variant | forward [s] | gradient [s] | gradient / forward | compile fwd+grad [s] |",
            "|---|---:|---:|---:|---:|",
        ]
        for r in (r for r in gradients["rows"] if "gradient_over_forward" in r):
            lines.append(
                f"| {_gradient_label(r)} | {r['forward_s']:.3g} | {r['gradient_s']:.3g} | "
                f"{r['gradient_over_forward']:.2f} | {r['forward_compile_s']:.1f}+"
                f"{r['gradient_compile_s']:.1f} |"
            )
        lines += [
            "",
            "Central finite differences (26 rollouts in one batch):",
            "",
            "| simulator | 26 rollouts [s] | max abs difference / max abs gradient |",
            "|---|---:|---:|",
        ]
        for r in (r for r in gradients["rows"] if "fd26_batched_s" in r):
            difference = r.get(
                "fd_relative_difference", r.get("relative_difference_to_task_autodiff")
            )
            against = (
                "FD against its autodiff"
                if "fd_relative_difference" in r
                else ("MuJoCo FD against rrr3jax-task autodiff")
            )
            lines.append(
                f"| {r['kind']} | {r['fd26_batched_s']:.3g} | {_fmt(difference)} ({against}) |"
            )
        lines.append("")
    if memory:
        lines += [
            "## Gradient memory against the horizon (XLA memory analysis)",
            "",
            "| steps | checkpoint | save_every | temp [MB] | total [MB] | compile [s] | run [s] |",
            "|---:|---|---:|---:|---:|---:|---:|",
        ]
        for r in memory["rows"]:
            lines.append(
                f"| {r['num_steps']} | {r['checkpoint']} | {r['save_every']} | "
                f"{r['temp_size_in_bytes'] / 1e6:.1f} | {r['total_bytes'] / 1e6:.1f} | "
                f"{r['compile_s']:.1f} | {_fmt(r['run_s'])} |"
            )
        lines.append("")
    if bound:
        lines += _bound_lines(bound, grid)
    if extras:
        lines += _extras_lines(extras)
    path = RESULTS / "throughput.md"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _machine(machine: dict) -> str:
    return (
        f"{machine['processor']}, {machine['cpus']} CPUs ({machine['affinity']} usable), "
        f"Python {machine['python']}, jax {machine['jax']}, MuJoCo {machine['mujoco']}, "
        f"NumPy {machine['numpy']}, SciPy {machine['scipy']}"
    )


def _run_lines(sections: dict[str, dict]) -> list[str]:
    """The run behind the page: command, commit, date and machine (once where every section
    shares them, else per section), and the load average and wall time of each section."""
    if not sections:
        return ["No results in `benchmarks/results/throughput_*.json` yet.", ""]

    def commit(p):
        return p.get("commit") or "not recorded"

    def date(p):
        return p["date"][:10] if p.get("date") else "not recorded"

    def machine(p):
        return _machine(p["machine"])

    def command(p):
        return f"`{p['command']}`" + (" (quick)" if p.get("quick") else "")

    fields = dict(command=command, commit=commit, date=date, machine=machine)
    shared = {k: f(next(iter(sections.values()))) for k, f in fields.items()}
    varying = [k for k, f in fields.items() if any(f(p) != shared[k] for p in sections.values())]
    lines = ["## Run", ""]
    lines += [f"- {k}: {v}" for k, v in shared.items() if k not in varying]
    wall = sum(p["wall_s"] for p in sections.values())
    loads = [
        v
        for p in sections.values()
        for v in (p["load_average_before"][0], p["load_average_after"][0])
    ]
    lines += [
        f"- {len(sections)} sections, {wall / 60:.0f} min; 1-minute load average "
        f"{min(loads):.2f} to {max(loads):.2f}",
        "",
        "| section | " + "".join(f"{k} | " for k in varying) + "wall [s] | load average before "
        "| after |",
        "|---|" + "---|" * len(varying) + "---:|---|---|",
    ]
    for name, p in sections.items():
        cells = "".join(f"{fields[k](p)} | " for k in varying)
        lines.append(
            f"| `{name}` | {cells}{p['wall_s']:.0f} | {p['load_average_before']} "
            f"| {p['load_average_after']} |"
        )
    return lines + [""]


def _bound_lines(bound, grid) -> list[str]:
    lines = ["## The bound", ""]
    costs = bound["transcendental_costs"]["costs"]
    lines += [
        f"Per element, on a cache-resident ({bound['transcendental_costs']['elements']},) "
        f"batch, {bound['transcendental_costs']['evaluations']:.0e} evaluations, "
        "CPU ns (net of the loop's multiply-add):",
        "",
        "| op | float64 | float32 |",
        "|---|---:|---:|",
    ]
    for op in ("multiply_add", "sin", "cos", "atan2", "sqrt", "divide"):
        lines.append(
            f"| {op} | {costs[f'float64.{op}']['cpu_ns_net']:.2f} | "
            f"{costs[f'float32.{op}']['cpu_ns_net']:.2f} |"
        )
    lines += [
        "",
        "Per robot and step (optimized HLO of the batch-1024 rollout, float64; "
        "XLA cost analysis of one step of one robot):",
        "",
        "| simulator | kernels/step | sin | cos | atan2 | sqrt | divide | multiplies | "
        "XLA flops | XLA transcendentals | libm floor [us] | bound [robot-steps/s, 2 cores]"
        " | achieved GFLOP/s (B=1024) |",
        "|---|" + "---:|" * 12,
    ]
    steps = bound["step_costs"]
    rows = {(r["model"], r["dtype"], r["batch"]): r for r in (grid or {"rows": []})["rows"]}
    for kind in ("task", "constrained", "paper"):
        counts = bound["hlo_counts"].get(f"{kind}.float64")
        if not counts:
            continue
        per = counts["per_robot_step"]
        floor_ns = sum(
            per.get(op, 0) * costs[f"float64.{name}"]["cpu_ns_net"]
            for op, name in (
                ("sine", "sin"),
                ("cosine", "cos"),
                ("atan2", "atan2"),
                ("sqrt", "sqrt"),
                ("divide", "divide"),
            )
        )
        flops = steps[kind]["step_full"]["flops"]
        row = rows.get((kind, "float64", TARGET_BATCH))
        achieved = flops * row["robot_steps_per_s"] / 1e9 if row else None
        lines.append(
            f"| {kind} | {counts['kernels_per_step']} | {per.get('sine', 0):.0f} | "
            f"{per.get('cosine', 0):.0f} | {per.get('atan2', 0):.0f} | {per.get('sqrt', 0):.0f} | "
            f"{per.get('divide', 0):.0f} | {counts['multiplies_per_robot_step']:.0f} | "
            f"{flops:.0f} |"
            f" {steps[kind]['step_full']['transcendentals']:.0f} | {floor_ns / 1e3:.2f} | "
            f"{2e9 / floor_ns if floor_ns else float('inf'):.3g} | {_fmt(achieved)} |"
        )
    lines += [
        "",
        "Parts of one step (XLA cost analysis, one robot, float64):",
        "",
        "| model | part | flops | transcendentals | bytes |",
        "|---|---|---:|---:|---:|",
    ]
    for kind, parts in steps.items():
        for part, c in parts.items():
            lines.append(
                f"| {kind} | {part} | {c['flops']:.0f} | {c['transcendentals']:.0f} | "
                f"{c['bytes accessed']:.0f} |"
            )
    lines += [
        "",
        "Step variants and prototypes at batch 1024, float64 (CPU us per robot-step; "
        "wall us; the lower the better):",
        "",
        "| variant | cpu us | wall us | load |",
        "|---|---:|---:|---:|",
    ]
    for name, r in bound["parts_and_prototypes"].items():
        lines.append(
            f"| {name} | {r['cpu_us_per_robot_step']:.3g} | "
            f"{r['wall_us_per_robot_step']:.3g} | {r['load_average'][0]} |"
        )
    lines += [
        "",
        f"The scan of `step` against rollout (max final-state difference): "
        f"{bound['replica_check']}",
        "",
    ]
    return lines


def _extras_lines(extras) -> list[str]:
    lines = [
        "## Cache-sized chunks and the compilation cache",
        "",
        "The batch in one `vmap` against `lax.map(..., batch_size=chunk)` (float64, 1 device):",
        "",
        "| variant | batch | robot-steps/s | cpu/wall | max difference | load |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, r in extras["chunking"].items():
        lines.append(
            f"| {name} | {r['batch']} | {r['robot_steps_per_s']:.3g} | "
            f"{r['cpu_per_wall']} | {r['difference']:.1e} | {r['load_average'][0]} |"
        )
    cache = extras["compilation_cache"]
    lines += [
        "",
        "Task rollout, B = 1024, float64, in a fresh process: cold "
        f"{cache['cold']['total_s']:.1f} s (trace+lower {cache['cold']['lower_s']:.1f} s, "
        f"XLA {cache['cold']['compile_s']:.1f} s); with JAX's persistent compilation cache "
        f"filled by the previous process {cache['warm_cache']['total_s']:.1f} s (trace+lower "
        f"{cache['warm_cache']['lower_s']:.1f} s, XLA {cache['warm_cache']['compile_s']:.1f}"
        " s).",
        "",
    ]
    return lines


if __name__ == "__main__":
    print(write())
