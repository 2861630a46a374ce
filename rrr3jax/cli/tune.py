"""CLI layer: `rrr3jax tune CONFIG --out DIR`, gradient tuning of a config's gains.

Differentiates a loss of the simulated response through the simulation with
respect to the per-joint gains `Kp`, `Kd` (feedback controllers) or the torque
samples (`open_loop`) and minimizes it with optax (L-BFGS or Adam), or SciPy's
L-BFGS-B. Shows its progress on stderr (`rrr3jax.cli.progress`), prints what it
found, and writes `DIR/result.json` (the tuned gains, the losses
and terms before and after, the history), `DIR/loss_history.png` and
`DIR/response_before_after.png`.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rrr3jax.cli.common import add_config_argument, dtype_of, load, number
from rrr3jax.cli.progress import add_quiet_argument

positive = number(0, strict=True)


def fraction(text: str) -> float:
    """An argparse `type`: a number in (0, 1)."""
    value = positive(text)
    if value >= 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give a fraction between 0 and 1")
    return value


WEIGHTS = ("ise", "itae", "effort", "overshoot", "torque_limit", "settling", "status")
"""The loss terms of `rrr3jax.tuning.losses` a weight can be given to (`--ise W`, ...)."""
WEIGHT_HELP = {
    "ise": "integral of the squared scaled joint error [s]",
    "itae": "integral of time times the absolute scaled error [s^2]",
    "effort": "integral of the squared scaled torque [s]",
    "overshoot": "integral of the squared overshoot beyond the target, a fraction of the step",
    "torque_limit": "integral of the squared torque beyond --limit",
    "settling": "smooth 2%% settling time [s] (with --settling-target: its squared relative miss)",
    "status": "fraction of samples whose status is not ok (a singularity, divergence)",
}
"""One line of help for each of `WEIGHTS` (argparse format: `%%` is a percent sign)."""


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax tune` to its `argparse.ArgumentParser`."""
    add_config_argument(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--optimizer",
        choices=("lbfgs", "adam", "scipy_lbfgs"),
        default="lbfgs",
        help="optax's L-BFGS, optax's Adam, or SciPy's L-BFGS-B on the host (default lbfgs)",
    )
    parser.add_argument(
        "--gradient",
        choices=("reverse", "forward"),
        default="reverse",
        help="reverse mode, or one forward-mode derivative per variable (few variables)",
    )
    parser.add_argument(
        "--iterations",
        type=number(1, integer=True),
        default=50,
        help="optimizer iterations at most (default 50)",
    )
    parser.add_argument(
        "--learning-rate", type=positive, default=0.05, help="Adam's step size (default 0.05)"
    )
    group = parser.add_argument_group("loss weights (default: --ise 1 --status 10, others 0)")
    for name in WEIGHTS:
        group.add_argument(
            f"--{name.replace('_', '-')}", type=number(0), metavar="W", help=WEIGHT_HELP[name]
        )
    parser.add_argument(
        "--error-scale",
        type=positive,
        metavar="RAD",
        help="error counted as 1 (default: the step of the set point, else 0.01 rad)",
    )
    parser.add_argument(
        "--torque-scale",
        type=positive,
        default=1.0,
        metavar="NM",
        help="torque counted as 1 in the effort and torque-limit terms [N m] (default 1)",
    )
    parser.add_argument(
        "--settling-target", type=positive, metavar="S", help="settling time to match [s]"
    )
    parser.add_argument(
        "--band",
        type=fraction,
        default=0.02,
        help="settling band, a fraction of the step (default 0.02)",
    )
    parser.add_argument(
        "--limit",
        type=positive,
        default=float("inf"),
        metavar="NM",
        help="soft torque limit of --torque-limit [N m] (default: none)",
    )
    parser.add_argument(
        "--tie-joints", action="store_true", help="one Kp and one Kd for all joints"
    )
    parser.add_argument(
        "--positivity",
        choices=("log", "softplus"),
        default="log",
        help="how the gains are kept positive: k = exp(z) or softplus(z) (default log)",
    )
    parser.add_argument(
        "--checkpoint", action="store_true", help="checkpoint the scan: less memory, more time"
    )
    parser.add_argument("--force", action="store_true", help="write into a non-empty DIR")
    add_quiet_argument(parser)


def _loss(args, sim, duration: float):
    """The `Loss` of the weights and settings of `args`; without `--error-scale`, the
    largest joint step from `sim`'s initial state to its reference at `duration` [s]."""
    import jax.numpy as jnp

    from rrr3jax.simulation import init
    from rrr3jax.tuning.losses import Loss

    weights = {name: getattr(args, name) for name in WEIGHTS}
    if all(w is None for w in weights.values()):
        weights.update(ise=1.0, status=10.0)
    weights = {name: 0.0 if w is None else w for name, w in weights.items()}
    scale = args.error_scale
    if scale is None:
        theta0 = sim.model.observe(sim.params, init(sim).phase).theta
        target = sim.reference.joints(sim.params, jnp.asarray(duration)).value
        step = float(jnp.max(jnp.abs(target - theta0)))
        scale = step if step > 1e-9 else 0.01
    return Loss(
        **weights,
        error_scale=scale,
        torque_scale=args.torque_scale,
        band=args.band,
        settling_target=args.settling_target,
        limit=args.limit,
    )


def _plain(value):
    return np.asarray(value).tolist()


def _json_safe(value):
    """Non-finite floats as the strings "inf", "-inf", "nan" (JSON has no such numbers)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def run(args) -> int:
    """Runs `rrr3jax tune` on the parsed `args`; returns the exit status (0)."""
    from rrr3jax.io.files import Outputs

    with Outputs(args.force) as outputs:  # checked now, in place when tuning has finished
        gains = _tune_into(outputs.folder(args.out), args)
    print(f"tuned {gains}; wrote {args.out}/result.json, loss_history.png, "
          "response_before_after.png")  # fmt: skip
    return 0


def _tune_into(folder: Path, args) -> str:
    """Tunes as `args` say, writes the outputs into `folder`; returns the tuned gains as
    text."""
    import jax

    from rrr3jax.cli.progress import note, progress_bar
    from rrr3jax.simulation import Simulation
    from rrr3jax.simulation.metrics import response_metrics
    from rrr3jax.tuning import TuneOptions, evaluate, tune
    from rrr3jax.tuning.losses import reference_angles
    from rrr3jax.viz.studies import save_before_after, save_loss_history

    config = load(args)
    kind = config.controller.kind
    if kind == "none":
        raise ValueError(
            "controller.kind is 'none': nothing to tune; choose pd, pd_gravity, "
            "computed_torque or open_loop"
        )
    sim = Simulation.from_config(config, dtype_of(args))
    loss = _loss(args, sim, sim.num_steps * config.simulation.dt)
    tuned_names = dict(gains=(), controller_fields=("torques",)) if kind == "open_loop" else {}
    note(
        f"tuning {', '.join(tuned_names.get('controller_fields', ('kp', 'kd')))} of "
        f"{config.source} ({kind}, {config.model.kind} model, {sim.num_steps} steps) with "
        f"{args.optimizer}; loss weights "
        + ", ".join(f"{n} {w:g}" for n, w in loss.weights().items() if w),
        args.quiet,
    )

    options = TuneOptions(
        optimizer=args.optimizer,
        iterations=args.iterations,
        learning_rate=args.learning_rate,
        tie_joints=args.tie_joints,
        positivity=args.positivity,
        checkpoint=args.checkpoint,
        gradient=args.gradient,
        **tuned_names,
    )

    def on_iteration(record: dict) -> None:
        bar.set_postfix_str(f"loss {record['loss']:.6g}", refresh=False)  # drawn by the update
        # iteration 0 is the start; L-BFGS reports one more, its last accepted point
        bar.update(min(record["iteration"] + 1, args.iterations) - bar.n)

    with progress_bar(args.iterations, "tune", "iteration", args.quiet) as bar:
        result = tune(sim, loss, options=options, callback=on_iteration)
    print(
        f"{result.message}: loss {result.initial_loss:.6g} -> {result.loss:.6g} in "
        f"{len(result.history)} iterations, {result.evaluations} evaluations "
        f"({result.compile_seconds:.1f} s compile, {result.run_seconds:.1f} s run)"
    )
    start = time.perf_counter()
    responses, summaries = {}, {}
    for name, simulation in (("before", sim), ("after", result.simulation)):
        trajectories, terms = evaluate(simulation, loss)
        one = jax.tree_util.tree_map(lambda a: a[0], trajectories)
        target = reference_angles(one, sim.reference, sim.params)
        metrics = response_metrics(one, target, band=loss.band)
        responses[name] = (np.asarray(one.theta), np.asarray(one.tau))
        summaries[name] = dict(
            loss=float(loss.total(terms)[0]),
            terms={n: float(v[0]) for n, v in terms.items()},
            metrics={n: float(v) for n, v in metrics._asdict().items()},
        )
    t = np.asarray(one.t)
    save_loss_history(folder / "loss_history.png", result.history, title=Path(config.source).name)
    save_before_after(
        folder / "response_before_after.png",
        t,
        np.asarray(target),
        responses,
        title=f"{Path(config.source).name}: before (dashed) and after (solid) tuning",
    )
    document = dict(
        config=str(config.source),
        controller=kind,
        model=config.model.kind,
        optimizer=args.optimizer,
        gradient=args.gradient,
        loss_settings={
            n: getattr(loss, n)
            for n in ("error_scale", "torque_scale", "band", "settling_target", "limit")
        },
        weights={n: float(w) for n, w in loss.weights().items()},
        initial_gains=dict(kp=_plain(sim.gains.kp), kd=_plain(sim.gains.kd)),
        tuned_gains=dict(kp=_plain(result.gains.kp), kd=_plain(result.gains.kd)),
        tuned_controller_fields={
            n: _plain(getattr(result.controller, n))
            for n in tuned_names.get("controller_fields", ())
        },
        initial_loss=result.initial_loss,
        loss=result.loss,
        before=summaries["before"],
        after=summaries["after"],
        iterations=len(result.history),
        evaluations=result.evaluations,
        simulations=result.simulations,
        converged=result.converged,
        message=result.message,
        compile_seconds=result.compile_seconds,
        run_seconds=result.run_seconds,
        history=result.history,
    )
    (folder / "result.json").write_text(json.dumps(_json_safe(document), indent=2) + "\n")
    return (
        f"kp {np.round(np.asarray(result.gains.kp), 6).tolist()}, kd "
        f"{np.round(np.asarray(result.gains.kd), 6).tolist()} (outputs in "
        f"{time.perf_counter() - start:.1f} s)"
    )
