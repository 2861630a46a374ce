"""Reproduction layer: gains found by gradient tuning that give the response the paper reports.

The paper's reported response (settling in 0.4 s, 0% error, no oscillation)
is the target; gravity compensation is added (no PD without it can reach 0%
error against the gravity torque of eq. 31), and `rrr3jax.tuning` adjusts one
Kp and one Kd shared by the joints with L-BFGS through the whole simulated
step response: the paper model from the printed gains (optax L-BFGS, reverse
mode), the full model in its task formulation warm-started from the paper
model's tuned gains (SciPy's L-BFGS-B on one compiled function, the two
derivatives in forward mode: this compiles the full model's simulation once).
"""

from __future__ import annotations

import copy
import dataclasses
import time

from rrr3jax.reproduce.cases import Case, canonical_data
from rrr3jax.reproduce.claims import CLAIMED_SETTLING, PAPER_KD, PAPER_KP, STEP
from rrr3jax.robots.config import config_from_dict
from rrr3jax.simulation import Simulation
from rrr3jax.tuning.losses import Loss

TUNING_HORIZON = 0.8  # [s] twice the claimed settling time
TUNING_SAVE_EVERY = 1  # every 1 ms step: the smooth settling time's floor is one sample
RESPONSE_LOSS = Loss(
    settling=1.0,
    settling_target=CLAIMED_SETTLING,
    overshoot=1e4,
    ise=1e-3,
    effort=0.01,
    status=10.0,
    error_scale=STEP,
    torque_scale=0.1,
)
"""`((T_s / 0.4 s) - 1)^2` + overshoot + small ISE and effort (the least torque
among the responses that settle in 0.4 s) + a penalty on a failed status."""

WARM_LOSS = dataclasses.replace(RESPONSE_LOSS, settling=100.0)
"""`RESPONSE_LOSS` with the settling term weighted 100: for a start near the answer.
It pins the settling time at 0.4 s against the effort term, and a step to gains
too slow for the tuning horizon (where the settling term is flat at its largest,
about 1) raises the loss instead of trading the start's overshoot for it."""


@dataclasses.dataclass(frozen=True)
class Tuned:
    """A tuned design: the case to simulate and what the tuner reported."""

    case: Case
    kp: float
    kd: float
    evaluations: int
    initial_loss: float
    loss: float
    message: str = ""
    seconds: float = 0.0


def _tuning_simulation(model: dict, start: tuple[float, float]):
    data = copy.deepcopy(canonical_data())
    data["model"] = dict(model)
    data["controller"] = dict(kind="pd_gravity", kp=start[0], kd=start[1], joint_step=STEP)
    data["simulation"] = dict(
        duration=TUNING_HORIZON,
        dt=1e-3,
        integrator="rk4",
        save_every=TUNING_SAVE_EVERY,
    )
    return Simulation.from_config(config_from_dict(data, source="canonical-1 (tuning)"))


def tune_design(
    name: str,
    label: str,
    model: dict,
    duration: float,
    start: tuple[float, float] = (PAPER_KP, PAPER_KD),
    iterations: int = 60,
    loss: Loss = RESPONSE_LOSS,
    optimizer: str = "lbfgs",
    gradient: str = "reverse",
) -> Tuned:
    """Tunes Kp, Kd of PD + gravity compensation for the reported response, from `start`
    (`rrr3jax.tuning.tune` with `tie_joints`, the given loss, optimizer and gradient)."""
    from rrr3jax.tuning import TuneOptions, tune

    begin = time.perf_counter()
    options = TuneOptions(
        optimizer=optimizer, iterations=iterations, tie_joints=True, gradient=gradient
    )
    result = tune(_tuning_simulation(model, start), loss, options=options)
    kp, kd = float(result.gains.kp[0]), float(result.gains.kd[0])
    case = Case(
        name=name,
        label=f"{label}, gains tuned by gradient (Kp = {kp:.4g}, Kd = {kd:.4g})",
        model=model,
        controller=dict(kind="pd_gravity", kp=kp, kd=kd, joint_step=STEP),
        duration=duration,
        save_every=1,
    )
    return Tuned(
        case,
        kp,
        kd,
        result.evaluations,
        result.initial_loss,
        result.loss,
        result.message,
        time.perf_counter() - begin,
    )
