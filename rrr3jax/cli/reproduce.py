"""`rrr3jax reproduce-paper --out DIR`: the paper's Section 5, claim by claim (the main job)."""

from __future__ import annotations

from pathlib import Path


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--force", action="store_true", help="write into an existing folder")


def run(args) -> int:
    from rrr3jax.cli.common import output_folder
    from rrr3jax.reproduce import reproduce_paper

    if args.float32:
        raise ValueError("reproduce-paper computes in float64; drop --float32")
    folder = output_folder(args.out, args.force)
    report = reproduce_paper(folder, progress=lambda line: print(line, flush=True))
    print(f"wrote {report}")
    return 0
