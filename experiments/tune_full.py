"""Tune the per-joint gains of the full model of canonical-1 for a step and a circle.

    python experiments/tune_full.py --out results/tune_full

The full closed-chain model (constrained formulation: links, platform and
rotors, through the loop-closure constraints) under PD + gravity compensation
(the model's own static gravity torque added), per-joint `Kp`, `Kd` tuned by
Adam (learning rate 0.1 on the log-gains), gradients through the simulation:

1. a step of the platform from home to home + (0.03 m, 0.02 m, 0.05 rad), over
   the loss ISE + 1e3 x overshoot + smooth 2% settling time [s] + 1e-3 x effort,
   averaged over three platform masses (0.2, 0.3, 0.4 kg; a robust design);
2. tracking a circle of the platform centre in task space, centre (0.75, 0.433) m
   (home), radius 0.05 m, period 1 s, from rest at its start, over the loss
   ISE + 1e-3 x effort, for the same three masses.

Both start from Kp = 20 N m/rad, Kd = 2 N m s/rad. The step is a circle of
radius zero, so both share one reference type and one compiled tuning step.
Joint errors count in units of 0.05 rad, torques in N m. RK4 at dt = 2 ms over
1 s, the controller sampled once per step and held (a 500 Hz zero-order hold; it
halves the compilation against evaluating it in every RK4 stage). Writes `step.png`,
`circle.png`, `loss_history.png` and `summary.md`.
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
from rrr3jax.controllers import CircleTrajectory  # noqa: E402
from rrr3jax.kinematics import inverse_kinematics  # noqa: E402
from rrr3jax.robots.config import config_from_dict, config_to_dict  # noqa: E402
from rrr3jax.simulation import Simulation  # noqa: E402
from rrr3jax.simulation.metrics import response_metrics  # noqa: E402
from rrr3jax.tuning import TuneOptions, evaluate, format_iteration, tune  # noqa: E402
from rrr3jax.tuning.losses import Loss, reference_angles  # noqa: E402
from rrr3jax.tuning.scenarios import make_scenarios  # noqa: E402
from rrr3jax.viz.plotting import save_loss_histories  # noqa: E402

HOME = np.array([0.75, 0.4330127, 0.0])
STEP_OFFSET = np.array([0.03, 0.02, 0.05])  # [m, m, rad]
CIRCLE = dict(center=(0.75, 0.4330127), radius=0.05, period=1.0)
MASSES = (0.2, 0.3, 0.4)  # [kg] platform masses of the robust batch
START = (20.0, 2.0)  # Kp [N m / rad], Kd [N m s / rad]
DURATION, DT, SAVE_EVERY = 1.0, 2e-3, 5
ITERATIONS = 40
SETTINGS = dict(error_scale=0.05, torque_scale=1.0)  # static: shared by both losses
LOSSES = {
    "step": Loss(ise=1.0, overshoot=1e3, settling=1.0, effort=1e-3, status=10.0, **SETTINGS),
    "circle": Loss(ise=1.0, effort=1e-3, status=10.0, **SETTINGS),
}


def full_simulation(initial_pose) -> Simulation:
    """canonical-1, constrained full model, PD + gravity compensation (sampled: held over
    each step, as on a real controller), at rest at `initial_pose`."""
    data = config_to_dict(robots.load("canonical-1"))
    data["model"] = {"kind": "full", "formulation": "constrained"}
    data["initial"] = {"pose": list(initial_pose), "velocity": [0.0, 0.0, 0.0]}
    data["controller"] = dict(
        kind="pd_gravity", kp=START[0], kd=START[1], trajectory=dict(kind="circle", **CIRCLE)
    )
    data["simulation"] = dict(duration=DURATION, dt=DT, save_every=SAVE_EVERY, integrator="rk4")
    sim = Simulation.from_config(config_from_dict(data), jnp.float64)
    return sim.replace(control="sampled")


def mass_samples(params):
    return [
        params._replace(inertia=params.inertia._replace(platform_mass=jnp.asarray(m)))
        for m in MASSES
    ]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    circle_start = HOME + np.array([CIRCLE["radius"], 0.0, 0.0])
    circle_sim = full_simulation(circle_start)
    step_sim = full_simulation(HOME)
    target = jnp.asarray(HOME + STEP_OFFSET)
    theta_target = inverse_kinematics(step_sim.params.geometry, target).theta
    zero, one = jnp.zeros((), target.dtype), jnp.ones((), target.dtype)
    step_reference = CircleTrajectory(target[:2], zero, one, target[2], theta_target)
    sims = {"step": step_sim, "circle": circle_sim}
    references = {"step": step_reference, "circle": circle_sim.reference}

    results, responses = {}, {}
    for name, sim in sims.items():
        scenarios = make_scenarios(sim, [references[name]], mass_samples(sim.params))
        print(f"{name}: Adam on per-joint Kp, Kd over {len(MASSES)} platform masses")
        options = TuneOptions(optimizer="adam", iterations=ITERATIONS, learning_rate=0.1)
        result = tune(
            sim, LOSSES[name], scenarios, options,
            callback=lambda record: print(format_iteration(record)),
        )  # fmt: skip
        results[name] = result
        runs = {}
        for label, scored in (("before", sim), ("after", result.simulation)):
            trajectories, terms = evaluate(scored, LOSSES[name], scenarios)
            nominal = jax.tree_util.tree_map(lambda a: a[1], trajectories)  # m_p = 0.3 kg
            desired = reference_angles(nominal, references[name], sim.params)
            metrics = response_metrics(nominal, desired)
            runs[label] = dict(
                t=np.asarray(nominal.t),
                theta=np.asarray(nominal.theta),
                desired=np.asarray(desired),
                pose=np.asarray(nominal.pose),
                tau=np.asarray(nominal.tau),
                metrics={k: float(v) for k, v in metrics._asdict().items()},
                terms={k: np.asarray(v) for k, v in terms.items()},
                status=int(np.max(np.asarray(trajectories.status))),
            )
        responses[name] = runs

    for name, runs in responses.items():
        fig, axes = plt.subplots(1, 3, figsize=(14, 4))
        for label, style in (("before", "--"), ("after", "-")):
            r = runs[label]
            for j in range(3):
                axes[0].plot(
                    r["t"],
                    r["desired"][:, j] - r["theta"][:, j],
                    style,
                    color=f"C{j}",
                    label=f"{label}, joint {j + 1}",
                )
                axes[1].plot(
                    r["t"], r["tau"][:, j], style, color=f"C{j}", label=f"{label}, joint {j + 1}"
                )
            axes[2].plot(
                r["pose"][:, 0],
                r["pose"][:, 1],
                style,
                color="k" if label == "after" else "0.5",
                label=label,
            )
        if name == "circle":
            angle = np.linspace(0, 2 * np.pi, 200)
            axes[2].plot(
                CIRCLE["center"][0] + CIRCLE["radius"] * np.cos(angle),
                CIRCLE["center"][1] + CIRCLE["radius"] * np.sin(angle),
                "r:",
                label="reference",
            )
        else:
            axes[2].plot(*target[:2], "r+", ms=12, label="target")
        axes[0].set_ylabel("joint error [rad]")
        axes[1].set_ylabel("tau [N m]")
        axes[2].set_xlabel("x [m]")
        axes[2].set_ylabel("y [m]")
        axes[2].set_aspect("equal", adjustable="datalim")
        for ax in axes[:2]:
            ax.set_xlabel("t [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        fig.suptitle(f"{name}, m_p = 0.3 kg: before (dashed) and after (solid) tuning")
        fig.tight_layout()
        fig.savefig(args.out / f"{name}.png", dpi=110)
        plt.close(fig)

    save_loss_histories(
        args.out / "loss_history.png",
        {name: result.history for name, result in results.items()},
        x="iteration",
        xlabel="Adam iteration",
        ylabel="loss (mean over the masses)",
    )

    lines = [
        "# Tuning the full model of canonical-1",
        "",
        "Constrained formulation, PD + gravity compensation (sampled, held over each step),",
        f"per-joint gains, Adam (lr 0.1 on log-gains, {ITERATIONS} iterations) from",
        f"Kp = {START[0]:g}, Kd = {START[1]:g}; losses averaged over platform masses {MASSES} kg",
        f"(one vmapped batch); RK4 at {DT * 1e3:g} ms over {DURATION:g} s. Metrics at",
        "m_p = 0.3 kg.",
        "",
        "| case | | Kp [N m/rad] | Kd [N m s/rad] | loss | ISE [rad^2 s] | IAE [rad s] "
        "| settling [s] | overshoot [%] | peak torque [N m] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, runs in responses.items():
        result = results[name]
        for label in ("before", "after"):
            r = runs[label]
            gains = sims[name].gains if label == "before" else result.gains
            loss = result.initial_loss if label == "before" else result.loss
            m = r["metrics"]
            kp = ", ".join(f"{v:.3g}" for v in np.asarray(gains.kp))
            kd = ", ".join(f"{v:.3g}" for v in np.asarray(gains.kd))
            step_only = (
                f"{m['settling_time']:.3g} | {m['overshoot']:.3g}" if name == "step" else "- | -"
            )
            lines.append(
                f"| {name} | {label} | {kp} | {kd} | {loss:.4g} | {m['ise']:.3g} | {m['iae']:.3g} "
                f"| {step_only} | {m['peak_torque']:.3g} |"
            )
    lines += [""]
    for name, result in results.items():
        lines.append(
            f"- {name}: loss {result.initial_loss:.4g} -> {result.loss:.4g} in"
            f" {len(result.history)} iterations, {result.evaluations} evaluations x"
            f" {len(MASSES)} masses ="
            f" {result.simulations} simulations (forward + backward); compile"
            f" {result.compile_seconds:.1f} s, iterations {result.run_seconds:.1f} s."
        )
    lines += [
        "",
        f"Wall time {time.perf_counter() - start:.0f} s, compilation included.",
        "",
    ]
    summary = "\n".join(lines)
    (args.out / "summary.md").write_text(summary)
    print(summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
