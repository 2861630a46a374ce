"""CLI layer: the `rrr3jax` command line: one module per command, each with
`add_arguments(parser)` and `run(args) -> int`.

Computes in float64 unless `--float32` is given (before or after the command).
Bad input (a config error, a value out of range, a file that exists, a missing or
read-only folder, a damaged file) and a failure of the files or the environment (an
OS error of reading or writing, out of memory) print one line on stderr and exit 2;
outputs are checked before the work starts, staged under temporary names and moved
into place together when the command has finished (`rrr3jax.io.files`), so a failed
or interrupted command leaves nothing behind. The long commands (sweep, tune,
identify, reproduce-paper) draw a progress bar on stderr where it is a terminal
(`rrr3jax.cli.progress`); results and summaries go to stdout. Figures are drawn
with matplotlib's Agg backend, chosen here once: the library never chooses one.

Compiled programs are kept in JAX's persistent compilation cache, in the folder
`$RRR3JAX_COMPILE_CACHE` (default `~/.cache/rrr3jax/jax`; `off` for none), so a
command run again skips XLA's compilation. On a CPU, JAX gets one host device per
core (unless `XLA_FLAGS` sets `--xla_force_host_platform_device_count` already), so
`sweep` splits its batch over every core.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from pathlib import Path

COMMANDS = {
    "kinematics": ("rrr3jax.cli.kinematics", "print the kinematics of a configured robot"),
    "simulate": ("rrr3jax.cli.simulate", "simulate a config and write the result"),
    "identify": ("rrr3jax.cli.identify", "estimate inertial parameters from a trajectory CSV"),
    "export-mjcf": ("rrr3jax.cli.export_mjcf", "write a MuJoCo model of a configured robot"),
    "reproduce-paper": ("rrr3jax.cli.reproduce", "reproduce the paper claim by claim"),
    "animate": ("rrr3jax.cli.animate", "animate a result (GIF, or MP4 with ffmpeg)"),
    "report": ("rrr3jax.cli.report", "standard figures and summary.md of a result"),
    "sweep": ("rrr3jax.cli.sweep", "sweep parameters and gains, write metrics and heatmaps"),
    "tune": ("rrr3jax.cli.tune", "tune gains by gradient descent through the simulation"),
    "robots": ("rrr3jax.cli.robots", "list the packaged robots, or write one out to edit"),
}
"""Command name -> (module, one line of help)."""

NO_FLOAT32 = ("robots",)
"""Commands that compute nothing, and so take no `--float32` of their own."""

DESCRIPTION = """\
Simulate the planar 3RRR parallel robot in JAX: its kinematics and singularity
margins, its closed-chain dynamics under a controller, sweeps of parameters and
gains, gain tuning by gradient through the simulation, identification of its
inertial parameters from a trajectory, and the paper's Section 5 claim by claim."""
"""The description of `rrr3jax --help`."""

FLOAT32_HELP = "compute in float32 (default: float64); before or after COMMAND"
"""Help of `--float32`, which is read before the command and after it."""


def _epilog() -> str:
    import textwrap

    from rrr3jax import robots

    paragraphs = (
        "Run `rrr3jax COMMAND --help` for the options of a command.",
        "CONFIG is a TOML file, or the name of a packaged robot (packaged: "
        f"{', '.join(robots.names())}): `rrr3jax robots` lists them, and `rrr3jax robots "
        "canonical-1 --out my.toml` writes one out to edit. Example: `rrr3jax simulate "
        "canonical-1 --out result.npz`.",
    )
    return "\n\n".join(textwrap.fill(p, 79, break_on_hyphens=False) for p in paragraphs)


def _parser() -> argparse.ArgumentParser:
    from rrr3jax import __version__
    from rrr3jax.cli.common import ArgumentParser

    parser = ArgumentParser(
        prog="rrr3jax",
        description=DESCRIPTION,
        epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"rrr3jax {__version__}")
    parser.add_argument("--float32", action="store_true", help=FLOAT32_HELP)
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="COMMAND",
        help="one of these (`rrr3jax COMMAND --help` for its options):",
    )
    for name, (module, help_text) in COMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        command.set_defaults(module=module)
        if name not in NO_FLOAT32:
            # SUPPRESS: absent here, the top-level value (False unless given there) stands
            command.add_argument(
                "--float32", action="store_true", default=argparse.SUPPRESS, help=FLOAT32_HELP
            )
        importlib.import_module(module).add_arguments(command)
    return parser


def compile_cache_folder(environ=os.environ) -> Path | None:
    """The persistent compilation cache's folder, or None where `RRR3JAX_COMPILE_CACHE`
    is `off` (or empty, `0`, `none`).

    Args:
      environ: the environment to read (default: the process's).
    """
    folder = environ.get("RRR3JAX_COMPILE_CACHE", str(Path.home() / ".cache/rrr3jax/jax"))
    return None if folder.strip().lower() in ("", "off", "0", "none") else Path(folder)


def xla_flags_with_host_devices(flags: str, cores: int) -> str:
    """`XLA_FLAGS` with one host device per core added, unless a count is given.

    Args:
      flags: the current `XLA_FLAGS` (may be empty).
      cores: CPU cores this process may use.
    """
    if "xla_force_host_platform_device_count" in flags or cores < 2:
        return flags
    return f"{flags} --xla_force_host_platform_device_count={cores}".strip()


def _usable_cores() -> int:
    """CPU cores this process may run on (`sched_getaffinity` exists on Linux only)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _quiet_stdout() -> None:
    """After a broken pipe (`rrr3jax ... | head`): send what is left of stdout to
    devnull, so that Python's flush at exit raises no second `BrokenPipeError`."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a file (captured)
        pass


def _message(error: BaseException) -> str:
    """One line saying what went wrong and where: an OS error as `PATH: reason`."""
    if isinstance(error, OSError) and error.strerror and error.filename is not None:
        paths = " -> ".join(str(p) for p in (error.filename, error.filename2) if p is not None)
        return f"{paths}: {error.strerror}"
    if isinstance(error, MemoryError):
        return f"out of memory ({error or 'an allocation failed'}); ask for a smaller problem"
    return " ".join(str(error).split())


def _terminate(signum, frame):
    """SIGTERM as an exception, so that staged outputs are removed on the way out."""
    raise SystemExit(128 + signum)


def main(argv=None) -> int:
    """Entry point of the `rrr3jax` console script and of `python -m rrr3jax`.

    Args:
      argv: the arguments after the program name (default: `sys.argv[1:]`).

    Returns:
      The exit status: 0 on success; 2 for bad input and for a failure of the files or
      the environment (an OS error, out of memory), with one line on stderr; 130 when
      interrupted, 143 when terminated (SIGTERM); 1 when stdout was closed early (a
      broken pipe) and for a bug, with its traceback.
    """
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help, --version (0) or a usage error (2, one line)
        return done.code if isinstance(done.code, int) else 1
    # Read when JAX starts its CPU backend, at the first computation (none ran yet).
    os.environ["XLA_FLAGS"] = xla_flags_with_host_devices(
        os.environ.get("XLA_FLAGS", ""), _usable_cores()
    )
    import jax
    import matplotlib

    # The commands write figures to files; no command has imported pyplot yet.
    matplotlib.use("Agg")
    jax.config.update("jax_enable_x64", not args.float32)
    if (cache := compile_cache_folder()) is not None:
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    from rrr3jax.robots.config import ConfigError

    signal.signal(signal.SIGTERM, _terminate)
    try:
        code = importlib.import_module(args.module).run(args)
        sys.stdout.flush()  # a closed pipe raises here, inside the try, not at exit
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return 1
    except (ConfigError, ValueError, OSError, MemoryError) as error:
        print(f"rrr3jax {args.command}: error: {_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"rrr3jax {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
