"""CLI layer: `rrr3jax identify CONFIG --data TRAJ.csv --out DIR`, the inertias estimated.

The options become an `IdentifyOptions`; a problem with the data is reported with the
CSV's path and row (the header being row 1).
"""

from __future__ import annotations

import time
from pathlib import Path

from rrr3jax.cli.common import add_config_argument, load, number
from rrr3jax.cli.progress import add_quiet_argument


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax identify` to its `argparse.ArgumentParser`."""
    add_config_argument(parser)
    parser.add_argument(
        "--data", type=Path, required=True, metavar="TRAJ.csv",
        help="trajectory: t, theta1..3 [, thetadot1..3, thetaddot1..3, tau1..3]",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--estimators", default="least_squares,equation_error,output_error",
        help="comma-separated: least_squares, equation_error, output_error (default: all)",
    )  # fmt: skip
    parser.add_argument(
        "--free", nargs="+", metavar="FIELD",
        help="inertia fields to estimate (default: one per identifiable combination)",
    )  # fmt: skip
    parser.add_argument("--noise-theta", type=number(0), default=0.0, help="angle noise std [rad]")
    parser.add_argument("--noise-rate", type=number(0), default=0.0, help="rate noise std [rad/s]")
    parser.add_argument("--noise-tau", type=number(0), default=0.0, help="torque noise std [N m]")
    parser.add_argument(
        "--derivative", choices=("spline", "central"), default="spline",
        help="how missing rates and accelerations are computed",
    )  # fmt: skip
    parser.add_argument(
        "--smoothing", default="0",
        help="smoothing-spline penalty: 0 interpolates (noiseless data), 'gcv' chooses it",
    )  # fmt: skip
    parser.add_argument(
        "--segment",
        type=number(0, strict=True),
        default=0.1,
        help="output-error segment [s], at least two samples (default 0.1)",
    )
    parser.add_argument(
        "--control", choices=("continuous", "sampled"), default="continuous",
        help="how the measured torques are replayed (sampled: zero-order hold)",
    )  # fmt: skip
    parser.add_argument(
        "--replay-controller", action="store_true",
        help="output error drives the model with the config's controller, not the torques",
    )  # fmt: skip
    parser.add_argument("--force", action="store_true", help="write into a non-empty DIR")
    add_quiet_argument(parser)


def _smoothing(text: str) -> float | None:
    if text.strip().lower() == "gcv":
        return None
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"--smoothing {text!r}: give a number >= 0 or 'gcv'") from None
    if not value >= 0:
        raise ValueError(f"--smoothing {text!r}: give a number >= 0 or 'gcv'")
    return value


def run(args) -> int:
    """Runs `rrr3jax identify` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.cli.progress import progress_bar
    from rrr3jax.identification import (
        DataError,
        IdentifyOptions,
        Noise,
        identify,
        read_measurements,
    )
    from rrr3jax.identification.summary import write_report
    from rrr3jax.io.files import Outputs
    from rrr3jax.simulation import Simulation

    estimators = tuple(e.strip() for e in args.estimators.split(",") if e.strip())
    smoothing = _smoothing(args.smoothing)
    with Outputs(args.force) as outputs:
        folder = outputs.folder(args.out)
        config = load(args)
        data = read_measurements(args.data)
        options = IdentifyOptions(
            estimators=estimators,
            free=args.free,
            noise=Noise(args.noise_theta, args.noise_rate, args.noise_tau),
            derivative=args.derivative,
            smoothing=smoothing,
            segment_duration=args.segment,
            control=args.control,
            replay_controller=args.replay_controller,
        )
        sim = Simulation.from_config(config, config.params.gravity.dtype)
        start = time.perf_counter()

        def on_estimate(method: str, estimate) -> None:
            bar.set_postfix_str(f"{method} loss {estimate.loss:.3g}", refresh=False)
            bar.update(1)

        with progress_bar(len(estimators), "identify", "estimator", args.quiet) as bar:
            try:
                result = identify(sim, data, options, callback=on_estimate)
            except DataError as error:
                raise error.at(str(args.data), csv_rows=True) from None
        elapsed = time.perf_counter() - start
        header = (
            f"# Identification of {Path(config.source).name} from {args.data.name}\n\n"
            f"{data.t.size} samples over {data.t[-1] - data.t[0]:g} s, "
            f"{config.model.kind} model, estimators: {', '.join(estimators)}; "
            f"{elapsed:.1f} s.\n"
        )
        paths = write_report(folder, result, header=header)
    report = result.identifiability
    if report is not None:
        print(f"regressor rank {report.rank} of {len(report.names)}; base parameters:")
        for expression in report.expressions:
            print(f"  {expression}")
    for method, estimate in result.estimates.items():
        print(f"{method}: {estimate.iterations} iterations, loss {estimate.loss:.3g}, "
              f"{estimate.seconds:.1f} s")  # fmt: skip
    for path in paths:
        print(f"wrote {args.out / path.relative_to(folder)}")
    return 0
