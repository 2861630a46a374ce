"""Identification layer: a result written to a folder, a markdown summary, JSON and fit plots."""

from __future__ import annotations

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from rrr3jax.identification.api import Identification, markdown_table, physical_table
from rrr3jax.identification.equation_error import torques
from rrr3jax.identification.regressor import params_from_linear
from rrr3jax.robots.params import RobotParams


def predicted_torques(result: Identification, method: str) -> np.ndarray:
    """Torques (N, 3) the estimate `method` predicts along the measured motion
    (least squares: its base parameters with the folded parameters at zero)."""
    estimate = result.estimates[method]
    prior = result.parametrization.prior
    if estimate.params is not None:
        params = estimate.params
    else:
        report = result.identifiability
        linear = np.zeros(len(report.names))
        linear[report.independent] = estimate.base
        params = params_from_linear(result.model, jnp.asarray(linear), prior)
    return np.asarray(torques(result.model, params, result.samples))


def summary_markdown(result: Identification, truth: RobotParams | None = None) -> str:
    """Identifiability, the base-parameter table and the physical-parameter table."""
    lines = []
    report = result.identifiability
    if report is not None:
        lines += [
            "## Identifiability",
            "",
            f"The stacked regressor ({3 * result.samples.t.shape[0]} x {len(report.names)}) has "
            f"rank {report.rank} of {len(report.names)}; singular values of its "
            "column-normalized form: "
            + ", ".join(f"{s:.3g}" for s in report.singular_values)
            + ".",
            "",
        ]
        for k in range(report.null_space.shape[1]):
            v = report.null_space[:, k]
            terms = [
                f"{v[i]:+.3g} {report.names[i]}" for i in np.argsort(-np.abs(v)) if abs(v[i]) > 1e-6
            ]
            lines.append(f"- unidentifiable direction {k + 1}: {' '.join(terms)}")
        lines.append("")
    lines += ["## Base parameters", "", markdown_table(result, truth), ""]
    lines += ["## Free physical parameters", "", physical_table(result, truth), ""]
    lines += [
        "## Runs",
        "",
        "| estimator | iterations | final loss | seconds |",
        "|---|---|---|---|",
    ]
    for method, e in result.estimates.items():
        lines.append(f"| {method} | {e.iterations} | {e.loss:.3g} | {e.seconds:.1f} |")
    return "\n".join(lines) + "\n"


def estimates_json(result: Identification) -> dict:
    """The numbers of an identification, JSON-serializable."""
    report = result.identifiability
    out = {
        "base_names": list(result.base_names()),
        "estimates": {
            m: {
                "names": list(e.names),
                "values": e.values.tolist(),
                "standard_errors": e.standard_errors.tolist(),
                "base": e.base.tolist(),
                "base_standard_errors": e.base_standard_errors.tolist(),
                "loss": e.loss,
                "iterations": e.iterations,
                "seconds": e.seconds,
            }
            for m, e in result.estimates.items()
        },
    }
    if report is not None:
        out["identifiability"] = {
            "names": list(report.names),
            "rank": report.rank,
            "singular_values": report.singular_values.tolist(),
            "expressions": list(report.expressions),
            "null_space": report.null_space.tolist(),
        }
    return out


def save_fit_figures(folder: Path, result: Identification) -> list[Path]:
    """PNGs of the torque fit (least squares, equation error) and of the joint-angle
    fit (output error)."""
    from matplotlib.figure import Figure

    t = np.asarray(result.samples.t)
    measured_tau = np.asarray(result.samples.tau)
    paths = []
    torque_methods = [m for m in result.estimates if m != "output_error"]
    if torque_methods:
        fig = Figure(figsize=(11, 7))
        axes = fig.subplots(3, 2, sharex=True)
        for method in torque_methods:
            predicted = predicted_torques(result, method)
            for i in range(3):
                axes[i, 0].plot(t, predicted[:, i], lw=1, label=method)
                axes[i, 1].plot(t, predicted[:, i] - measured_tau[:, i], lw=1, label=method)
        for i in range(3):
            axes[i, 0].plot(t, measured_tau[:, i], "k:", lw=1, label="measured")
            axes[i, 0].set_ylabel(rf"$\tau_{i + 1}$ [N m]")
            axes[i, 1].set_ylabel(rf"residual $\tau_{i + 1}$ [N m]")
            for ax in axes[i]:
                ax.grid(alpha=0.3)
        axes[0, 1].legend(fontsize=8)
        paths.append(_save_fit(fig, axes, "Inverse-dynamics torque fit", folder / "fit_torque.png"))
    if result.fit.get("output_error") is not None:
        simulated = result.fit["output_error"]
        n = simulated.shape[0]
        theta = np.asarray(result.samples.theta)[:n]
        fig = Figure(figsize=(11, 7))
        axes = fig.subplots(3, 2, sharex=True)
        for i in range(3):
            axes[i, 0].plot(t[:n], theta[:, i], "k:", lw=1, label="measured")
            axes[i, 0].plot(t[:n], simulated[:, i], lw=1, label="output error (segments)")
            axes[i, 1].plot(t[:n], simulated[:, i] - theta[:, i], lw=1)
            axes[i, 0].set_ylabel(rf"$\theta_{i + 1}$ [rad]")
            axes[i, 1].set_ylabel(rf"residual $\theta_{i + 1}$ [rad]")
            for ax in axes[i]:
                ax.grid(alpha=0.3)
        title, path = "Output-error fit (multiple shooting)", folder / "fit_output_error.png"
        paths.append(_save_fit(fig, axes, title, path))
    return paths


def _save_fit(fig, axes, title: str, path: Path) -> Path:
    """Finishes a fit figure of (3, 2) axes (legend top left, time axes, title) and
    writes it to `path`."""
    axes[0, 0].legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path


def write_report(
    folder: str | Path, result: Identification, truth: RobotParams | None = None, header=""
) -> list[Path]:
    """Writes `identification.md`, `estimates.json` and the fit PNGs into `folder`."""
    folder = Path(folder)
    markdown = folder / "identification.md"
    markdown.write_text((header + "\n" if header else "") + summary_markdown(result, truth))
    numbers = folder / "estimates.json"
    numbers.write_text(json.dumps(estimates_json(result), indent=1))
    return [markdown, numbers, *save_fit_figures(folder, result)]
