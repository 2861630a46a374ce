"""Viz layer: figures of studies: a sweep's heatmaps, a tuning's loss history and its
responses before and after.

Every function draws on its own `matplotlib.figure.Figure` (no pyplot, no backend
chosen) and writes a PNG.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure

from rrr3jax.dynamics.base import STATUS_NAMES
from rrr3jax.simulation.metrics import METRIC_UNITS

HEATMAP_METRICS = ("settling_time", "overshoot", "iae", "status")
"""The metrics drawn as `DIR/heatmap_<metric>.png` for a two-dimensional grid."""


def _log_spaced(values: np.ndarray) -> bool:
    return (
        len(values) > 2
        and np.all(values > 0)
        and np.allclose(np.diff(np.log(values)), np.log(values[1] / values[0]))
    )


def _edges(values: np.ndarray, log: bool) -> np.ndarray:
    v = np.log(values) if log else values.astype(float)
    if len(v) == 1:
        edges = np.array([v[0] - 0.5, v[0] + 0.5])
    else:
        middle = 0.5 * (v[1:] + v[:-1])
        edges = np.concatenate([[2 * v[0] - middle[0]], middle, [2 * v[-1] - middle[-1]]])
    return np.exp(edges) if log else edges


def save_heatmaps(folder: Path, result, metrics=HEATMAP_METRICS) -> list[Path]:
    """Writes `heatmap_<metric>.png` into `folder` for each of `metrics` over a
    two-dimensional grid of scalars; returns their paths (none for other batches).

    Args:
      folder: an existing folder.
      result: the `SweepResult` of a grid of two named scalars (log-spaced axes are
        drawn on log scales).
      metrics: names of `rrr3jax.simulation.metrics.METRIC_NAMES` to draw ("status" as categories).
    """
    batch = result.batch
    if batch.kind != "grid" or len(batch.names) != 2 or any(v.ndim != 1 for v in batch.values):
        return []
    (xname, yname), (xs, ys) = result.leaves, batch.values
    xlog, ylog = _log_spaced(xs), _log_spaced(ys)
    paths = []
    for metric in metrics:
        values = result.on_grid(metric).astype(float).T  # rows: y (the second name)
        fig = Figure(figsize=(6, 4.8), layout="constrained")
        ax = fig.subplots()
        if metric == "status":
            codes = sorted(STATUS_NAMES)
            cmap = ListedColormap(colormaps["tab10"].colors[: len(codes)])
            norm = BoundaryNorm(np.arange(len(codes) + 1) - 0.5, len(codes))
            mesh = ax.pcolormesh(_edges(xs, xlog), _edges(ys, ylog), values, cmap=cmap, norm=norm)
            bar = fig.colorbar(mesh, ax=ax, ticks=codes)
            bar.ax.set_yticklabels([STATUS_NAMES[c] for c in codes])
        else:
            shown = np.ma.masked_invalid(values)
            cmap = colormaps["viridis"].with_extremes(bad="0.8")
            mesh = ax.pcolormesh(_edges(xs, xlog), _edges(ys, ylog), shown, cmap=cmap)
            fig.colorbar(mesh, ax=ax, label=f"{metric} [{METRIC_UNITS[metric]}]")
            if np.any(~np.isfinite(values)):
                ax.set_title(f"{metric} (grey: not reached or undefined)", fontsize=9)
        ax.set_xscale("log" if xlog else "linear")
        ax.set_yscale("log" if ylog else "linear")
        ax.set_xlabel(xname)
        ax.set_ylabel(yname)
        path = folder / f"heatmap_{metric}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def save_loss_history(path, history: list[dict], title: str = "") -> None:
    """Writes a PNG of the loss and the gradient norm (log scales) against the iteration.

    Args:
      path: the PNG file to write.
      history: `TuneResult.history`: dicts with `iteration`, `loss`, `grad_norm`.
      title: the figure's title.
    """
    it = [r["iteration"] for r in history]
    fig = Figure(figsize=(9, 3.5))
    axes = fig.subplots(1, 2)
    axes[0].semilogy(it, [r["loss"] for r in history], "o-", ms=3)
    axes[0].set_ylabel("loss")
    axes[1].semilogy(it, [max(r["grad_norm"], 1e-300) for r in history], "o-", ms=3, color="C1")
    axes[1].set_ylabel("gradient norm")
    for ax in axes:
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def save_before_after(path, t, target, responses: dict, title: str = "") -> None:
    """Writes a PNG of the joint error `target - theta` and the torques of each response.

    Args:
      path: the PNG file to write.
      t: (N,) sample times [s].
      target: (N, 3) reference joint angles [rad].
      responses: name -> (theta (N, 3) [rad], tau (N, 3) [N m]), drawn in line styles
        dashed, solid, dotted, dash-dotted in order.
      title: the figure's title.
    """
    colors = ("C0", "C1", "C2")
    styles = ("--", "-", ":", "-.")
    fig = Figure(figsize=(7.5, 6))
    axes = fig.subplots(2, 1, sharex=True)
    for k, (name, (theta, tau)) in enumerate(responses.items()):
        style = styles[k % len(styles)]
        error = np.asarray(target) - np.asarray(theta)
        for j in range(3):
            label = f"{name}, joint {j + 1}"
            axes[0].plot(t, error[:, j], style, color=colors[j], label=label)
            axes[1].plot(t, np.asarray(tau)[:, j], style, color=colors[j], label=label)
    axes[0].set_ylabel("error of q [rad]")
    axes[1].set_ylabel(r"$\tau_q$ [N m]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
