"""CLI layer: `rrr3jax robots [NAME] [--out FILE]`: list the packaged robots, or write one out.

Without NAME, one line per packaged robot: its name, a tab, and the first comment
line of its TOML. With NAME, its TOML as shipped (comments included), on stdout or
into `--out FILE`, to edit and pass as CONFIG to any command.
"""

from __future__ import annotations

from pathlib import Path


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax robots` to its `argparse.ArgumentParser`."""
    parser.add_argument(
        "name",
        nargs="?",
        metavar="NAME",
        help="a packaged robot to print as TOML (default: list the packaged robots)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        metavar="FILE.toml",
        help="write the robot's TOML to this file, to edit and pass as CONFIG",
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing file")


def run(args) -> int:
    """Runs `rrr3jax robots` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax import robots
    from rrr3jax.io.files import atomic_write, check_output_path

    if args.name is None:
        if args.out is not None:
            raise ValueError(
                "--out needs a robot NAME, e.g. `rrr3jax robots canonical-1 --out my.toml`"
            )
        for name in robots.names():
            first_line = robots.text(name).splitlines()[0].lstrip("# ")
            print(f"{name}\t{first_line.removeprefix(name + ': ')}")
        return 0
    text = robots.text(args.name)
    if args.out is None:
        print(text, end="")
        return 0
    check_output_path(args.out, args.force)
    atomic_write(args.out, lambda tmp: Path(tmp).write_text(text), overwrite=args.force)
    print(f"wrote {args.out} (packaged robot {args.name}); pass it as CONFIG to any command")
    return 0
