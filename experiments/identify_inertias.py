"""Identify the inertias of a 3RRR from an excitation trajectory, three ways.

    python experiments/identify_inertias.py --out results/identify_inertias

The "true" robot is canonical-1 with other inertias (rotors, link masses, COMs
off the middles, link inertias that are not uniform rods, joint damping);
canonical-1's own values are the prior. It tracks a multi-sine of the platform
pose around home (harmonics 1, 2, 3, 5 of 0.5 Hz; +-6 cm, +-0.25 rad; far from
every singularity) under task-space computed torque, simulated by the full
constrained model (RK4, 1 ms). From the first second of the recorded joint
angles, rates and torques:

1. the regressor of the inverse dynamics, its rank and the identifiable
   combinations (base parameters);
2. least squares, equation error (optax L-BFGS) and output error (multiple
   shooting through the simulator, 0.1 s segments, Levenberg-Marquardt) on the
   noiseless data: every base parameter against the truth;
3. the same on data with encoder and torque noise (no rate sensor: rates and
   accelerations from smoothing splines), with Fisher (Gauss-Newton) 95 %
   intervals;
4. noise studies: least squares and equation error vmapped over many noisy
   copies (torque noise alone, where their Fisher intervals are exact; encoder
   and torque noise, where the accelerations come from differentiating noisy
   angles), the output error over a few: bias, spread, and how well the Fisher
   sigmas predict it.

Writes `summary.md`, `noiseless/` and `noisy/` (tables, JSON, fit plots),
`noise_study.png`, `excitation.png`.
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
from rrr3jax.dynamics.constrained import ConstrainedModel  # noqa: E402
from rrr3jax.identification import (  # noqa: E402
    IdentifyOptions,
    Noise,
    add_noise,
    identify,
    relative_errors,
)
from rrr3jax.identification.data import smoothing_penalties  # noqa: E402
from rrr3jax.identification.excitation import excitation_data, multisine_pose  # noqa: E402
from rrr3jax.identification.study import noise_study  # noqa: E402
from rrr3jax.identification.summary import write_report  # noqa: E402
from rrr3jax.simulation import Simulation  # noqa: E402

TRUE_INERTIA = dict(
    rotor=[0.1, 0.11, 0.09],
    proximal_mass=[0.2, 0.25, 0.18],
    proximal_com=[0.5, 0.45, 0.55],
    proximal_inertia=[0.003, 0.0035, 0.0025],
    distal_mass=[0.2, 0.22, 0.17],
    distal_com=[0.5, 0.52, 0.48],
    distal_inertia=[0.0027, 0.003, 0.0022],
    platform_mass=0.3,
    platform_inertia=0.1,
    joint_damping=[0.02, 0.03, 0.025],
)
AMPLITUDE = (0.06, 0.06, 0.25)  # [m, m, rad]
BASE_FREQUENCY, HARMONICS = 0.5, (1, 2, 3, 5)  # [Hz]
DURATION, DT = 1.0, 1e-3  # [s]
TORQUE_NOISE = Noise(tau=0.02)  # [N m]
NOISE = Noise(theta=2e-5, tau=0.02)  # [rad, N m]: a 16-bit encoder and current sensing
STUDY_COUNT, STUDY_OUTPUT_ERROR = 12, 2


def true_robot(prior: Simulation):
    inertia = prior.params.inertia._replace(
        **{k: jnp.asarray(v, jnp.float64) for k, v in TRUE_INERTIA.items()}
    )
    return prior.params._replace(inertia=inertia)


def comparison_table(result, truth) -> str:
    """Per base parameter: truth, each estimate and its relative error."""
    true_base = result.base_of(truth)
    methods = list(result.estimates)
    expressions = result.identifiability.expressions
    lines = [
        "| base parameter | true | " + " | ".join(methods) + " | rel. error "
        + " / ".join(methods) + " |",
        "|---|---|" + "---|" * len(methods) + "---|",
    ]  # fmt: skip
    for k, expression in enumerate(expressions):
        values = [result.estimates[m].base[k] for m in methods]
        errors = [relative_errors(v, true_base[k]) for v in values]
        lines.append(
            f"| `{expression}` | {true_base[k]:.6g} | "
            + " | ".join(f"{v:.6g}" for v in values)
            + " | "
            + " / ".join(f"{e:.1e}" for e in errors)
            + " |"
        )
    worst = {
        m: float(np.max(relative_errors(result.estimates[m].base, true_base))) for m in methods
    }
    lines.append("")
    lines.append(
        "Largest relative error: " + ", ".join(f"{m} {e:.2e}" for m, e in worst.items()) + "."
    )
    return "\n".join(lines)


def interval_table(result, truth) -> str:
    """Estimates with 95 % Fisher intervals, and whether each covers the truth."""
    true_base = result.base_of(truth)
    methods = list(result.estimates)
    lines = [
        "| base parameter | true | " + " | ".join(f"{m} (95 %)" for m in methods) + " |",
        "|---|---|" + "---|" * len(methods),
    ]
    covered = {m: 0 for m in methods}
    for k, name in enumerate(result.base_names()):
        cells = []
        for m in methods:
            e = result.estimates[m]
            half = 1.96 * e.base_standard_errors[k]
            inside = abs(e.base[k] - true_base[k]) <= half
            covered[m] += inside
            cells.append(f"{e.base[k]:.5g} ± {half:.2g}{'' if inside else ' (x)'}")
        lines.append(f"| `{name}` | {true_base[k]:.5g} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "Truths inside the 95 % interval: "
        + ", ".join(f"{m} {covered[m]}/{len(true_base)}" for m in methods)
        + " ((x) marks a miss)."
    )
    return "\n".join(lines)


def study_figure(path: Path, studies) -> None:
    fig, ax = plt.subplots(figsize=(11, 4.5))
    names = next(iter(studies.values())).names
    x = np.arange(len(names))
    width = 0.8 / len(studies)
    for k, (method, study) in enumerate(studies.items()):
        rel = study.relative_error
        offset = (k - (len(studies) - 1) / 2) * width
        ax.errorbar(
            x + offset, np.mean(rel, 0), yerr=np.std(rel, 0, ddof=1), fmt="o", ms=4,
            capsize=3, label=f"{method}: mean ± std over {rel.shape[0]}",
        )  # fmt: skip
        predicted = np.mean(study.standard_errors, 0) / np.abs(study.truth)
        ax.plot(x + offset, predicted, "_", ms=10, color="k")
        ax.plot(x + offset, -predicted, "_", ms=10, color="k")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e-4)
    ax.set_xticks(x, [n.replace("'", "") for n in names], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("relative error of the base parameter")
    ax.set_title("Noise study (black ticks: ± mean Fisher sigma)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def excitation_figure(path: Path, data, trajectory) -> None:
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = np.asarray(trajectory.t)
    axes[0].plot(t, np.asarray(trajectory.pose) - np.asarray(trajectory.pose)[0])
    axes[0].set_ylabel("X - X(0) [m, m, rad]")
    axes[1].plot(data.t, data.theta - data.theta[0])
    axes[1].set_ylabel(r"$\theta - \theta(0)$ [rad]")
    axes[2].plot(data.t, data.tau)
    axes[2].set_ylabel(r"$\tau$ [N m]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(
        "Excitation: computed-torque tracking of a multi-sine pose "
        f"(min type I margin {float(np.min(trajectory.type_i_margin)):.2f}, "
        f"type II {float(np.min(trajectory.type_ii_margin)):.2f})",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    args = parser.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "noiseless").mkdir(exist_ok=True)
    (out / "noisy").mkdir(exist_ok=True)
    start = time.perf_counter()
    timings = {}

    prior = Simulation.from_config(robots.load("canonical-1", dtype=jnp.float64))
    truth = true_robot(prior)
    reference = multisine_pose(
        truth, prior.initial.pose, AMPLITUDE, BASE_FREQUENCY, HARMONICS, dtype=jnp.float64
    )
    clock = time.perf_counter()
    clean, trajectory = excitation_data(ConstrainedModel(), truth, reference, DURATION, DT)
    timings["simulate the excitation"] = time.perf_counter() - clock
    excitation_figure(out / "excitation.png", clean, trajectory)

    clock = time.perf_counter()
    noiseless = identify(prior, clean)
    timings["identify (noiseless, three estimators)"] = time.perf_counter() - clock
    write_report(out / "noiseless", noiseless, truth, header="# Noiseless data")

    encoders = clean._replace(theta_rate=None)  # angles and torques only
    noisy_data = add_noise(encoders, NOISE, np.random.default_rng(0))
    smoothing = smoothing_penalties(noisy_data.t, noisy_data.theta)  # GCV, reused below
    clock = time.perf_counter()
    noisy = identify(prior, noisy_data, IdentifyOptions(noise=NOISE, smoothing=smoothing))
    timings["identify (noisy, three estimators)"] = time.perf_counter() - clock
    write_report(out / "noisy", noisy, truth, header="# Noisy data")

    clock = time.perf_counter()
    torque_studies = noise_study(
        prior, clean, truth, TORQUE_NOISE, STUDY_COUNT, seed=1, reference=noiseless
    )
    timings[f"torque-noise study, least squares + equation error ({STUDY_COUNT}, vmapped)"] = (
        time.perf_counter() - clock
    )
    clock = time.perf_counter()
    sensor_options = IdentifyOptions(
        estimators=("least_squares", "equation_error"), smoothing=smoothing
    )
    studies = noise_study(
        prior, encoders, truth, NOISE, STUDY_COUNT, sensor_options, seed=2, reference=noiseless
    )
    timings[f"sensor-noise study, least squares + equation error ({STUDY_COUNT}, vmapped)"] = (
        time.perf_counter() - clock
    )
    clock = time.perf_counter()
    studies.update(
        noise_study(
            prior,
            encoders,
            truth,
            NOISE,
            STUDY_OUTPUT_ERROR,
            sensor_options.replace(estimators=("output_error",)),
            seed=2,
            reference=noiseless,
        )
    )
    timings[f"sensor-noise study, output error ({STUDY_OUTPUT_ERROR}, looped)"] = (
        time.perf_counter() - clock
    )
    study_figure(out / "noise_study.png", studies)

    report = noiseless.identifiability
    null = report.null_space[:, 0]
    null_terms = " ".join(
        f"{null[i] / null[-1]:+.4g} {report.names[i]}"
        for i in np.argsort(-np.abs(null))
        if abs(null[i]) > 1e-6
    )
    total = time.perf_counter() - start
    lines = [
        "# Identifying the inertias of the 3RRR",
        "",
        f"canonical-1's geometry with other inertias ({', '.join(TRUE_INERTIA)}); the prior is "
        "canonical-1. Excitation: task-space computed torque (kp = 400, kd = 40) tracking a "
        f"multi-sine pose, harmonics {HARMONICS} of {BASE_FREQUENCY} Hz, amplitude {AMPLITUDE} "
        f"(m, m, rad), simulated by the constrained full model (RK4, {DT * 1e3:g} ms); "
        f"{DURATION:g} s used ({clean.t.size} samples). See `excitation.png`.",
        "",
        "## Identifiability",
        "",
        f"The regressor (`tau = Y pi`, {len(report.names)} linear parameters: per chain "
        "a = rotor + J1 + m1 r1^2 + m2 l1^2, b = J2 + m2 r2^2, the first moments m1 r1 + m2 l1 "
        "and m2 r2 (the coupling m2 l1 r2 is l1 times the latter), the platform inertia, the "
        f"damping, the platform mass) has rank **{report.rank}**. Singular values of the "
        "column-normalized stacked regressor: "
        + ", ".join(f"{s:.3g}" for s in report.singular_values)
        + ".",
        "",
        f"Null direction (scaled to +1 platform mass): {null_terms}. A third of the platform "
        "mass at each platform joint C_i is indistinguishable from distal-link mass there, so "
        "the platform mass is folded into the base parameters:",
        "",
        *[f"- `{e}`" for e in report.expressions],
        "",
        "## Noiseless data: true, least squares, equation error, output error",
        "",
        comparison_table(noiseless, truth),
        "",
        "Physical parameters (free fields; COMs, the proximal links' own inertia and the "
        "platform mass are held at the prior, as the data cannot separate them): "
        "`noiseless/identification.md`.",
        "",
        f"## Noisy data (sigma: theta {NOISE.theta:g} rad, tau {NOISE.tau:g} N m; no rate "
        "sensor: rates and accelerations from cubic smoothing splines, penalties by GCV)",
        "",
        interval_table(noisy, truth),
        "",
        "Fits: `noisy/fit_torque.png`, `noisy/fit_output_error.png`.",
        "",
        "## Noise studies",
        "",
        f"### Torque noise alone (sigma {TORQUE_NOISE.tau:g} N m)",
        "",
        "The regressor is exact, so least squares is the exact maximum-likelihood estimate "
        "and its Fisher intervals are exact; the equation error reaches the same optimum.",
        "",
        *[s.markdown() + "\n" for s in torque_studies.values()],
        f"### Encoder and torque noise (sigma theta {NOISE.theta:g} rad, tau {NOISE.tau:g} N m)",
        "",
        "Least squares and equation error now regress on accelerations differentiated from "
        "noisy angles (GCV smoothing splines, the first and last two bandwidths of the record "
        "dropped, where a natural spline's accelerations are wrong): errors in the variables. "
        "At this noise level they stay small, and the Fisher intervals, with the noise level "
        "estimated from the residuals, still cover the truth about as often as they should. "
        "The output error compares angles with angles and needs no derivative; its intervals "
        "are narrower, but they count the angle noise only: the torque noise drives the "
        "open-loop segments as process noise, so they are too optimistic. "
        "See `noise_study.png`.",
        "",
        *[s.markdown() + "\n" for s in studies.values()],
        "",
        "## Runtime",
        "",
        "| step | seconds (compilation included) |",
        "|---|---|",
        *[f"| {k} | {v:.1f} |" for k, v in timings.items()],
        f"| total | {total:.1f} |",
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
