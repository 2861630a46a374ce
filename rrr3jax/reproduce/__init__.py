"""Reproduce Section 5 of the paper claim by claim (the main job).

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
from pathlib import Path

from rrr3jax.reproduce.cases import Case as Case
from rrr3jax.reproduce.cases import (
    PAPER_WINDOW,
    full_cases,
    home_joint_angles,
    paper_cases,
    run_case,
)
from rrr3jax.reproduce.claims import StepSummary as StepSummary
from rrr3jax.reproduce.claims import summarize as summarize
from rrr3jax.reproduce.claims import STEP
from rrr3jax.reproduce.report import fmt_time, fmt_vec, save_comparison, tuned_section, write_report
from rrr3jax.reproduce.tuned import Tuned, tune_design


def _tuned_design(progress) -> Tuned:
    label = "paper model (eq. 31), PD + gravity compensation"
    progress(f"tuning {label} from the printed gains (L-BFGS through the simulation) ...")
    begin = time.perf_counter()
    design = tune_design(
        "tuned_paper", label, dict(kind="paper", reading="eq31"), [STEP] * 3, PAPER_WINDOW
    )
    progress(
        f"        Kp = {design.kp:.4g}, Kd = {design.kd:.4g} after {design.evaluations} "
        f"evaluations, loss {design.initial_loss:.3g} -> {design.loss:.3g}, "
        f"{time.perf_counter() - begin:.1f} s"
    )
    return design


def _on_full_model(design: Tuned, home_theta) -> Case:
    """The paper model's tuned gains applied to the full model of canonical-1."""
    controller = dict(design.case.controller, target_joints=(home_theta + STEP).tolist())
    return Case(
        name="tuned_paper_on_full",
        label=f"full model (constrained), PD + gravity compensation, the paper model's tuned "
        f"gains (Kp = {design.kp:.4g}, Kd = {design.kd:.4g})",
        model=dict(kind="full", formulation="constrained"),
        controller=controller,
        duration=PAPER_WINDOW,
    )


def reproduce_paper(out_dir: Path, progress=print) -> Path:
    """Runs every case, writes CSVs, PNGs and `report.md` into `out_dir`; returns the report."""
    start = time.perf_counter()
    home_theta = home_joint_angles()
    tuned = [_tuned_design(progress)]
    extra_cases = [tuned[0].case, _on_full_model(tuned[0], home_theta)]
    cases = paper_cases() + full_cases(home_theta) + extra_cases
    results, curves = {}, {}
    for index, case in enumerate(cases, start=1):
        progress(f"[{index}/{len(cases)}] {case.label} ({case.duration:g} s simulated) ...")
        arrays, summary, seconds = run_case(case, out_dir)
        results[case.name] = (case, summary)
        curves[case.name] = (arrays["t"], arrays["q"])
        progress(
            f"        settling {fmt_time(summary.settling_time)}, q(end) = "
            f"{fmt_vec(summary.final_value)} rad, {seconds:.1f} s"
        )
    save_comparison(out_dir, curves)
    return write_report(
        out_dir, results, tuned_section(tuned, results), time.perf_counter() - start
    )
