"""CLI layer: `rrr3jax export-mjcf CONFIG --out robot.xml`: a MuJoCo model of the configured
robot."""

from __future__ import annotations

from pathlib import Path

from rrr3jax.cli.common import add_config_argument, load, number


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax export-mjcf` to its `argparse.ArgumentParser`."""
    add_config_argument(parser)
    parser.add_argument(
        "--out", type=Path, required=True, metavar="robot.xml", help="the MJCF file to write"
    )
    parser.add_argument(
        "--timestep",
        type=number(0, strict=True),
        help="MuJoCo timestep [s] (default: the dt of the config)",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")


def run(args) -> int:
    """Runs `rrr3jax export-mjcf` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.io.files import atomic_write, check_output_path
    from rrr3jax.io.mjcf import export_mjcf

    check_output_path(args.out, args.force)
    config = load(args)
    timestep = args.timestep if args.timestep is not None else config.simulation.dt
    xml = export_mjcf(
        config.params, config.initial_pose, timestep=timestep, pose_rate=config.initial_velocity
    )
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(xml), overwrite=args.force)
    print(f"wrote {args.out} (MuJoCo MJCF, timestep {timestep:g} s, keyframe 'initial')")
    return 0
