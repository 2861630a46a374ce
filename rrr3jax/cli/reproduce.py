"""CLI layer: `rrr3jax reproduce-paper --out DIR`: the paper's Section 5, claim by claim.

Tunes two designs and simulates every case of `rrr3jax.reproduce` (minutes), with
a progress bar on stderr (`rrr3jax.cli.progress`), and writes the CSVs, figures
and `report.md` into DIR, where they appear together when it has finished.
"""

from __future__ import annotations

from pathlib import Path

from rrr3jax.cli.progress import add_quiet_argument


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax reproduce-paper` to its `argparse.ArgumentParser`."""
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--force", action="store_true", help="write into an existing folder")
    add_quiet_argument(parser)


def run(args) -> int:
    """Runs `rrr3jax reproduce-paper` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.cli.progress import progress_bar, write_above
    from rrr3jax.io.files import Outputs
    from rrr3jax.reproduce import reproduce_paper

    if args.float32:
        raise ValueError("reproduce-paper computes in float64; drop --float32")

    def on_step(done: int, total: int, line: str) -> None:
        bar.total = total
        write_above(bar, line)
        bar.update(done - bar.n)

    with Outputs(args.force) as outputs:
        folder = outputs.folder(args.out)
        with progress_bar(None, "reproduce-paper", "step", args.quiet) as bar:
            report = reproduce_paper(folder, progress=on_step)
    print(f"wrote {args.out / report.relative_to(folder)}")
    return 0
