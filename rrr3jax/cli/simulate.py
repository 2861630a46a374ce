"""CLI layer: `rrr3jax simulate CONFIG --out RESULT.npz`: run a config, write the trajectory."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from rrr3jax.cli.common import add_config_argument, dtype_name, dtype_of, load


def add_arguments(parser) -> None:
    """Adds the options of `rrr3jax simulate` to its `argparse.ArgumentParser`."""
    add_config_argument(parser)
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="RESULT.npz",
        help="the result: every saved sample and the config (`rrr3jax report` reads it)",
    )
    parser.add_argument("--csv", type=Path, metavar="RESULT.csv", help="also write a CSV")
    parser.add_argument(
        "--plot", type=Path, metavar="DIR", help="write PNGs of q, error, tau_q, tau_x"
    )
    parser.add_argument("--force", action="store_true", help="overwrite existing outputs")


def run(args) -> int:
    """Runs `rrr3jax simulate` on the parsed `args`; returns the exit status (0)."""
    import jax

    from rrr3jax.dynamics.base import STATUS_NAMES
    from rrr3jax.io.files import Outputs, refuse_same_paths
    from rrr3jax.io.results import save_csv, save_npz, trajectory_arrays
    from rrr3jax.robots.config import config_to_dict
    from rrr3jax.simulation import Simulation, simulate
    from rrr3jax.simulation.events import find_events
    from rrr3jax.viz import plotting

    refuse_same_paths(out=args.out, csv=args.csv, plot=args.plot)
    with Outputs(args.force) as outputs:  # every output checked now, in place at the end
        npz = outputs.file(args.out)
        table = None if args.csv is None else outputs.file(args.csv)
        figures = None if args.plot is None else outputs.folder(args.plot)
        config = load(args)
        sim = Simulation.from_config(config, dtype_of(args))
        start = time.perf_counter()
        trajectory = jax.block_until_ready(simulate(sim))
        elapsed = time.perf_counter() - start
        arrays = trajectory_arrays(trajectory)
        status = int(arrays["status"][-1])
        metadata = dict(
            config=config_to_dict(config),
            source=str(config.source),
            model=config.model.kind,
            formulation=config.model.formulation,
            status=status,
            status_name=STATUS_NAMES.get(status, "unknown"),
            dtype=dtype_name(args),
        )
        save_npz(npz, trajectory, json.loads(json.dumps(metadata, default=str)))
        if table is not None:
            save_csv(table, arrays)
        if figures is not None:
            desired = jax.jit(jax.vmap(lambda t: sim.reference.joints(sim.params, t).value))
            target = np.asarray(desired(arrays["t"]))  # (N, 3): trajectories move
            plotting.save_response_figures(
                figures,
                arrays["t"],
                arrays["theta"],
                target - arrays["theta"],
                arrays["tau"],
                arrays["platform_wrench"],
            )
    stopped = np.flatnonzero(arrays["status"] != 0)
    formulation = f", {config.model.formulation}" if config.model.kind == "full" else ""
    print(
        f"simulated {arrays['t'][-1]:g} s ({sim.num_steps} steps, {config.model.kind} model"
        f"{formulation}) in {elapsed:.2f} s "
        f"(compile included); status: {STATUS_NAMES.get(status, status)}"
        + (f" from t = {arrays['t'][stopped[0]]:g} s" if stopped.size else "")
    )
    drift = np.max(np.abs(arrays["energy"] - arrays["energy"][0] - arrays["work"]))
    print(
        f"energy drift {drift:.3g} J, "
        f"max closure {np.max(arrays['closure']):.3g} m, "
        f"min type I margin {np.min(arrays['type_i_margin']):.3g}, "
        f"min type II margin {np.min(arrays['type_ii_margin']):.3g}"
    )
    for event in find_events(arrays):
        print(f"t = {event.time:.4g} s: {event.text}")
    print(f"wrote {args.out}")
    return 0
