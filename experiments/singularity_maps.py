"""Type I / type II singularity and dexterity maps over the workspace of canonical-1.

    python experiments/singularity_maps.py --out results/singularity_maps

For a few platform orientations phi, `rrr3jax.kinematics.workspace.workspace_map` samples
the constant-orientation workspace on a grid of centroid positions and
evaluates the type I margin (the smallest `|sin(psi_i - theta_i)|`: 0 where a
chain is stretched or folded), the type II margin (Hadamard ratio of the
normalized `Jx`: 0 where the platform is parallel-singular) and the dexterity
(inverse condition number of `Jq^-1 Jx`; on the same grid, masked before the
SVD) in canonical-1's working modes. White: out of reach; red +: the home pose.

Writes `singularity_maps.png` (measures x orientations) and `summary.md`.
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
from rrr3jax.kinematics import dexterity, inverse_kinematics, singularity_measures  # noqa: E402
from rrr3jax.kinematics.workspace import workspace_map  # noqa: E402

MEASURES = (
    ("type_i_margin", "type I margin"),
    ("type_ii_margin", "type II margin"),
    ("dexterity", "dexterity"),
)
NEAR = 0.1  # a margin below this counts as near a singularity


@jax.jit
def _dexterity_at(geometry, poses):
    def one(pose):
        ik = inverse_kinematics(geometry, pose)
        reachable = jnp.all(ik.status == 0)
        # A finite stand-in where out of reach, masked after: an SVD of NaN makes
        # LAPACK print a warning per point (`workspace_map(..., "dexterity")` does).
        theta = jnp.where(reachable, ik.theta, jnp.zeros(3))
        return jnp.where(reachable, dexterity(geometry, pose, theta), jnp.nan)

    return jax.vmap(one)(poses)


def dexterity_map(geometry, phi: float, xs, ys) -> np.ndarray:
    """Dexterity (ny, nx) on the grid of `workspace_map`; NaN out of reach."""
    gx, gy = np.meshgrid(xs, ys)
    poses = jnp.stack([gx.ravel(), gy.ravel(), jnp.full(gx.size, phi)], -1)
    return np.asarray(_dexterity_at(geometry, poses)).reshape(gx.shape)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--points", type=int, default=201, help="positions per axis")
    parser.add_argument(
        "--phi", type=float, nargs="+", default=(-0.3, 0.0, 0.3), help="orientations [rad]"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    begin = time.perf_counter()
    config = robots.load("canonical-1", dtype=jnp.float64)
    geometry, home = config.params.geometry, np.asarray(config.initial_pose)
    maps = {}
    for phi in args.phi:
        for measure, _ in MEASURES[:2]:
            xs, ys, values = workspace_map(geometry, phi, measure, args.points)
            maps[phi, measure] = values
        maps[phi, "dexterity"] = dexterity_map(geometry, phi, xs, ys)
    elapsed = time.perf_counter() - begin
    cell = (xs[1] - xs[0]) * (ys[1] - ys[0])

    fig, axes = plt.subplots(
        len(MEASURES), len(args.phi), figsize=(4.4 * len(args.phi), 11), squeeze=False
    )
    base = np.asarray(geometry.base)
    cmap = plt.get_cmap("viridis").with_extremes(bad="white")
    reached = np.any([np.isfinite(maps[phi, "type_ii_margin"]) for phi in args.phi], axis=0)
    gx, gy = np.meshgrid(xs, ys)
    if reached.any():  # zoom on the workspace, 0.1 m around it
        box = (gx[reached].min() - 0.1, gx[reached].max() + 0.1)
        boy = (gy[reached].min() - 0.1, gy[reached].max() + 0.1)
    else:
        box, boy = (xs[0], xs[-1]), (ys[0], ys[-1])
    for column, phi in enumerate(args.phi):
        for row, (measure, label) in enumerate(MEASURES):
            ax = axes[row, column]
            values = maps[phi, measure]
            mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(values), cmap=cmap, vmin=0, vmax=1)
            fig.colorbar(mesh, ax=ax, label=label)
            if np.isfinite(values).any():
                ax.contour(
                    xs, ys, np.nan_to_num(values, nan=1.0), [NEAR], colors="r", linewidths=0.8
                )
            ax.fill(*np.vstack([base, base[:1]]).T, fill=False, color="k", lw=0.8)
            if np.isclose(phi, home[2]):
                ax.plot(home[0], home[1], "r+", ms=10)
            ax.set_xlim(*box)
            ax.set_ylim(*boy)
            ax.set_aspect("equal")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_title(f"{label}, phi = {phi:g} rad (red: {NEAR})", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "singularity_maps.png", dpi=100)
    plt.close(fig)

    theta = inverse_kinematics(geometry, jnp.asarray(home)).theta
    at_home = singularity_measures(geometry, jnp.asarray(home), theta)
    lines = [
        "# Singularity and dexterity maps of canonical-1",
        "",
        f"Constant-orientation workspaces on a {args.points} x {args.points} grid of "
        f"centroid positions ({cell * 1e4:.2f} cm^2 a cell), working modes "
        f"{np.asarray(geometry.working_modes).astype(int).tolist()}; computed in {elapsed:.1f} s "
        "(compile included). A margin below "
        f"{NEAR} counts as near a singularity (red contours).",
        "",
        "![maps](singularity_maps.png)",
        "",
        "| phi [rad] | reachable area [m^2] | near type I (min) | near type II (min) |"
        " mean dexterity | dexterity > 0.2 |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for phi in args.phi:
        reachable = np.isfinite(maps[phi, "type_ii_margin"])
        count = reachable.sum()
        if count == 0:
            lines.append(f"| {phi:g} | 0 | - | - | - | - |")
            continue
        type_i, type_ii, dex = (maps[phi, m][reachable] for m, _ in MEASURES)
        lines.append(
            f"| {phi:g} | {count * cell:.3f} | {np.mean(type_i < NEAR):.1%} "
            f"({type_i.min():.3f}) | {np.mean(type_ii < NEAR):.1%} ({type_ii.min():.3f}) | "
            f"{np.mean(dex):.3f} | {np.mean(dex > 0.2):.1%} |"
        )
    lines += [
        "",
        "Shares are of the reachable area at that orientation. At the home pose "
        f"({', '.join(f'{v:g}' for v in home)}): type I margin {float(at_home.type_i_margin):.3f}, "
        f"type II margin {float(at_home.type_ii_margin):.3f}, dexterity "
        f"{float(at_home.dexterity):.3f}, det Jx = {float(at_home.det_jx):.3f}.",
        "",
        "The type I margin is zero on the boundary of the workspace, where a chain is "
        "stretched (|C - A| = l1 + l2) or folded (|C - A| = |l1 - l2|), and rises steeply "
        "inside: a margin of 0.1 lies within 2 l (1 - cos 0.05) = 1 mm of the boundary for "
        "l1 = l2 = 0.4 m, thinner than a grid cell, so few cells count as near type I and "
        "the smallest sampled margin (in brackets) is that of the outermost cells. Type II "
        "singularities (the lines of the three distal links through one point) can cross "
        "the interior: the near-type-II share is where they do.",
        "",
    ]
    (args.out / "summary.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
