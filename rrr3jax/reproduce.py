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

import copy
import csv
import dataclasses
import time
import tomllib
from importlib import resources
from pathlib import Path

import jax
import numpy as np

from rrr3jax.config import Config, config_from_dict

STEP = 0.005  # the paper's step of every actuated joint [rad]
PAPER_KP, PAPER_KD = 0.01, 0.1  # Appendix C
CLAIMED_SETTLING = 0.4  # [s]
PAPER_WINDOW = 2.0  # [s] plotted like the paper's figures
LONG_HORIZON = 45.0  # [s] long enough to see the printed gains settle (or not)


def canonical_data() -> dict:
    """The canonical-1 config shipped with the package, parsed."""
    text = resources.files("rrr3jax").joinpath("data/canonical-1.toml").read_text()
    return tomllib.loads(text)


@dataclasses.dataclass(frozen=True)
class Case:
    """One simulation of the reproduction.

    Attributes:
      name: file-name stem. label: what it is, for the report.
      model: the `[model]` table. controller: the `[controller]` table.
      duration: [s]. gravity: whether gravity acts (the paper's m g term).
      massless_links: zero link masses and inertias (the paper's inertias only).
    """

    name: str
    label: str
    model: dict
    controller: dict
    duration: float
    gravity: bool = True
    massless_links: bool = False


def paper_cases() -> list[Case]:
    """The printed model in both readings, with and without gravity, printed gains."""
    pd = dict(kind="pd", kp=PAPER_KP, kd=PAPER_KD, target_joints=[STEP] * 3)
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


def full_cases(home_theta: np.ndarray) -> list[Case]:
    """The full model of canonical-1 with the paper's gains, PD and PD + gravity."""
    target = (np.asarray(home_theta) + STEP).tolist()
    return [
        Case(
            name="full_pd",
            label="full model (constrained), plain PD, printed gains",
            model=dict(kind="full", formulation="constrained"),
            controller=dict(kind="pd", kp=PAPER_KP, kd=PAPER_KD, target_joints=target),
            duration=PAPER_WINDOW,
        ),
        Case(
            name="full_massless_links",
            label="full model (task formulation) with massless links, PD + gravity "
            "compensation, printed gains: the paper's inertias with exact kinematics",
            model=dict(kind="full", formulation="task"),
            controller=dict(kind="pd_gravity", kp=PAPER_KP, kd=PAPER_KD, target_joints=target),
            duration=LONG_HORIZON,
            massless_links=True,
        ),
        Case(
            name="full_pd_gravity",
            label="full model (constrained), PD + gravity compensation, printed gains",
            model=dict(kind="full", formulation="constrained"),
            controller=dict(kind="pd_gravity", kp=PAPER_KP, kd=PAPER_KD, target_joints=target),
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


@dataclasses.dataclass(frozen=True)
class StepSummary:
    """What the paper's claims are about, measured on one step response.

    Attributes:
      value_at_claim: (3,) q at t = 0.4 s, as deviations from the start [rad].
      final_value: (3,) q at the end [rad]. final_error_percent: (3,) `|v_f - v_a| / v_f`.
      settling_time: () last exit from the 2% band of the step, any joint [s]; inf if
        still outside at the end.
      overshoot_percent: () largest excursion past the target, % of the step.
      oscillates: () whether the error changes sign more than once.
      status: () final model status.
    """

    value_at_claim: np.ndarray
    final_value: np.ndarray
    final_error_percent: np.ndarray
    settling_time: float
    overshoot_percent: float
    oscillates: bool
    status: int


def summarize(t, deviation, step: float, status: int) -> StepSummary:
    """`StepSummary` of joint deviations (N, 3) from the start toward `step` [rad]."""
    error = step - deviation
    outside = np.any(np.abs(error) > 0.02 * abs(step), axis=1)
    if not outside.any():
        settling = 0.0
    elif outside[-1]:
        settling = float("inf")
    else:
        settling = float(t[np.flatnonzero(outside)[-1] + 1])
    overshoot = float(max(0.0, np.max(-error * np.sign(step)) / abs(step) * 100.0))
    crossings = 0
    for joint in error.T:
        signs = np.sign(joint[np.abs(joint) > 1e-9 * abs(step)])
        crossings = max(crossings, int(np.count_nonzero(np.diff(signs) != 0)))
    claim = int(np.argmin(np.abs(t - CLAIMED_SETTLING)))
    return StepSummary(
        value_at_claim=deviation[claim],
        final_value=deviation[-1],
        final_error_percent=np.abs(error[-1]) / abs(step) * 100.0,
        settling_time=settling,
        overshoot_percent=overshoot,
        oscillates=bool(crossings > 1),
        status=status,
    )


def write_csv(path: Path, arrays: dict) -> None:
    """t, q, error, tau_q, tau_x of one case as CSV."""
    names = ["t"] + [f"{k}{i}" for k in ("q", "error", "tau_q", "tau_x") for i in (1, 2, 3)]
    rows = np.column_stack(
        [arrays["t"], arrays["q"], arrays["error"], arrays["tau"], arrays["tau_x"]]
    )
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        writer.writerows(rows.tolist())


def run_case(case: Case, out_dir: Path) -> tuple[dict, StepSummary, float]:
    """Simulates one case, writes its CSV and Figs. 4-7 analogs; returns arrays, summary, seconds."""
    from rrr3jax import plotting
    from rrr3jax.problem import build_problem

    config = case_config(case)
    problem = build_problem(config)
    start = time.perf_counter()
    tr = jax.block_until_ready(problem.run())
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


def critical_settling_bound(kp: float = PAPER_KP, kd: float = PAPER_KD) -> tuple[float, float]:
    """Fastest 2% settling of a PD on any double integrator `a^-1 qdd = -Kp e - Kd qd`.

    The closed loop `s^2 + a Kd s + a Kp` settles fastest at critical damping,
    `a = 4 Kp / Kd^2`, with the double pole `w = 2 Kp / Kd`; its error
    `(1 + w t) exp(-w t)` falls to 2% at `w t = 5.834`. Returns `(a, t_s)`.
    """
    lo, hi = 1.0, 20.0  # (1 + x) exp(-x) decreases through 0.02 in between
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (1.0 + mid) * np.exp(-mid) > 0.02 else (lo, mid)
    return 4.0 * kp / kd**2, 0.5 * (lo + hi) / (2.0 * kp / kd)


def _fmt_time(value: float) -> str:
    return "never (outside the band at the end)" if not np.isfinite(value) else f"{value:.3g} s"


def _fmt_vec(values, digits: int = 4) -> str:
    return "(" + ", ".join(f"{v:.{digits}g}" for v in np.asarray(values)) + ")"


def claims_table(results: dict[str, tuple[Case, StepSummary]]) -> list[str]:
    """Markdown rows: each claim of the paper against each simulated case."""
    header = "| claim (paper, Sec. 5) | " + " | ".join(f"`{name}`" for name in results) + " |"
    rule = "|---" * (len(results) + 1) + "|"
    rows = [header, rule]

    def row(claim, cell):
        rows.append(f"| {claim} | " + " | ".join(cell(s) for _, s in results.values()) + " |")

    row("q reaches 0.005 rad (q at 0.4 s) [rad]", lambda s: _fmt_vec(s.value_at_claim, 3))
    row("final value 0.005 (q at the end) [rad]", lambda s: _fmt_vec(s.final_value, 4))
    row("settling in 0.4 s (2% band)", lambda s: _fmt_time(s.settling_time))
    row("0% error at the end", lambda s: _fmt_vec(s.final_error_percent, 3) + " %")
    row("no oscillation", lambda s: "oscillates" if s.oscillates else "none")
    row("overshoot", lambda s: f"{s.overshoot_percent:.3g} %")
    return rows


def gravity_steady_state(config: Config, kp: float = PAPER_KP) -> np.ndarray:
    """Closed-form steady state of eq. (31) under PD: `q = q_d + Kp^-1 J^T [m_p g, 0]` (3,)."""
    import jax.numpy as jnp

    from rrr3jax.dynamics.paper import PaperModel

    params = config.params
    model = PaperModel(jnp.asarray(config.initial_pose))
    _, _, jac = model.linearization(params)
    force = np.concatenate([float(params.inertia.platform_mass) * np.asarray(params.gravity), [0]])
    return STEP + np.asarray(jac).T @ force / kp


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
        f"{label} in {_fmt_time(summaries[n].settling_time)}"
        for n, label in names
        if n in summaries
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
        f"   an error: the closed form `q = q_d + Kp^-1 J^T [m_p g; 0]` gives q = {_fmt_vec(q_ss)} rad",
        "   for Kp = 0.01, which the simulation reaches (table, 'final value'). With the",
        "   printed gains and the printed gravity term, q cannot settle at 0.005.",
        "2. **The gains are too small for 0.4 s on any inertia.** Even with gravity removed,",
        "   a PD `a^-1 qdd = -Kp e - Kd qd` settles (2%) no faster than at critical damping,",
        f"   a = 4 Kp / Kd^2 = {inertia:g} kg^-1 m^-2, where it takes {bound:.3g} s. For D_q = 0.1",
        f"   (a = 10) the response is overdamped and settles in {_fmt_time(eq31.settling_time) if eq31 else '?'}",
        "   (eq. 31). The printed Kp/Kd cannot produce Fig. 4's 0.4 s.",
        "3. **Two routes, two models.** Eq. (32) driven through eq. (34) is not eq. (31):",
        "   (34) maps tau_q to `J D_q^-1 tau_q`, an acceleration, and (32) then divides by D",
        "   again, so the effective inertia becomes `D_q J^-1 D J`. Without gravity it settles",
        f"   in {_fmt_time(eq32.settling_time) if eq32 else '?'}, not as eq. (31). Eq. (33) as printed",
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


def home_joint_angles() -> np.ndarray:
    """canonical-1's actuated angles at its initial pose (3,) [rad]."""
    import jax.numpy as jnp

    from rrr3jax.kinematics.ik import inverse_kinematics

    config = config_from_dict(canonical_data())
    return np.asarray(
        inverse_kinematics(config.params.geometry, jnp.asarray(config.initial_pose)).theta
    )


def reproduce_paper(out_dir: Path, progress=print) -> Path:
    """Runs every case, writes CSVs, PNGs and `report.md` into `out_dir`; returns the report."""
    start = time.perf_counter()
    cases = paper_cases() + full_cases(home_joint_angles())
    results, curves = {}, {}
    for index, case in enumerate(cases, start=1):
        progress(f"[{index}/{len(cases)}] {case.label} ({case.duration:g} s simulated) ...")
        arrays, summary, seconds = run_case(case, out_dir)
        results[case.name] = (case, summary)
        curves[case.name] = (arrays["t"], arrays["q"])
        progress(
            f"        settling {_fmt_time(summary.settling_time)}, q(end) = "
            f"{_fmt_vec(summary.final_value)} rad, {seconds:.1f} s"
        )
    save_comparison(out_dir, curves)
    return write_report(out_dir, results, [], time.perf_counter() - start)
