"""Viz layer: Matplotlib figures: the robot drawn to scale, workspace maps, response plots.

Figures are `matplotlib.figure.Figure` objects written straight to PNG, never
through `pyplot`: drawing here neither chooses a backend nor opens a window, and
leaves the figures of a notebook or script that imports it alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

CHAIN_COLORS = ("tab:blue", "tab:orange", "tab:green")
"""Colour of chain i = 1, 2, 3 (its proximal and distal links) in every figure."""


def check_figure_path(path: str | Path, option: str = "the figure") -> None:
    """Raises `ValueError` unless `path` ends in a format matplotlib writes (`.png`,
    `.pdf`, `.svg`, ...): without one, matplotlib would add `.png` to the name.

    Args:
      path: the figure file to write.
      option: how the message names the path, e.g. `--draw`.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    formats = FigureCanvasBase.get_supported_filetypes()
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in formats:
        raise ValueError(
            f"{option} {path}: give a file name ending in a figure format "
            f"({', '.join('.' + f for f in ('png', 'pdf', 'svg'))}, ...)"
        )


def draw_robot(ax, joints, pose=None, labels: bool = True, alpha: float = 1.0) -> None:
    """Draws base, links and platform of one configuration on `ax`.

    Args:
      ax: a matplotlib `Axes`.
      joints: `JointPositions` (base `A`, elbows `B`, platform joints `C`), each (3, 2) [m].
      pose: (3,) platform pose `(x, y, phi)` [m, m, rad] whose centre is marked, or None.
      labels: write `A_i`, `B_i`, `C_i` beside the joints.
      alpha: opacity of everything drawn, in [0, 1].
    """
    a, b, c = (np.asarray(x) for x in joints)
    ax.fill(*np.vstack([a, a[:1]]).T, color="0.9", zorder=0, alpha=alpha)
    ax.fill(*np.vstack([c, c[:1]]).T, color="tab:red", alpha=0.25 * alpha, zorder=1)
    ax.plot(*np.vstack([c, c[:1]]).T, color="tab:red", lw=2, alpha=alpha)
    for i in range(3):
        color = CHAIN_COLORS[i]
        ax.plot([a[i, 0], b[i, 0]], [a[i, 1], b[i, 1]], color=color, lw=4, alpha=alpha)
        ax.plot([b[i, 0], c[i, 0]], [b[i, 1], c[i, 1]], color=color, lw=2.5, alpha=alpha)
        ax.plot(*a[i], "ks", ms=8, alpha=alpha)
        ax.plot(*b[i], "o", color="k", mfc="w", ms=6, alpha=alpha)
        ax.plot(*c[i], "o", color="k", mfc="w", ms=6, alpha=alpha)
        if labels:
            ax.annotate(f"A{i + 1}", a[i], xytext=(-14, -12), textcoords="offset points")
            ax.annotate(f"B{i + 1}", b[i], xytext=(5, 5), textcoords="offset points")
            ax.annotate(f"C{i + 1}", c[i], xytext=(5, -12), textcoords="offset points")
    if pose is not None:
        ax.plot(pose[0], pose[1], "+", color="tab:red", ms=10)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def save_robot_drawing(path, joints, pose, title: str = "") -> None:
    """Writes a PNG of the robot at one configuration.

    Args:
      path: the PNG file to write.
      joints: `JointPositions`, each (3, 2) [m] (see `draw_robot`).
      pose: (3,) platform pose `(x, y, phi)` [m, m, rad].
      title: the figure's title.
    """
    fig = Figure(figsize=(6, 6))
    ax = fig.subplots()
    draw_robot(ax, joints, pose)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def save_workspace_map(path, xs, ys, values, base, label: str, title: str = "") -> None:
    """Writes a PNG heat map of a measure over the workspace at one orientation.

    Args:
      path: the PNG file to write.
      xs: (nx,) platform centre x of the grid [m]. ys: (ny,) its y [m].
      values: (ny, nx) the measure at each pose; NaN where the pose is out of reach.
      base: (3, 2) base joints `A_i` [m], drawn as the base triangle.
      label: the colour bar's label (the measure and its unit).
      title: the figure's title.
    """
    fig = Figure(figsize=(6.5, 5.5))
    ax = fig.subplots()
    mesh = ax.pcolormesh(xs, ys, values, shading="auto", cmap="viridis", vmin=0.0)
    fig.colorbar(mesh, ax=ax, label=label)
    base = np.asarray(base)
    ax.fill(*np.vstack([base, base[:1]]).T, fill=False, color="k", lw=1)
    ax.plot(base[:, 0], base[:, 1], "ks")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _series(ax, t, values, ylabel, names):
    values = np.asarray(values)
    for i in range(values.shape[1]):
        ax.plot(t, values[:, i], color=CHAIN_COLORS[i], label=names[i])
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()


def save_response_figures(out_dir, t, theta, error, tau, tau_x, prefix: str = "") -> list[Path]:
    """Writes the analogs of the paper's Figs. 4-7 as `q.png`, `error.png`, `tau_q.png`
    and `tau_x.png` (each name after `prefix`) into `out_dir`; returns their paths.

    Args:
      out_dir: an existing folder.
      t: (N,) sample times [s].
      theta: (N, 3) actuated joint angles [rad]. error: (N, 3) reference minus `theta` [rad].
      tau: (N, 3) joint torques [N m].
      tau_x: (N, 3) platform wrench `(f_x, f_y, m_z)` [N, N, N m].
      prefix: put before each file name.
    """
    out_dir = Path(out_dir)
    joint_names = [r"$\theta_1$", r"$\theta_2$", r"$\theta_3$"]
    figures = [
        ("q", theta, "q [rad]", joint_names),
        ("error", error, "error of q [rad]", [f"$e_{i}$" for i in (1, 2, 3)]),
        ("tau_q", tau, r"$\tau_q$ [N m]", [rf"$\tau_{i}$" for i in (1, 2, 3)]),
        ("tau_x", tau_x, r"$\tau_x$", [r"$f_x$ [N]", r"$f_y$ [N]", r"$m_z$ [N m]"]),
    ]
    paths = []
    for name, values, ylabel, names in figures:
        fig = Figure(figsize=(6.4, 3.8))
        ax = fig.subplots()
        _series(ax, t, values, ylabel, names)
        fig.tight_layout()
        path = out_dir / f"{prefix}{name}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def save_loss_histories(path, histories: dict, x: str, xlabel: str, ylabel: str = "loss") -> None:
    """Writes a PNG of the loss (log scale) of several optimizer runs.

    Args:
      path: the PNG file to write.
      histories: a label -> `TuneResult.history` (a list of dicts with `loss` and `x`).
      x: the key plotted along the x axis: "iteration" or "evaluations".
      xlabel, ylabel: the axis labels.
    """
    fig = Figure(figsize=(6.5, 4))
    ax = fig.subplots()
    for label, history in histories.items():
        ax.semilogy([r[x] for r in history], [r["loss"] for r in history], "o-", ms=3, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
