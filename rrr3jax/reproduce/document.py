"""Reproduction layer: `report.md` and the comparison figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rrr3jax.reproduce.cases import Case, case_config, paper_cases
from rrr3jax.reproduce.claims import (
    CLAIMED_SETTLING,
    STEP,
    StepSummary,
    critical_gains,
    critical_settling_bound,
    gravity_steady_state,
    step_inertia,
)
from rrr3jax.reproduce.tuned import RESPONSE_LOSS, TUNING_HORIZON, WARM_LOSS


def fmt_time(value: float) -> str:
    """A settling time [s] for the report: `0.4 s`, or never where it is infinite."""
    return "never (outside the band at the end)" if not np.isfinite(value) else f"{value:.3g} s"


def fmt_vec(values, digits: int = 4) -> str:
    """A vector, e.g. (3,) joint angles, as `(v1, v2, v3)` with `digits` significant
    digits."""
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
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 4.2))
    ax = fig.subplots()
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
    return path


def _tuned_rows(designs, results: dict) -> list[str]:
    rows = [
        "| gains | tuned on | Kp [N m/rad] | Kd [N m s/rad] | simulated on (case) | settling "
        "| overshoot | final error | oscillation |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for design in designs:
        names = [design.case.name] + [n for n in results if n.startswith(design.case.name + "_on_")]
        for name in names:
            case, summary = results[name]
            rows.append(
                f"| `{design.case.name}` | {_model_name(design.case.model)} | {design.kp:.4g} "
                f"| {design.kd:.4g} | {_model_name(case.model)} (`{name}`) "
                f"| {fmt_time(summary.settling_time)} | {summary.overshoot_percent:.2g} % "
                f"| {np.max(summary.final_error_percent):.2g} % "
                f"| {'oscillates' if summary.oscillates else 'none'} |"
            )
    return rows


def _model_name(model: dict) -> str:
    if model["kind"] == "paper":
        return f"paper model ({model.get('reading', 'eq31')})"
    return f"full model ({model.get('formulation', 'constrained')})"


def _smooth_settling(t: np.ndarray, q: np.ndarray) -> float:
    """The loss's smooth settling time of a response (deviations q toward the step) [s]."""
    import jax.numpy as jnp

    from rrr3jax.tuning.losses import settling_time

    target = jnp.full(q.shape, STEP)
    band, softness = RESPONSE_LOSS.band, RESPONSE_LOSS.settling_softness
    return float(settling_time(jnp.asarray(t), jnp.asarray(q), target, band, softness))


def tuned_section(designs, results: dict, curves: dict, torques: dict) -> list[str]:
    """Markdown: the tuned gains, their response on every model, and the closed forms.

    `curves`: name -> (t, q) of every case; `torques`: name -> tau (N, 3) [N m]."""
    from rrr3jax.reproduce.cases import case_config, full_cases

    paper_config = case_config(paper_cases()[0])
    rotor = float(paper_config.params.inertia.rotor[0])
    full_inertia = step_inertia(case_config(full_cases()[-1]))
    lines = [
        "## Gains that give the reported response",
        "",
        "Command: `rrr3jax reproduce-paper --out DIR` (this run; the tuning is part of it).",
        "",
        "No PD reaches 0% error against eq. (31)'s gravity torque without a very large Kp,",
        "so the designs below add gravity compensation (`pd_gravity`) and let `rrr3jax.tuning`",
        "adjust one Kp and one Kd for the three joints (`tie_joints`) by L-BFGS through the",
        f"simulated step ({TUNING_HORIZON:g} s, RK4 at 1 ms). Loss: the smooth 2% settling",
        "time matched to 0.4 s, `((T_s / 0.4 s) - 1)^2`, plus overshoot, a small ISE and effort",
        "(`rrr3jax.reproduce.tuned.RESPONSE_LOSS`).",
        "",
    ]
    for design in designs:
        lines.append(
            f"- `{design.case.name}`: {design.case.label}. {design.evaluations} loss-and-gradient "
            f"evaluations, loss {design.initial_loss:.4g} -> {design.loss:.4g}, "
            f"{design.seconds:.1f} s with compilation; the optimizer: {design.message}."
        )
    lines += [
        "",
        "The paper model is tuned from the printed gains (optax L-BFGS, reverse-mode",
        "gradient). The full model is tuned in its task formulation from the paper model's",
        "tuned gains, with the settling term weighted 100 (`WARM_LOSS`): SciPy's L-BFGS-B",
        "calls one compiled function whose two derivatives are forward-mode (`gradient =",
        '"forward"`), which compiles the full model\'s simulation once. Each design is then',
        "simulated on the other models; the measured response (2% band of the step, sampled",
        "every 1 ms, over 2 s):",
        "",
    ]
    lines += _tuned_rows(designs, results)
    pairs = [(d.case.name, f"{d.case.name}_on_constrained") for d in designs]
    for task, constrained in pairs:
        if task in curves and constrained in curves:
            gap = np.max(np.abs(curves[task][1] - curves[constrained][1]))
            lines += [
                "",
                f"The task and constrained formulations of the full model give `{task}`'s",
                f"gains the same response to {gap:.2g} rad (largest difference of q over the 2 s).",
            ]
    kp_paper, kd_paper = critical_gains(rotor)
    kp_full, kd_full = critical_gains(full_inertia)
    inertias = {"tuned_paper": rotor, "tuned_full": full_inertia}
    loops = []
    for design in designs:
        inertia = inertias.get(design.case.name)
        if inertia is None or design.case.name not in curves:
            continue
        zeta = design.kd / (2.0 * np.sqrt(design.kp * inertia))
        smooth = _smooth_settling(*curves[design.case.name])
        measured = results[design.case.name][1].settling_time
        loops.append(
            f"`{design.case.name}` on its own model (I = {inertia:.4g} kg m^2): wn = "
            f"{np.sqrt(design.kp / inertia):.4g} rad/s, damping ratio {zeta:.3g}; smooth "
            f"settling time {smooth:.4g} s against the sampled {fmt_time(measured)}"
        )
    holding = ""
    if "tuned_full" in torques:
        held = np.asarray(torques["tuned_full"])[-1] / WARM_LOSS.torque_scale
        offset = float(WARM_LOSS.effort) * TUNING_HORIZON * float(held @ held)
        holding = (
            f" About {offset:.3g} of `tuned_full`'s loss is the effort of the torque that holds"
            " the links and the platform up at the target (the gravity term of `pd_gravity`,"
            f" {fmt_vec(np.asarray(torques['tuned_full'])[-1], 3)} N m at the end), which no"
            " gain changes."
        )
    lines += [
        "",
        "Why the paper model's gains are slower on the full model: near the home pose the",
        "step `(1, 1, 1)` moves the full model along a direction of its joint-space inertia",
        f"`M_theta` with inertia {full_inertia:.4g} kg m^2 (links, platform and rotors; computed",
        f"from its inverse dynamics at rest), against D_q = {rotor:g} kg m^2 in the paper model.",
        "The same Kp, Kd on more inertia give a slower, less damped loop (the overshoot and",
        "settling of `tuned_paper_on_full`). The critically damped loop that settles (2%) in",
        f"0.4 s, wn = 5.8335 / 0.4 s, Kp = I wn^2, Kd = 2 sqrt(Kp I), has Kp = {kp_paper:.4g},",
        f"Kd = {kd_paper:.4g} for I = D_q and Kp = {kp_full:.4g}, Kd = {kd_full:.4g} for the full",
        "model's inertia. The tuned loops, with the loss's effort and ISE terms choosing",
        "among the gains that settle in 0.4 s:",
        "",
    ]
    lines += [f"- {loop}." for loop in loops]
    lines += [
        "",
        "What remains between the tuned responses and 0.4 s is the difference between the",
        "smooth settling time the loss matches to 0.4 s (its soft band edge) and the sampled",
        "one, and the pull of the effort and ISE terms on the optimum." + holding,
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
            f"- `{name}`: {case.label}, {case.duration:g} s. Figures: {_figure_links(name)}; "
            f"data: [{name}.csv]({name}.csv)"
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
        "   an error: the closed form `q = q_d + Kp^-1 J^T [m_p g; 0]` gives q = "
        f"{fmt_vec(q_ss)} rad",
        "   for Kp = 0.01, which the simulation reaches (table, 'final value'). With the",
        "   printed gains and the printed gravity term, q cannot settle at 0.005.",
        "2. **The gains are too small for 0.4 s on any inertia.** Even with gravity removed,",
        "   a PD `a^-1 qdd = -Kp e - Kd qd` settles (2%) no faster than at critical damping,",
        f"   a = 4 Kp / Kd^2 = {inertia:g} kg^-1 m^-2, where it takes {bound:.3g} s. For D_q = 0.1",
        "   (a = 10) the response is overdamped and settles in "
        f"{fmt_time(eq31.settling_time) if eq31 else '?'}",
        "   (eq. 31). The printed Kp/Kd cannot produce Fig. 4's 0.4 s.",
        "3. **Two routes, two models.** Eq. (32) driven through eq. (34) is not eq. (31):",
        "   (34) maps tau_q to `J D_q^-1 tau_q`, an acceleration, and (32) then divides by D",
        "   again, so the effective inertia becomes `D_q J^-1 D J`. Without gravity it settles",
        f"   in {fmt_time(eq32.settling_time) if eq32 else '?'}, not as eq. (31). Eq. (33) as "
        "printed",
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
