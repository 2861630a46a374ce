"""Kp x Kd maps of settling time and overshoot: the paper's model beside the full model.

    python experiments/gain_heatmaps.py --out results/gain_heatmaps

canonical-1 takes a joint step of 0.005 rad on every joint (the paper's step)
from the home pose. Both models run a PD with gravity compensation
(`pd_gravity`: the model's own static gravity torque added): the paper model
(eq. 31, rotor inertia only) and the full constrained model (links and
platform, coupled). A plain PD, the paper's Fig. 3 controller, cannot hold
canonical-1 against gravity at small gains: a short check on the full model
runs it along the Kp axis and reports where the robot falls or stays off target.

Writes `gain_heatmaps.png` (2 x 2 panels), `plain_pd_check.png` and `summary.md`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rrr3jax import robots  # noqa: E402
from rrr3jax.dynamics.base import STATUS_NAMES  # noqa: E402
from rrr3jax.simulation import Simulation  # noqa: E402
from rrr3jax.sweeps import sweep  # noqa: E402
from rrr3jax.sweeps.batches import grid  # noqa: E402

STEP = 0.005  # [rad], the paper's joint step


def simulation_for(model: str, controller: str, duration: float, dt: float) -> Simulation:
    """canonical-1 stepping every joint by `STEP` under `controller`."""
    import dataclasses

    config = robots.load("canonical-1", dtype=jnp.float64)
    if model == "paper":
        model_config = dataclasses.replace(
            config.model, kind="paper", formulation=None, reading="eq31",
            linearization_pose=config.initial_pose,
        )  # fmt: skip
    else:
        model_config = dataclasses.replace(config.model, kind="full", formulation="constrained")
    controller_config = dataclasses.replace(
        config.controller, kind=controller, kp=np.full(3, 1.0), kd=np.full(3, 0.1),
        target_joints=None, joint_step=np.full(3, STEP), target_pose=None, trajectory=None,
    )  # fmt: skip
    simulation = dataclasses.replace(config.simulation, duration=duration, dt=dt)
    config = dataclasses.replace(
        config, model=model_config, controller=controller_config, simulation=simulation
    )
    return Simulation.from_config(config, jnp.float64)


def edges(values: np.ndarray) -> np.ndarray:
    logs = np.log10(values)
    middle = 0.5 * (logs[1:] + logs[:-1])
    return 10 ** np.concatenate([[2 * logs[0] - middle[0]], middle, [2 * logs[-1] - middle[-1]]])


def shown_values(result, metric: str) -> np.ndarray:
    """`metric` on the grid (kp, kd), NaN where not finite or the element failed."""
    values = np.where(result.on_grid("status") == 0, result.on_grid(metric), np.nan)
    return np.where(np.isfinite(values), values, np.nan)


def draw(path: Path, kp, kd, results: dict) -> None:
    metrics = (("settling_time", "settling time (2%) [s]"), ("overshoot", "overshoot [%]"))
    fig, axes = plt.subplots(2, len(results), figsize=(5.2 * len(results), 8.4), squeeze=False)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.8")
    for row, (metric, title) in enumerate(metrics):
        every = np.concatenate([shown_values(r, metric).ravel() for r in results.values()])
        vmax = np.nanmax(every) if np.isfinite(every).any() else 1.0  # one scale a row
        for column, (label, result) in enumerate(results.items()):
            ax = axes[row, column]
            shown = np.ma.masked_invalid(shown_values(result, metric).T)  # rows: kd
            mesh = ax.pcolormesh(edges(kp), edges(kd), shown, cmap=cmap, vmin=0, vmax=vmax)
            fig.colorbar(mesh, ax=ax, label=title)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("Kp [N m / rad]")
            ax.set_ylabel("Kd [N m s / rad]")
            grey = "not settled / failed" if metric == "settling_time" else "failed"
            ax.set_title(f"{label}\n{title} (grey: {grey})", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plain_pd_check(kp, kd_value, duration, dt):
    """The full model under a plain PD along the Kp axis, Kd fixed."""
    sim = simulation_for("full", "pd", duration, dt)
    return sweep(sim, grid({"gains.kp": kp, "gains.kd": [kd_value]}))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--points", type=int, default=16, help="gains per axis")
    parser.add_argument("--duration", type=float, default=2.0, help="[s]")
    parser.add_argument("--dt", type=float, default=0.002, help="rk4 step [s]")
    parser.add_argument("--kp", type=float, nargs=2, default=(0.1, 100.0), help="Kp range")
    parser.add_argument("--kd", type=float, nargs=2, default=(0.01, 10.0), help="Kd range")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    kp = np.geomspace(*args.kp, args.points)
    kd = np.geomspace(*args.kd, args.points)
    begin = time.perf_counter()
    results, timings = {}, {}
    for label, model in (("paper model (eq. 31)", "paper"), ("full model (constrained)", "full")):
        sim = simulation_for(model, "pd_gravity", args.duration, args.dt)
        results[label] = result = sweep(sim, grid({"gains.kp": kp, "gains.kd": kd}))
        timings[label] = (result.compile_seconds, result.run_seconds)
    draw(args.out / "gain_heatmaps.png", kp, kd, results)
    check_kp = np.geomspace(0.01, args.kp[1], args.points)  # from the paper's Kp = 0.01
    plain_kd = 0.1  # the paper's Kd
    plain = plain_pd_check(check_kp, plain_kd, args.duration, args.dt)
    timings["full model, plain PD"] = (plain.compile_seconds, plain.run_seconds)

    fig, ax = plt.subplots(figsize=(6, 4))
    error = plain.metrics["steady_state_error"]
    failed = plain.metrics["status"] != 0
    ax.loglog(check_kp[~failed], error[~failed], "o-", label="final joint error (status ok)")
    if failed.any():
        ax.loglog(check_kp[failed], error[failed], "rx", ms=9, label="stopped (status not ok)")
    ax.axhline(0.02 * STEP, color="0.5", ls="--", label="2% band of the step")
    ax.set_xlabel("Kp [N m / rad]")
    ax.set_ylabel("final |error| [rad]")
    ax.set_title(f"full model, plain PD (Kd = {plain_kd:.3g}), {args.duration:g} s", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "plain_pd_check.png", dpi=110)
    plt.close(fig)

    lines = [
        "# Gain maps: settling time and overshoot over Kp x Kd",
        "",
        f"canonical-1, joint step of {STEP} rad on every joint from the home pose, "
        f"{args.duration:g} s at dt = {args.dt:g} s (rk4), {args.points} x {args.points} gains "
        f"(Kp {args.kp[0]:g}..{args.kp[1]:g} N m/rad, Kd {args.kd[0]:g}..{args.kd[1]:g} "
        "N m s/rad, log-spaced), the same gain on all joints. Controller: PD with gravity "
        "compensation (each model's own static gravity torque). Settling: the last time any "
        "joint leaves the 2% band of the step (`rrr3jax.simulation.metrics`); grey cells did "
        "not settle within the horizon or failed.",
        "",
        "![maps](gain_heatmaps.png)",
        "",
        "| model | settled | failed | best settling time | at Kp, Kd | overshoot there |",
        "|---|---:|---:|---:|---|---:|",
    ]
    for label, result in results.items():
        m = result.metrics
        settled = int(np.sum((m["status"] == 0) & np.isfinite(m["settling_time"])))
        best = result.best("settling_time")
        columns = result.columns()
        where = (
            f"{columns['gains.kp'][best]:.3g}, {columns['gains.kd'][best]:.3g}"
            if best is not None
            else "-"
        )
        best_t = f"{m['settling_time'][best]:.3g} s" if best is not None else "-"
        over = f"{m['overshoot'][best]:.3g} %" if best is not None else "-"
        lines.append(
            f"| {label} | {settled}/{result.batch.size} | {int(np.sum(m['status'] != 0))} | "
            f"{best_t} | {where} | {over} |"
        )
    paper_t, full_t = (shown_values(r, "settling_time") for r in results.values())
    both = np.isfinite(paper_t) & np.isfinite(full_t)
    if both.any():
        ratio = np.median(full_t[both] / paper_t[both])
        lines += [
            "",
            f"Where both settle ({both.sum()} gain pairs) the full model takes a median "
            f"{ratio:.2f} times the paper model's settling time, and it is slower in "
            f"{np.mean(full_t[both] > paper_t[both]):.0%} of them"
            + (
                ": the paper's eq. (31) keeps only the rotor inertia D_q, the full model adds "
                "the links and the platform (coupled through the Jacobians), so the same "
                "gains see more inertia."
                if ratio > 1
                else "."
            ),
        ]
    codes, counts = np.unique(plain.metrics["status"], return_counts=True)
    statuses = ", ".join(f"{STATUS_NAMES[int(c)]}: {n}" for c, n in zip(codes, counts, strict=True))
    holding = check_kp[(~failed) & (error <= 0.02 * STEP)]
    stopped = check_kp[failed]
    margins = np.minimum(plain.metrics["min_type_i_margin"], plain.metrics["min_type_ii_margin"])
    crossed = check_kp[margins < 0.01]
    lines += [
        "",
        "## A plain PD cannot hold canonical-1 at small gains",
        "",
        f"The same step on the full model with a plain PD (no gravity term, Kd = {plain_kd:g} "
        f"as in the paper), Kp from 0.01 (the paper's) to {args.kp[1]:g}: {statuses}. Gravity "
        "pulls the platform down and a PD balances it only with an error of about "
        "(gravity torque) / Kp. "
        f"At Kp = {check_kp[0]:.3g} the final joint error is {error[0]:.3g} rad "
        f"(the step is {STEP} rad); at Kp = {check_kp[-1]:.3g} it is {error[-1]:.3g} rad.",
        (
            f"The simulation stopped (status not ok) for Kp <= {stopped.max():.3g}."
            if stopped.size
            else "No run stopped: the full model carries on through singular configurations."
        ),
        (
            f"The robot fell through a singular configuration (a margin below 0.01 on the "
            f"way) in {crossed.size} of {check_kp.size} runs"
            + (
                f", every Kp up to {crossed.max():.3g} N m/rad."
                if np.array_equal(crossed, check_kp[: crossed.size])
                else f", the largest Kp {crossed.max():.3g} N m/rad."
            )
            if crossed.size
            else "No run came within a margin of 0.01 of a singularity."
        ),
        (
            f"The final error is inside the 2% band only for Kp >= {holding.min():.3g} N m/rad."
            if holding.size
            else "The final error stays outside the 2% band for every Kp of the axis."
        ),
        "",
        "![plain PD](plain_pd_check.png)",
        "",
        "| run | compile [s] | run [s] |",
        "|---|---:|---:|",
    ]
    lines += [f"| {k} | {c:.1f} | {r:.1f} |" for k, (c, r) in timings.items()]
    lines += ["", f"Total {time.perf_counter() - begin:.0f} s.", ""]
    (args.out / "summary.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
