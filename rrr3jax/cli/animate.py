"""CLI layer: `rrr3jax animate RESULT.npz --out robot.gif`: the robot moving, drawn to scale."""

from __future__ import annotations

from pathlib import Path

from rrr3jax.cli.common import number
from rrr3jax.cli.report import add_selection_arguments

positive = number(0, strict=True)

# the defaults of rrr3jax.viz.animation, written out so that building the parser stays light
DEFAULT_FPS, DEFAULT_MAX_FRAMES, DEFAULT_DPI = 25.0, 250, 80


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax animate` to its `argparse.ArgumentParser`."""
    parser.add_argument("result", type=Path, help="a result of rrr3jax simulate (npz)")
    parser.add_argument(
        "--out", type=Path, required=True, metavar="ROBOT.gif", help=".gif (or .mp4 with ffmpeg)"
    )
    parser.add_argument(
        "--fps", type=positive, default=DEFAULT_FPS, help="frames per second (default 25)"
    )
    parser.add_argument(
        "--speed", type=positive, default=1.0, help="playback speed, times real time (default 1)"
    )
    parser.add_argument(
        "--max-frames",
        type=number(1, integer=True),
        default=DEFAULT_MAX_FRAMES,
        help="at most this many frames; longer results play at fewer frames per second",
    )
    parser.add_argument(
        "--dpi", type=positive, default=DEFAULT_DPI, help="pixels per inch (default 80)"
    )
    add_selection_arguments(parser)
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")


def run(args) -> int:
    """Runs `rrr3jax animate` on the parsed `args`; returns the exit status (0)."""
    import time

    from rrr3jax.io.files import Outputs
    from rrr3jax.viz.animation import RobotAnimation, movie_writer
    from rrr3jax.viz.report import choose_elements, load_result

    with Outputs(args.force) as outputs:
        movie_file = outputs.file(args.out)
        movie_writer(args.out, args.fps)  # an unknown format or no ffmpeg: said before the work
        result = load_result(args.result)
        elements = choose_elements(result, args.element, args.grid)
        start = time.perf_counter()
        movie = RobotAnimation(result, elements, args.fps, args.speed, args.max_frames, args.dpi)
        movie.save(movie_file)
    elapsed = time.perf_counter() - start
    width, height = movie.frame_size
    plan = movie.plan
    events = sum(len(p.events) for p in movie.panels)
    print(
        f"wrote {args.out}: {movie.frame_count} frames of {width} x {height} px, "
        f"{movie.frame_count * plan.interval:.2f} s at {1 / plan.interval:.3g} fps "
        f"({args.speed:g} x real time), {args.out.stat().st_size / 1e6:.2f} MB, "
        f"{events} events marked, in {elapsed:.1f} s"
    )
    return 0
