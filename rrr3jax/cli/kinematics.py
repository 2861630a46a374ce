"""CLI layer: `rrr3jax kinematics CONFIG`: pose, joint angles, passive angles, Jacobians,
margins."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rrr3jax.cli.common import add_config_argument, load, number

MEASURES = ("type_ii_margin", "type_i_margin", "dexterity")
"""The measures of `rrr3jax.kinematics.workspace.workspace_map` that `--map` can draw."""


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax kinematics` to its `argparse.ArgumentParser`."""
    add_config_argument(parser)
    parser.add_argument("--draw", type=Path, metavar="PNG", help="write a drawing of the robot")
    parser.add_argument("--map", type=Path, metavar="PNG", help="write a workspace map")
    parser.add_argument(
        "--measure",
        choices=MEASURES,
        default="type_ii_margin",
        help="quantity of --map (default type_ii_margin)",
    )
    parser.add_argument(
        "--grid",
        type=number(2, integer=True),
        default=121,
        help="points per axis of --map (default 121)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing PNGs")


def _fmt(values) -> str:
    return np.array2string(np.asarray(values), precision=6, suppress_small=True, separator=", ")


def run(args) -> int:
    """Runs `rrr3jax kinematics` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.io.files import Outputs, refuse_same_paths
    from rrr3jax.kinematics.workspace import workspace_map
    from rrr3jax.viz import plotting

    refuse_same_paths(draw=args.draw, map=args.map)
    for option, path in (("--draw", args.draw), ("--map", args.map)):
        if path is not None:
            plotting.check_figure_path(path, option)
    with Outputs(args.force) as outputs:
        drawing = None if args.draw is None else outputs.file(args.draw)
        workspace = None if args.map is None else outputs.file(args.map)
        config = load(args)
        lines, joints = _describe(config)
        if drawing is not None:
            pose = np.asarray(config.initial_pose)
            plotting.save_robot_drawing(drawing, joints, pose, title=Path(config.source).name)
        if workspace is not None:
            geometry, phi = config.params.geometry, float(config.initial_pose[2])
            xs, ys, values = workspace_map(geometry, phi, args.measure, args.grid)
            plotting.save_workspace_map(
                workspace,
                xs,
                ys,
                values,
                geometry.base,
                args.measure,
                title=f"{args.measure} at phi = {phi:.3g} rad",
            )
    print("\n".join(lines))
    for path in (args.draw, args.map):
        if path is not None:
            print(f"wrote {path}")
    return 0


def _describe(config) -> tuple[list[str], object]:
    """The lines `rrr3jax kinematics` prints of a config's robot at its initial pose, and
    its joint positions (`rrr3jax.kinematics.joint_positions`)."""
    from rrr3jax import kinematics as k

    geometry = config.params.geometry
    pose = np.asarray(config.initial_pose)
    ik = k.inverse_kinematics(geometry, pose)
    theta = ik.theta
    passive = k.passive_angles(geometry, pose, theta)
    joints = k.joint_positions(geometry, pose, theta)
    measures = k.singularity_measures(geometry, pose, theta)
    lines = [
        f"config: {config.source}",
        f"pose (x, y, phi) [m, m, rad]: {_fmt(pose)}",
        f"working modes: {_fmt(geometry.working_modes)}",
        f"actuated angles theta [rad]: {_fmt(theta)}",
        f"distal link angles psi [rad]: {_fmt(ik.distal_angle)}",
        f"passive angles at B (psi - theta) [rad]: {_fmt(passive.elbow)}",
        f"passive angles at C (phi - psi) [rad]: {_fmt(passive.platform)}",
        f"B [m]: {_fmt(joints.elbow)}",
        f"C [m]: {_fmt(joints.platform)}",
        "Jx (planar, columns x, y, phi):",
        _fmt(k.jacobian_x(geometry, pose, theta)),
        "Jx (paper, columns theta_x, theta_y, theta_z, x, y, z):",
        _fmt(k.jacobian_x_paper(geometry, pose, theta)),
        f"Jq (diagonal) [m]: {_fmt(k.jacobian_q_diagonal(geometry, pose, theta))}",
    ]
    lines += [f"{name}: {float(value):.6g}" for name, value in measures._asdict().items()]
    return lines, joints
