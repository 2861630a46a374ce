"""CLI layer: `rrr3jax report RESULT.npz --out DIR`: standard figures and a one-page summary.md."""

from __future__ import annotations

from pathlib import Path

from rrr3jax.cli.common import number


def add_selection_arguments(parser) -> None:
    """Adds `--element K` / `--grid` (which trajectories of a batched result to show) to
    an `argparse.ArgumentParser`."""
    choice = parser.add_mutually_exclusive_group()
    choice.add_argument(
        "--element", type=number(0, integer=True), metavar="K", help="element K of a batched result"
    )
    choice.add_argument(
        "--grid", action="store_true", help="up to 16 elements of a batched result together"
    )


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax report` to its `argparse.ArgumentParser`."""
    parser.add_argument("result", type=Path, help="a result of rrr3jax simulate (npz)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    add_selection_arguments(parser)
    parser.add_argument("--force", action="store_true", help="write into a non-empty folder")


def run(args) -> int:
    """Runs `rrr3jax report` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.io.files import Outputs
    from rrr3jax.viz.report import choose_elements, load_result, write_report

    with Outputs(args.force) as outputs:
        folder = outputs.folder(args.out)
        result = load_result(args.result)
        elements = choose_elements(result, args.element, args.grid)
        paths = write_report(folder, result, elements)
    shown = f" (elements {', '.join(map(str, elements))})" if result.batch_size else ""
    print(f"wrote {len(paths)} files to {args.out}{shown}: {', '.join(p.name for p in paths)}")
    return 0
