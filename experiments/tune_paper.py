"""Tune the paper's model to the response the paper reports, by gradient descent.

    python experiments/tune_paper.py --out results/tune_paper

The paper (Section 5, Figs. 4-5) steps every actuated joint by q_d = 0.005 rad
and reports settling in 0.4 s, 0% error and no oscillation with the gains of
Appendix C, Kp = 0.01 I, Kd = 0.1 I. Here: the paper's model (eq. 31 reading,
D_q = 0.1 kg m^2, m_p = 0.3 kg, constant Jacobians at canonical-1's home) under

1. the printed gains with the paper's PD (Fig. 3): gravity's joint torque
   `J^T m_p g` (up to 0.76 N m) against `Kp q_d = 5e-5 N m` leaves the robot
   falling, an error of radians instead of 0%;
2. PD + gravity compensation, `Kp`, `Kd` (one each, as the paper's `K I`) tuned
   from the printed gains; compared with the closed form of the linear loop
   `D_q qddot = -Kp e - Kd qdot` critically damped with a 2% settling time of
   0.4 s: `wn = 5.83 / 0.4`, `Kp = D_q wn^2`, `Kd = 2 sqrt(Kp D_q)`;
3. the paper's PD without compensation and a large `Kp`: 0% error (to the 2%
   band) needs `Kp >= |J^T m_p g|_max / (0.02 q_d)`; tuned with a soft limit of
   100 N m on the torque (and dt = 1e-4 s for the stiff loop).

The loss of 2 and 3: `((T_s / 0.4 s) - 1)^2` (smooth 2% settling time) +
1e4 x overshoot (mean square beyond the target, in steps) + a small ISE (so the
loss has a slope where the response never reaches the band), plus 0.01 x effort
in 2 (it picks the least torque among the responses that settle in 0.4 s) and
100 x the soft torque limit in 3. Writes `responses.png`, `loss_history.png`
and `summary.md`.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rrr3jax import robots  # noqa: E402
from rrr3jax.controllers import Gains  # noqa: E402
from rrr3jax.robots.config import config_from_dict, config_to_dict  # noqa: E402
from rrr3jax.simulation import Simulation  # noqa: E402
from rrr3jax.simulation.metrics import response_metrics  # noqa: E402
from rrr3jax.tuning import TuneOptions, evaluate, format_iteration, tune  # noqa: E402
from rrr3jax.tuning.losses import Loss  # noqa: E402
from rrr3jax.viz.plotting import save_loss_histories  # noqa: E402

STEP = 0.005  # [rad] the paper's joint step
SETTLING = 0.4  # [s] the paper's settling time
PRINTED = (0.01, 0.1)  # Appendix C: Kp [N m / rad], Kd [N m s / rad]
DURATION = 0.8  # [s]


def paper_simulation(controller: str, kp: float, kd: float, dt: float, save_every: int):
    """canonical-1 in the paper's model (eq. 31) stepping every joint by `STEP`."""
    data = config_to_dict(robots.load("canonical-1"))
    data["model"] = {"kind": "paper", "reading": "eq31"}
    data["controller"] = dict(kind=controller, kp=kp, kd=kd, joint_step=STEP)
    data["simulation"] = dict(duration=DURATION, dt=dt, save_every=save_every, integrator="rk4")
    return Simulation.from_config(config_from_dict(data), jnp.float64)


def closed_form(rotor: float, settling: float) -> tuple[float, float]:
    """Critically damped gains of `D_q qddot = -Kp e - Kd qdot` settling (2%) in `settling`."""
    wn = 5.8335 / settling  # (1 + x) exp(-x) = 0.02 at x = 5.8335
    kp = rotor * wn**2
    return kp, 2.0 * np.sqrt(kp * rotor)


def response(sim, loss, gains) -> dict:
    trajectories, terms = evaluate(sim.replace(gains=gains), loss)
    one = jax.tree_util.tree_map(lambda a: a[0], trajectories)
    metrics = response_metrics(one, sim.reference.theta)
    return dict(
        t=np.asarray(one.t),
        q=np.asarray(one.theta - one.theta[0]),
        tau=np.asarray(one.tau),
        metrics={k: float(v) for k, v in metrics._asdict().items()},
        loss=float(loss.total(terms)[0]),
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()

    compensated = paper_simulation("pd_gravity", *PRINTED, dt=1e-3, save_every=5)
    plain = paper_simulation("pd", *PRINTED, dt=1e-4, save_every=50)
    rotor = float(compensated.params.inertia.rotor[0])
    _, _, jac = compensated.model.linearization(compensated.params)
    gravity_torque = np.asarray(
        jac.T
        @ jnp.concatenate(
            [compensated.params.inertia.platform_mass * compensated.params.gravity, jnp.zeros(1)]
        )
    )
    kp_min_plain = float(np.max(np.abs(gravity_torque)) / (0.02 * STEP))
    kp_cf, kd_cf = closed_form(rotor, SETTLING)

    shape = dict(settling=1.0, overshoot=1e4, ise=1e-3, status=10.0, error_scale=STEP)
    loss_gc = Loss(**shape, effort=0.01, torque_scale=0.1, settling_target=SETTLING)
    loss_pd = Loss(**shape, torque_limit=100.0, limit=100.0, settling_target=SETTLING)

    print("tuning PD + gravity compensation from the printed gains")
    options = TuneOptions(optimizer="lbfgs", iterations=100, tie_joints=True)
    log = lambda record: print(format_iteration(record))  # noqa: E731
    tuned_gc = tune(compensated, loss_gc, options=options, callback=log)
    print("tuning the plain PD (large Kp) from Kp = 1e3, Kd = 1e2")
    plain_start = plain.replace(gains=Gains(jnp.full(3, 1e3), jnp.full(3, 1e2)))
    tuned_pd = tune(plain_start, loss_pd, options=options, callback=log)

    printed = Gains(jnp.full(3, PRINTED[0]), jnp.full(3, PRINTED[1]))
    cases = {
        "printed gains, PD (paper)": (plain, loss_pd, printed),
        "closed form, PD + gravity comp.": (
            compensated, loss_gc, Gains(jnp.full(3, kp_cf), jnp.full(3, kd_cf)),
        ),
        "tuned, PD + gravity comp.": (compensated, loss_gc, tuned_gc.gains),
        "tuned, PD large Kp": (plain, loss_pd, tuned_pd.gains),
    }  # fmt: skip
    results = {name: response(*case) for name, case in cases.items()}

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5))
    for ax, (name, r) in zip(axes.flat, results.items(), strict=True):
        for j in range(3):
            ax.plot(r["t"], r["q"][:, j], label=f"q{j + 1}")
        ax.axhline(STEP, color="k", lw=0.8, ls="--")
        ax.axhspan(0.98 * STEP, 1.02 * STEP, color="0.85")
        ax.axvline(SETTLING, color="r", lw=0.8, ls=":")
        if name.startswith("printed"):
            ax.set_yscale("symlog", linthresh=0.01)
        else:
            ax.set_ylim(-0.0005, 0.0065)
        m = r["metrics"]
        ax.set_title(
            f"{name}\nTs {m['settling_time']:.3g} s, overshoot {m['overshoot']:.2g}%, "
            f"error {m['steady_state_error']:.2g} rad", fontsize=9,
        )  # fmt: skip
        ax.set_xlabel("t [s]")
        ax.set_ylabel("q [rad]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "responses.png", dpi=110)
    plt.close(fig)

    save_loss_histories(
        args.out / "loss_history.png",
        {"PD + gravity comp.": tuned_gc.history, "PD large Kp": tuned_pd.history},
        x="evaluations",
        xlabel="loss-and-gradient evaluations",
    )

    rows = []
    for name, r in results.items():
        kp, kd = (np.asarray(g) for g in cases[name][2])
        m = r["metrics"]
        rows.append(
            f"| {name} | {kp[0]:.4g} | {kd[0]:.4g} | {m['settling_time']:.3g} "
            f"| {m['overshoot']:.2g} | {m['steady_state_error']:.2g} | {m['peak_torque']:.3g} "
            f"| {r['loss']:.4g} |"
        )
    zeta = lambda kp, kd: kd / (2 * np.sqrt(kp * rotor))  # noqa: E731
    gc = (np.asarray(tuned_gc.gains.kp)[0], np.asarray(tuned_gc.gains.kd)[0])
    pd = (np.asarray(tuned_pd.gains.kp)[0], np.asarray(tuned_pd.gains.kd)[0])
    peak = {name: r["metrics"]["peak_torque"] for name, r in results.items()}
    printed_error = results["printed gains, PD (paper)"]["metrics"]["steady_state_error"]
    header = (
        "| case | Kp [N m/rad] | Kd [N m s/rad] | settling 2% [s] | overshoot [%] "
        "| final error [rad] | peak torque [N m] | loss |"
    )
    summary = "\n".join(
        [
            "# Tuning the paper's model to the paper's response",
            "",
            f"canonical-1, paper model (eq. 31), D_q = {rotor:g} kg m^2, m_p = 0.3 kg, step",
            f"q_d = {STEP} rad on every joint, RK4, {DURATION} s. Gravity's joint torque",
            f"J^T m_p g = {np.array2string(gravity_torque, precision=4)} N m; the printed",
            f"Kp q_d = {PRINTED[0] * STEP:.1g} N m.",
            "",
            header,
            "|---|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Settling time, overshoot and error from `rrr3jax.simulation.metrics` on the saved",
            "samples (`inf`: never settles). The loss column is each case's own loss: design",
            "2's for the compensated rows, design 3's for the plain-PD rows. The plain PD's",
            "overshoot is its gravity offset beyond the target.",
            "",
            "- The printed gains cannot give the reported response in this model: the error",
            f"  after {DURATION} s is {printed_error:.3g} rad (the robot falls).",
            "- PD + gravity compensation, tuned from the printed gains by L-BFGS:",
            f"  Kp = {gc[0]:.4g}, Kd = {gc[1]:.4g} (damping ratio {zeta(*gc):.3f}) in",
            f"  {len(tuned_gc.history) - 1} iterations, {tuned_gc.evaluations} loss-and-gradient",
            f"  evaluations; loss {tuned_gc.initial_loss:.4g} -> {tuned_gc.loss:.4g}. The closed",
            f"  form (critical damping, Ts = 5.83 / wn = {SETTLING} s) is Kp = {kp_cf:.4g},",
            f"  Kd = {kd_cf:.4g}. Both settle in about {SETTLING} s without overshoot, with losses",
            "  within 0.1%: the loss is nearly flat along the curve of gains that settle in",
            f"  {SETTLING} s without overshoot, and its small effort and ISE terms pick a point",
            f"  on it (tuned / closed form: Kp {gc[0] / kp_cf:.3f}, Kd {gc[1] / kd_cf:.3f}).",
            "  (The smooth settling time itself reads the critically damped response 0.4%",
            "  late at 1 ms samples.)",
            "- The paper's PD without compensation reaches 0% error (inside the 2% band) only",
            f"  with Kp >= {kp_min_plain:.3g} N m/rad. Tuned from Kp = 1e3, Kd = 1e2 (one gain for",
            f"  all joints): Kp = {pd[0]:.4g}, Kd = {pd[1]:.4g} (damping ratio {zeta(*pd):.3g},",
            f"  overdamped to settle in about {SETTLING} s) in",
            f"  {len(tuned_pd.history) - 1} iterations, {tuned_pd.evaluations} evaluations;",
            f"  the step then takes a peak torque of {peak['tuned, PD large Kp']:.3g} N m against",
            f"  {peak['tuned, PD + gravity comp.']:.3g} N m",
            "  with compensation. From the printed gains this loss has a poor local minimum",
            "  (a huge Kd that holds the robot where it starts).",
            "",
            f"Wall time {time.perf_counter() - start:.0f} s, compilation included (tuning steps:",
            f"{tuned_gc.compile_seconds:.1f} s and {tuned_pd.compile_seconds:.1f} s).",
            "",
        ]
    )
    (args.out / "summary.md").write_text(summary)
    print(summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
