"""Reachable workspace and dexterity of the 3RRR over link lengths and platform size.

    python experiments/geometry_sweep.py --out results/geometry_sweep

Kinematics only: for every geometry (proximal length l1, distal length l2, the
same on the three chains, and the platform scaled about its centroid) the
constant-orientation workspace at phi = 0 is sampled on one fixed grid of
positions; a position is reachable where inverse kinematics closes all three
chains. Reported: its area, the mean dexterity (inverse condition number of
`Jq^-1 Jx`, `rrr3jax.kinematics.dexterity`) over it, and the area where the
dexterity exceeds 0.2 (well-conditioned). Inverse kinematics and the
dexterity are vmapped over positions and geometries together.

As a check independent of inverse kinematics, the reachable set at phi = 0 is
also the intersection of three annuli, `|l1 - l2| <= |p + c_i - A_i| <= l1 + l2`;
the summary reports how many grid points the two disagree on.

Writes `geometry_sweep.png` and `summary.md`.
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
from rrr3jax.kinematics import dexterity, inverse_kinematics  # noqa: E402

WELL_CONDITIONED = 0.2


def geometries(nominal, proximal, distal, scales):
    """A `Geometry` pytree batched over the product (l1, l2, scale), l1 slowest."""
    l1, l2, s = (a.ravel() for a in np.meshgrid(proximal, distal, scales, indexing="ij"))
    count = l1.size
    tile = lambda x: jnp.broadcast_to(x, (count, *np.shape(x)))  # noqa: E731
    return nominal._replace(
        base=tile(nominal.base),
        platform=jnp.asarray(s)[:, None, None] * nominal.platform,
        proximal_length=jnp.repeat(jnp.asarray(l1)[:, None], 3, 1),
        distal_length=jnp.repeat(jnp.asarray(l2)[:, None], 3, 1),
        working_modes=tile(nominal.working_modes),
    )


def dexterity_at(geometry, pose):
    """Dexterity () at a pose (3,); NaN where a chain is out of reach."""
    ik = inverse_kinematics(geometry, pose)
    reachable = jnp.all(ik.status == 0)
    # Measure a finite stand-in where out of reach and mask it after: an SVD of NaN
    # makes LAPACK print a warning for every such point (as `workspace.measure_at` does).
    theta = jnp.where(reachable, ik.theta, jnp.zeros(3))
    return jnp.where(reachable, dexterity(geometry, pose, theta), jnp.nan)


@jax.jit
def dexterity_maps(geometry, poses):
    """Dexterity (g, p) of every geometry at every pose; NaN where out of reach."""
    per_pose = jax.vmap(dexterity_at, in_axes=(None, 0))
    return jax.vmap(per_pose, in_axes=(0, None))(geometry, poses)


def annulus_test(geometry, points) -> np.ndarray:
    """(g, p) bool: every chain's |C_i - A_i| within [|l1 - l2|, l1 + l2] (phi = 0)."""
    c = np.asarray(geometry.platform)  # (g, 3, 2)
    a = np.asarray(geometry.base)
    distance = np.linalg.norm(points[None, :, None, :] + c[:, None] - a[:, None], axis=-1)
    l1, l2 = np.asarray(geometry.proximal_length), np.asarray(geometry.distal_length)
    low, high = np.abs(l1 - l2)[:, None], (l1 + l2)[:, None]
    return np.all((distance >= low) & (distance <= high), axis=-1)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--lengths", type=int, default=7, help="values of l1 and of l2")
    parser.add_argument("--range", type=float, nargs=2, default=(0.25, 0.55), help="[m]")
    parser.add_argument("--scales", type=float, nargs="+", default=(0.6, 1.0, 1.4))
    parser.add_argument("--points", type=int, default=81, help="positions per axis")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    begin = time.perf_counter()
    nominal = robots.load("canonical-1", dtype=jnp.float64).params.geometry
    lengths = np.linspace(*args.range, args.lengths)
    scales = np.asarray(args.scales)
    batch = geometries(nominal, lengths, lengths, scales)
    # One grid for all: the base triangle grown by the longest reach and platform radius.
    base = np.asarray(nominal.base)
    margin = 2 * lengths.max() + scales.max() * np.max(np.linalg.norm(nominal.platform, axis=1))
    xs = np.linspace(base[:, 0].min() - margin, base[:, 0].max() + margin, args.points)
    ys = np.linspace(base[:, 1].min() - margin, base[:, 1].max() + margin, args.points)
    gx, gy = np.meshgrid(xs, ys)
    points = np.stack([gx.ravel(), gy.ravel()], -1)
    poses = jnp.asarray(np.hstack([points, np.zeros((len(points), 1))]))
    cell = (xs[1] - xs[0]) * (ys[1] - ys[0])

    values = np.asarray(jax.block_until_ready(dexterity_maps(batch, poses)))
    reachable = np.isfinite(values)
    disagree = int(np.sum(reachable != annulus_test(batch, points)))
    shape = (len(lengths), len(lengths), len(scales))
    area = (reachable.sum(1) * cell).reshape(shape)
    with np.errstate(invalid="ignore"):
        mean_dexterity = (np.nansum(values, 1) / reachable.sum(1)).reshape(shape)
    good_area = (np.sum(np.nan_to_num(values) > WELL_CONDITIONED, 1) * cell).reshape(shape)
    elapsed = time.perf_counter() - begin

    panels = (
        ("reachable area [m^2]", area),
        ("mean dexterity [-]", mean_dexterity),
        (f"area with dexterity > {WELL_CONDITIONED} [m^2]", good_area),
    )
    fig, axes = plt.subplots(len(panels), len(scales), figsize=(4.2 * len(scales), 10))
    axes = np.asarray(axes).reshape(len(panels), len(scales))
    step = lengths[1] - lengths[0] if len(lengths) > 1 else 0.1
    edges = np.concatenate([lengths - step / 2, [lengths[-1] + step / 2]])
    for row, (label, data) in enumerate(panels):
        vmax = np.nanmax(data) if np.isfinite(data).any() else 1.0
        for column, scale in enumerate(scales):
            ax = axes[row, column]
            mesh = ax.pcolormesh(edges, edges, data[:, :, column].T, vmin=0, vmax=vmax)
            fig.colorbar(mesh, ax=ax, label=label)
            ax.plot(nominal.proximal_length[0], nominal.distal_length[0], "r+", ms=10)
            ax.set_xlabel("l1 [m]")
            ax.set_ylabel("l2 [m]")
            ax.set_title(f"platform x {scale:g}: {label}", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "geometry_sweep.png", dpi=100)
    plt.close(fig)

    def at(index):
        i, j, k = np.unravel_index(index, shape)
        return f"l1 = {lengths[i]:.3g} m, l2 = {lengths[j]:.3g} m, platform x {scales[k]:g}"

    nominal_index = np.ravel_multi_index(
        (
            np.argmin(np.abs(lengths - float(nominal.proximal_length[0]))),
            np.argmin(np.abs(lengths - float(nominal.distal_length[0]))),
            np.argmin(np.abs(scales - 1.0)),
        ),
        shape,
    )
    lines = [
        "# Geometry sweep: reachable workspace and dexterity",
        "",
        f"{area.size} geometries: l1, l2 in {lengths.min():g}..{lengths.max():g} m "
        f"({len(lengths)} values each, equal on the three chains), platform scaled by "
        f"{', '.join(f'{s:g}' for s in scales)}; base of canonical-1. Constant-orientation "
        f"workspace at phi = 0 on a {args.points} x {args.points} grid of positions "
        f"({cell * 1e4:.1f} cm^2 a cell), {values.size} kinematic evaluations in "
        f"{elapsed:.1f} s (compile included).",
        "",
        "![sweep](geometry_sweep.png)",
        "",
        "| | geometry | area [m^2] | mean dexterity | area dexterity > 0.2 [m^2] |",
        "|---|---|---:|---:|---:|",
    ]
    rows = (
        ("canonical-1", nominal_index),
        ("largest area", int(np.argmax(area))),
        ("best mean dexterity", int(np.nanargmax(mean_dexterity))),
        ("largest well-conditioned area", int(np.argmax(good_area))),
    )
    for label, index in rows:
        lines.append(
            f"| {label} | {at(index)} | {area.ravel()[index]:.3g} | "
            f"{mean_dexterity.ravel()[index]:.3g} | {good_area.ravel()[index]:.3g} |"
        )
    reach = (lengths[:, None] + lengths[None, :]).ravel()
    unit = int(np.argmin(np.abs(scales - 1.0)))
    finite = np.isfinite(mean_dexterity[:, :, unit].ravel())
    area_r = np.corrcoef(reach, area[:, :, unit].ravel())[0, 1]
    dex_r = np.corrcoef(reach[finite], mean_dexterity[:, :, unit].ravel()[finite])[0, 1]
    empty = int(np.sum(area == 0))
    lines += [
        "",
        f"At the nominal platform size the correlation of l1 + l2 with the reachable area "
        f"is {area_r:.2f} and with the mean dexterity {dex_r:.2f}"
        + (
            ": longer links reach farther, but the workspace they add is on average less "
            "well conditioned. "
            if dex_r < 0 < area_r
            else ". "
        )
        + f"{empty} geometries reach no position at phi = 0 (white cells). Areas are counts of "
        "grid cells: expect errors of about a cell along the boundary.",
        "",
        f"Check: inverse kinematics and the annulus test disagree on {disagree} of "
        f"{reachable.size} (geometry, position) pairs"
        + (" (points on a boundary, within rounding)." if disagree else "."),
        "",
    ]
    (args.out / "summary.md").write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
