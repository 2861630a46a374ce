"""Reproduction layer: Section 5 of the paper, claim by claim.

The paper simulates its model (eq. 31 or eqs. 32-34) with the Appendix C values
under the PD of Fig. 3 (Kp = 0.01 I, Kd = 0.1 I), a step of the actuated
joints to q = 0.005 rad, and reports (Figs. 4-7): final value 0.005, settling
in 0.4 s, 0% error, no oscillation. Here each reading of the printed model is
simulated with and without the gravity term, the full closed-chain model of
canonical-1 is given the same step with plain PD and with gravity
compensation, and gains found by gradient tuning that give the reported
response are shown for both models.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from rrr3jax.reproduce.cases import (
    PAPER_WINDOW,
    full_cases,
    paper_cases,
    run_case,
)
from rrr3jax.reproduce.cases import Case as Case
from rrr3jax.reproduce.claims import StepSummary as StepSummary
from rrr3jax.reproduce.claims import summarize as summarize
from rrr3jax.reproduce.document import (
    fmt_time,
    fmt_vec,
    save_comparison,
    tuned_section,
    write_report,
)
from rrr3jax.reproduce.tuned import WARM_LOSS, Tuned, tune_design

PAPER_MODEL = dict(kind="paper", reading="eq31")
"""The `[model]` of the paper's model, read as eq. 31."""
FULL_TASK = dict(kind="full", formulation="task")
"""The `[model]` of the full closed-chain model in its task-space formulation."""
FULL_CONSTRAINED = dict(kind="full", formulation="constrained")
"""The `[model]` of the full closed-chain model in its constrained formulation."""
FULL_ITERATIONS = 30  # L-BFGS-B iterations at most for the full model (it needs about 20)
TUNED_CASES = 5
"""How many cases `tuned_cases` makes of the two tuned designs (for progress totals)."""


def _tune(progress, label: str, **kwargs) -> Tuned:
    design = tune_design(label=label, **kwargs)
    if progress is not None:
        progress(
            f"tuned {label}: Kp = {design.kp:.4g}, Kd = {design.kd:.4g} after "
            f"{design.evaluations} evaluations, loss {design.initial_loss:.4g} -> "
            f"{design.loss:.4g}, {design.seconds:.1f} s"
        )
    return design


def tuned_designs(progress: Callable[[str], None] | None = None) -> list[Tuned]:
    """The paper model tuned from the printed gains, then the full model (task
    formulation) tuned from the paper model's result, both for the paper's step.

    Args:
      progress: called on the host after each tuning with one line saying what it
        found; None for none.

    Returns:
      The two `Tuned` designs: the paper model's, then the full model's.
    """
    paper = _tune(
        progress,
        "paper model (eq. 31), PD + gravity compensation, from the printed gains",
        name="tuned_paper",
        model=PAPER_MODEL,
        duration=PAPER_WINDOW,
    )
    full = _tune(
        progress,
        "full model (task formulation), PD + gravity compensation, from the paper "
        "model's tuned gains",
        name="tuned_full",
        model=FULL_TASK,
        duration=PAPER_WINDOW,
        start=(paper.kp, paper.kd),
        iterations=FULL_ITERATIONS,
        loss=WARM_LOSS,
        optimizer="scipy_lbfgs",
        gradient="forward",
    )
    return [paper, full]


def on_model(design: Tuned, suffix: str, label: str, model: dict) -> Case:
    """The case of `design`'s gains (and step) applied to another model.

    Args:
      design: a tuned design. suffix: added to its case's name (`<name>_on_<suffix>`).
      label: the other model's words in the case's label.
      model: the other model's `[model]` table (e.g. `FULL_CONSTRAINED`).
    """
    return Case(
        name=f"{design.case.name}_on_{suffix}",
        label=f"{label}, PD + gravity compensation, the gains of `{design.case.name}` "
        f"(Kp = {design.kp:.4g}, Kd = {design.kd:.4g})",
        model=model,
        controller=design.case.controller,
        duration=design.case.duration,
        save_every=design.case.save_every,
    )


def tuned_cases(designs: list[Tuned]) -> list[Case]:
    """Every tuned design on the paper model and on both formulations of the full model
    (`TUNED_CASES` cases).

    Args:
      designs: the two designs of `tuned_designs`.
    """
    paper, full = designs
    return [
        paper.case,
        on_model(paper, "full", "full model (constrained)", FULL_CONSTRAINED),
        full.case,
        on_model(full, "constrained", "full model (constrained)", FULL_CONSTRAINED),
        on_model(full, "paper", "paper model (eq. 31)", PAPER_MODEL),
    ]


def reproduce_paper(out_dir: Path, progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Runs every case, writes CSVs, PNGs and `report.md` into `out_dir`; returns the
    report's path.

    Args:
      out_dir: an existing folder.
      progress: called on the host after each step (the two tunings, then every case)
        as `progress(done, total, line)`: steps done so far, steps in all, and one line
        saying what the step found; None for none. Prints nothing itself.
    """
    start = time.perf_counter()
    cases = paper_cases() + full_cases()
    total = 2 + len(cases) + TUNED_CASES
    done = 0

    def step(line: str) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total, line)

    designs = tuned_designs(step)
    cases += tuned_cases(designs)
    total = done + len(cases)
    results, curves, torques = {}, {}, {}
    for case in cases:
        arrays, summary, seconds = run_case(case, out_dir)
        results[case.name] = (case, summary)
        curves[case.name] = (arrays["t"], arrays["q"])
        torques[case.name] = arrays["tau"]
        step(
            f"{case.label} ({case.duration:g} s simulated): settling "
            f"{fmt_time(summary.settling_time)}, q(end) = {fmt_vec(summary.final_value)} rad, "
            f"{seconds:.1f} s"
        )
    save_comparison(out_dir, curves)
    return write_report(
        out_dir,
        results,
        tuned_section(designs, results, curves, torques),
        time.perf_counter() - start,
    )
