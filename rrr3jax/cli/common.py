"""CLI layer: argument helpers shared by the commands: CONFIG, the dtype, output folders."""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def add_config_argument(parser) -> None:
    """Adds the positional CONFIG argument: a TOML file, or the name of a packaged robot.

    Args:
      parser: the command's `argparse.ArgumentParser`.
    """
    parser.add_argument(
        "config",
        metavar="CONFIG",
        help="robot config: a TOML file, or a packaged robot's name such as canonical-1 "
        "(`rrr3jax robots` lists them and writes one out to edit)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        dest="config_overrides",
        metavar="KEY=VALUE",
        help="override a config key, e.g. --set controller.kind=pd_gravity or "
        "--set simulation.duration=0.5 (VALUE in TOML syntax, a bare word is a string; "
        "repeat for more)",
    )


def _override(data: dict, assignment: str) -> None:
    """Sets the dotted key of `KEY=VALUE` in the TOML document `data`, in place."""
    import tomllib

    from rrr3jax.robots.config import ConfigError

    key, sep, text = assignment.partition("=")
    names = key.strip().split(".")
    if not sep or not all(names) or not text.strip():
        raise ConfigError(
            f"--set {assignment!r}: give KEY=VALUE with a dotted key, e.g. "
            "--set controller.kind=pd_gravity"
        )
    try:
        value = tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        value = text.strip()  # a bare word: a string, as `controller.kind=pd`
    table = data
    for depth, name in enumerate(names[:-1]):
        table = table.setdefault(name, {})
        if not isinstance(table, dict):
            raise ConfigError(
                f"--set {assignment!r}: {'.'.join(names[: depth + 1])} is a value, not a "
                "section; name a key inside a section"
            )
    table[names[-1]] = value


def config_path(config: str | Path) -> Path:
    """The file CONFIG names: an existing file, else a packaged robot's file.

    Something that reads as a path (a `.toml` suffix or a folder in it) is returned as
    given, so that a missing file is reported as a file that cannot be read.

    Raises:
      ConfigError: a bare name that is neither a file nor a packaged robot (the message
        lists the packaged robots).
    """
    from rrr3jax.robots import find

    path = Path(config)
    if not path.exists() and (path.suffix == ".toml" or len(path.parts) > 1):
        return path
    return find(config)


def load(args):
    """The `Config` of `args.config` (a file or a packaged robot) with the `--set`
    overrides applied, in the dtype of `args.float32`."""
    from rrr3jax.robots.config import config_from_dict, load_config, read_document

    path = config_path(args.config)
    overrides = getattr(args, "config_overrides", [])
    if not overrides:
        return load_config(path, dtype=dtype_of(args))
    data = read_document(path)
    for assignment in overrides:
        _override(data, assignment)
    source = f"{path} (with --set {', '.join(overrides)})"
    return config_from_dict(data, source=source, base_dir=path.parent, dtype=dtype_of(args))


def dtype_of(args):
    """The JAX float dtype the command line asked for: float32 with `--float32`, else
    float64."""
    import jax.numpy as jnp

    return jnp.float32 if args.float32 else jnp.float64


def dtype_name(args) -> str:
    """ "float32" or "float64", as `dtype_of(args)` (for metadata and messages)."""
    return "float32" if args.float32 else "float64"


def number(low: float | None = None, *, strict: bool = False, integer: bool = False):
    """An argparse `type` for a finite number `>= low` (`> low` with `strict`; an integer
    with `integer`); argparse reports a value out of range in one line, exit 2.

    Example: `parser.add_argument("--segment", type=number(0, strict=True))`.
    """
    bound = "" if low is None else f" {'>' if strict else '>='} {low:g}"
    what = f"{'an integer' if integer else 'a finite number'}{bound}"

    def parse(text: str):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not math.isfinite(value) or (
            low is not None and (value <= low if strict else value < low)
        ):
            raise argparse.ArgumentTypeError(f"{text!r}: give {what}")
        return value

    parse.__name__ = what  # argparse names the type by it in some messages
    return parse


class ArgumentParser(argparse.ArgumentParser):
    """`argparse.ArgumentParser` whose usage errors are one line on stderr, exit 2:
    `rrr3jax COMMAND: error: what (see rrr3jax COMMAND --help)`."""

    def error(self, message: str):
        """Prints `message` as one line on stderr and exits 2."""
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")
