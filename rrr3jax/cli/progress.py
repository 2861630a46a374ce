"""CLI layer: progress of the long commands (sweep, tune, identify, reproduce-paper) on stderr.

One mechanism for all of them: a tqdm bar, drawn only where stderr is a terminal
(tqdm's `disable=None`) and never under `--quiet`, and notes, one line each on
stderr unless `--quiet`, for what a user should know even in a log file
("resuming: 3 of 8 chunks already done"). Results and the final summaries go to
stdout; the library itself prints nothing and reports progress through callbacks.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def add_quiet_argument(parser) -> None:
    """Adds `--quiet` to a long command's `argparse.ArgumentParser`."""
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar or notes on stderr (errors still are; the summary on stdout "
        "too); the bar is drawn only where stderr is a terminal",
    )


def progress_bar(total: int | None, desc: str, unit: str, quiet: bool = False, initial: int = 0):
    """A tqdm bar on stderr: shown where stderr is a terminal, unless `quiet`.

    Args:
      total: the number of steps (None: unknown, no percentage).
      desc: what is progressing, shown before the bar (e.g. "sweep").
      unit: the name of one step (e.g. "chunk").
      quiet: never draw it (`--quiet`).
      initial: steps already done (a resumed sweep).

    Returns:
      A `tqdm` object: `update(n)`, `set_postfix_str(text)`, `close()`, or a context
      manager; all do nothing where the bar is not shown.
    """
    return tqdm(
        total=total,
        initial=initial,
        desc=desc,
        unit=unit,
        file=sys.stderr,
        disable=True if quiet else None,
        dynamic_ncols=True,
    )


def write_above(bar, line: str) -> None:
    """Writes `line` above a shown `bar` (as a log of the steps done); nothing where the
    bar is not shown."""
    if not bar.disable:
        bar.write(line, file=sys.stderr)


def note(line: str, quiet: bool = False) -> None:
    """Writes one line on stderr unless `quiet`, whether stderr is a terminal or not."""
    if not quiet:
        tqdm.write(line, file=sys.stderr)
