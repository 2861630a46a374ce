"""Reproduction layer: the simulations, the paper's model in each reading and the full model."""

from __future__ import annotations

import copy
import dataclasses
import time
import tomllib
from pathlib import Path

import jax
import numpy as np

from rrr3jax import robots
from rrr3jax.io import results as io_results
from rrr3jax.reproduce.claims import PAPER_KD, PAPER_KP, STEP, StepSummary, summarize
from rrr3jax.robots.config import Config, config_from_dict

PAPER_WINDOW = 2.0  # [s] plotted like the paper's figures
LONG_HORIZON = 45.0  # [s] long enough to see the printed gains settle (or not)


def canonical_data() -> dict:
    """The canonical-1 config shipped with the package, parsed."""
    return tomllib.loads(robots.text("canonical-1"))


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulation of the reproduction.

    Attributes:
      name: file-name stem. label: what it is, for the report.
      model: the `[model]` table. controller: the `[controller]` table.
      duration: [s]. gravity: whether gravity acts (the paper's m g term).
      massless_links: zero link masses and inertias (the paper's inertias only).
      save_every: steps of 1 ms between saved samples (the resolution of the
        measured settling time).
    """

    name: str
    label: str
    model: dict
    controller: dict
    duration: float
    gravity: bool = True
    massless_links: bool = False
    save_every: int = 10


def paper_cases() -> list[Case]:
    """The printed model in both readings, with and without gravity, printed gains."""
    pd = dict(kind="pd", kp=PAPER_KP, kd=PAPER_KD, joint_step=STEP)
    cases = []
    for reading in ("eq31", "eq32_34"):
        for gravity in (True, False):
            suffix = "" if gravity else "_no_gravity"
            cases.append(
                Case(
                    name=f"paper_{reading}{suffix}",
                    label=f"paper model, reading {reading}, "
                    + ("with gravity (as printed)" if gravity else "gravity removed"),
                    model=dict(kind="paper", reading=reading),
                    controller=pd,
                    duration=LONG_HORIZON,
                    gravity=gravity,
                )
            )
    return cases


def full_cases() -> list[Case]:
    """The full model of canonical-1 with the paper's gains, PD and PD + gravity."""
    return [
        Case(
            name="full_pd",
            label="full model (constrained), plain PD, printed gains",
            model=dict(kind="full", formulation="constrained"),
            controller=dict(kind="pd", kp=PAPER_KP, kd=PAPER_KD, joint_step=STEP),
            duration=PAPER_WINDOW,
        ),
        Case(
            name="full_massless_links",
            label="full model (task formulation) with massless links, PD + gravity "
            "compensation, printed gains: the paper's inertias with exact kinematics",
            model=dict(kind="full", formulation="task"),
            controller=dict(kind="pd_gravity", kp=PAPER_KP, kd=PAPER_KD, joint_step=STEP),
            duration=LONG_HORIZON,
            massless_links=True,
        ),
        Case(
            name="full_pd_gravity",
            label="full model (constrained), PD + gravity compensation, printed gains",
            model=dict(kind="full", formulation="constrained"),
            controller=dict(kind="pd_gravity", kp=PAPER_KP, kd=PAPER_KD, joint_step=STEP),
            duration=LONG_HORIZON,
        ),
    ]


def case_config(case: Case, dt: float = 1e-3, save_every: int = 10) -> Config:
    """The canonical-1 config with the case's model, controller and horizon."""
    data = copy.deepcopy(canonical_data())
    data["model"] = dict(case.model)
    data["controller"] = dict(case.controller)
    data["simulation"] = dict(
        duration=case.duration, dt=dt, integrator="rk4", save_every=save_every
    )
    if not case.gravity:
        data["environment"]["gravity"] = [0.0, 0.0]
    if case.massless_links:
        for key in ("proximal_mass", "distal_mass"):
            data["inertia"][key] = [0.0, 0.0, 0.0]
    return config_from_dict(data, source=f"canonical-1 ({case.name})")


def write_csv(path: Path, arrays: dict) -> None:
    """t, q, error, tau_q, tau_x of one case as CSV."""
    names = ["t"] + [f"{k}{i}" for k in ("q", "error", "tau_q", "tau_x") for i in (1, 2, 3)]
    rows = np.column_stack(
        [arrays["t"], arrays["q"], arrays["error"], arrays["tau"], arrays["tau_x"]]
    )
    io_results.write_csv(path, names, rows)


def run_case(case: Case, out_dir: Path) -> tuple[dict, StepSummary, float]:
    """Simulates one case, writes its CSV and Figs. 4-7 analogs; returns the arrays, the
    summary and the seconds the simulation took."""
    from rrr3jax.simulation import Simulation, simulate
    from rrr3jax.viz import plotting

    sim = Simulation.from_config(case_config(case, save_every=case.save_every))
    start = time.perf_counter()
    tr = jax.block_until_ready(simulate(sim))
    seconds = time.perf_counter() - start
    t = np.asarray(tr.t)
    theta = np.asarray(tr.theta)
    deviation = theta - theta[0]
    arrays = dict(
        t=t,
        q=deviation,
        error=STEP - deviation,
        tau=np.asarray(tr.tau),
        tau_x=np.asarray(tr.platform_wrench),
        energy=np.asarray(tr.energy),
        type_i_margin=np.asarray(tr.type_i_margin),
        type_ii_margin=np.asarray(tr.type_ii_margin),
    )
    write_csv(out_dir / f"{case.name}.csv", arrays)
    window = t <= PAPER_WINDOW + 1e-12
    plotting.save_response_figures(
        out_dir,
        t[window],
        deviation[window],
        arrays["error"][window],
        arrays["tau"][window],
        arrays["tau_x"][window],
        prefix=f"{case.name}_",
    )
    return arrays, summarize(t, deviation, STEP, int(tr.status[-1])), seconds
