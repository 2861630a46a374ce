"""`report.md` of the reproduction and its comparison figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rrr3jax.reproduce.cases import Case, case_config, paper_cases
from rrr3jax.reproduce.claims import (
    CLAIMED_SETTLING,
    STEP,
    StepSummary,
    critical_settling_bound,
    gravity_steady_state,
)


def fmt_time(value: float) -> str:
    return "never (outside the band at the end)" if not np.isfinite(value) else f"{value:.3g} s"


def fmt_vec(values, digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in np.asarray(values)) + ")"


def claims_table(results: dict[str, tuple[Case, StepSummary]]) -> list[str]:
    """Markdown rows: each claim of the paper against each simulated case."""
    header = "| claim (paper, Sec. 5) | " + " | ".join(f"`{name}`" for name in results) + " |"
    rule = "|---" * (len(results) + 1) + "|"
    rows = [header, rule]

    def row(claim, cell):
        rows.append(f"| {claim} | " + " | ".join(cell(s) for _, s in results.values()) + " |")

    row("q reaches 0.005 rad (q at 0.4 s) [rad]", lambda s: fmt_vec(s.value_at_claim, 3))
    row("final value 0.005 (q at the end) [rad]", lambda s: fmt_vec(s.final_value, 4))
    row("settling in 0.4 s (2% band)", lambda s: fmt_time(s.settling_time))
    row("0% error at the end", lambda s: fmt_vec(s.final_error_percent, 3) + " %")
    row("no oscillation", lambda s: "oscillates" if s.oscillates else "none")
    row("overshoot", lambda s: f"{s.overshoot_percent:.3g} %")
    return rows


def _figure_links(name: str) -> str:
    return " ".join(f"[{kind}]({name}_{kind}.png)" for kind in ("q", "error", "tau_q", "tau_x"))


def _settling_chain(summaries: dict) -> str:
    """'the paper model in A, exact kinematics with the paper's inertias in B, ...'."""
    names = [
        ("paper_eq31_no_gravity", "the paper model (eq. 31, rotor inertia only)"),
        ("full_massless_links", "exact kinematics with rotors and platform only"),
        ("full_pd_gravity", "the full model of canonical-1"),
    ]
    parts = [
        f"{label} in {fmt_time(summaries[n].settling_time)}" for n, label in names if n in summaries
    ]
    return ", ".join(parts)


def save_comparison(out_dir: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]]) -> Path:
    """One figure: q_1 of every case over the whole horizon, with the 2% band of the step."""
    from rrr3jax.plotting import plt

    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    for name, (t, q) in curves.items():
        ax.plot(t, q[:, 0], label=name)
    ax.axhspan(0.98 * STEP, 1.02 * STEP, color="0.85", label="2% band of the step")
    ax.axvline(CLAIMED_SETTLING, color="k", ls=":", label="claimed settling, 0.4 s")
    ax.set_ylim(-0.2 * STEP, 1.6 * STEP)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(r"$q_1$ [rad]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path = out_dir / "compare_q1.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tuned_section(tuned, results: dict) -> list[str]:
    """Markdown: the tuned gains, their response and the closed form they approach."""
    from rrr3jax.reproduce.cases import case_config

    rotor = float(case_config(paper_cases()[0]).params.inertia.rotor[0])
    wn = 5.8335 / CLAIMED_SETTLING  # (1 + x) exp(-x) = 0.02 at x = 5.8335
    kp_cf = rotor * wn**2
    lines = [
        "## Gains that give the reported response",
        "",
        "No PD reaches 0% error against eq. (31)'s gravity torque without a very large Kp,",
        "so the designs below add gravity compensation (`pd_gravity`) and let",
        "`rrr3jax.tune` adjust one Kp and one Kd for the three joints by L-BFGS through",
        "the simulated step (loss: the smooth 2% settling time matched to 0.4 s,",
        "overshoot, a small ISE and effort), from the printed gains. The same gains on",
        "the full model of canonical-1 are `tuned_paper_on_full` in the table above; gradient",
        "tuning of the full model itself (its gradient costs more than this job's time",
        "budget) is `experiments/tune_full.py`.",
        "",
        "| design | Kp [N m/rad] | Kd [N m s/rad] | loss-and-gradient evaluations | settling | overshoot |",
        "|---|---|---|---|---|---|",
    ]
    for design in tuned:
        for name in (design.case.name, f"{design.case.name}_on_full"):
            if name in results:
                summary = results[name][1]
                lines.append(
                    f"| `{name}` | {design.kp:.4g} | {design.kd:.4g} | {design.evaluations} "
                    f"| {fmt_time(summary.settling_time)} | {summary.overshoot_percent:.2g} % |"
                )
    lines += [
        "",
        "For the linear paper model the closed form is the critically damped loop with a",
        f"2% settling time of 0.4 s: wn = 5.8335 / 0.4 s, Kp = D_q wn^2 = {kp_cf:.4g} N m/rad,",
        f"Kd = 2 sqrt(Kp D_q) = {2.0 * np.sqrt(kp_cf * rotor):.4g} N m s/rad.",
        "",
    ]
    return lines


def write_report(out_dir: Path, results: dict, extra: list[str], seconds: float) -> Path:
    """Writes `report.md`: the claims table, the explanations, the figures."""
    config = case_config(paper_cases()[0])
    q_ss = gravity_steady_state(config)
    inertia, bound = critical_settling_bound()
    summaries = {name: s for name, (_, s) in results.items()}
    lines = [
        "# Reproducing Serrano, Rodríguez-Gómez and Cardona (RIAI 2018), Section 5",
        "",
        "Made by `rrr3jax reproduce-paper`; every number below is computed by that run.",
        "Robot: canonical-1 (Appendix C: l1 = l2 = 0.4 m, h = 0.6 m, m_p = 0.3 kg,",
        "I_zz = 0.1 kg m^2, D_q = 0.1 kg m^2; base layout, link masses and the home pose",
        "where the Jacobians are frozen are canonical-1's choices). Step of every actuated",
        "joint to q = 0.005 rad at t = 0 with the PD of Fig. 3, Kp = 0.01 I, Kd = 0.1 I",
        "(Appendix C), RK4 at dt = 1 ms.",
        "",
        "## The cases",
        "",
    ]
    for name, (case, _) in results.items():
        lines.append(
            f"- `{name}`: {case.label}, {case.duration:g} s. Figures: {_figure_links(name)}; data: [{name}.csv]({name}.csv)"
        )
    lines += ["", "## Claim by claim", ""] + claims_table(results) + [""]
    lines += ["![q_1 of every case](compare_q1.png)", ""]
    eq31 = summaries.get("paper_eq31_no_gravity")
    eq32 = summaries.get("paper_eq32_34_no_gravity")
    lines += [
        "## Why the numbers differ from the paper",
        "",
        "1. **Gravity.** Eq. (31) holds the constant torque `m_p g (Jx^-1 Jq)^T e5` on the",
        "   joints. A PD without an integral or a compensation term balances it only with",
        f"   an error: the closed form `q = q_d + Kp^-1 J^T [m_p g; 0]` gives q = {fmt_vec(q_ss)} rad",
        "   for Kp = 0.01, which the simulation reaches (table, 'final value'). With the",
        "   printed gains and the printed gravity term, q cannot settle at 0.005.",
        "2. **The gains are too small for 0.4 s on any inertia.** Even with gravity removed,",
        "   a PD `a^-1 qdd = -Kp e - Kd qd` settles (2%) no faster than at critical damping,",
        f"   a = 4 Kp / Kd^2 = {inertia:g} kg^-1 m^-2, where it takes {bound:.3g} s. For D_q = 0.1",
        f"   (a = 10) the response is overdamped and settles in {fmt_time(eq31.settling_time) if eq31 else '?'}",
        "   (eq. 31). The printed Kp/Kd cannot produce Fig. 4's 0.4 s.",
        "3. **Two routes, two models.** Eq. (32) driven through eq. (34) is not eq. (31):",
        "   (34) maps tau_q to `J D_q^-1 tau_q`, an acceleration, and (32) then divides by D",
        "   again, so the effective inertia becomes `D_q J^-1 D J`. Without gravity it settles",
        f"   in {fmt_time(eq32.settling_time) if eq32 else '?'}, not as eq. (31). Eq. (33) as printed",
        "   multiplies `(Jx^-1 Jq D_q^-1)` by `Jx^-1 Jq` where conformable dimensions need the",
        "   transpose (with the paper's 3x6 Jx the product is 6x3 times 6x3); with `J^T` it is",
        "   eq. (31) mapped to X, so it adds no third model. `Jx^-1` is read as the inverse of",
        "   the planar 3x3 block; the 3x6 pseudo-inverse gives the same J because the other",
        "   columns of the paper's Jx are zero for a planar robot.",
        "4. **What the simplifications change.** The full closed-chain model (links with mass,",
        "   configuration-dependent inertia, exact kinematics) under the same plain PD cannot",
        "   hold canonical-1 up: it falls, passes through singularities and changes working",
        "   modes (`full_pd`). With gravity compensation the printed gains settle",
        f"   {_settling_chain(summaries)}.",
        "   The printed gains are overdamped (a > 4), so every inertia the paper leaves out",
        "   (the platform's, the links') moves the closed loop toward critical damping and",
        "   shortens the settling: the simplifications change the answer by the ratio above,",
        "   and none of the models comes near 0.4 s with these gains.",
        "",
    ]
    lines += extra
    lines += ["", f"Total run time {seconds:.1f} s (JAX compilation included).", ""]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
