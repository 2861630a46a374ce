"""Regenerates `identify_reference.csv`: the robot of `identify_truth.toml` simulated by
the independent SciPy model (`tests/reference_model.py`, DOP853 at rtol = atol = 1e-12).

The actuators track a multi-sine of the joint angles around home with a PD
(kp = 100 N m/rad, kd = 5 N m s/rad: slow enough that RK4 at 1 ms driven by a
cubic interpolation of the 1 kHz torques reproduces the motion to ~1e-9 rad) plus
the torque that holds home against gravity: a smooth torque, from rest at home.
The CSV holds t, theta, thetadot, the exact thetaddot (the model's accelerations
at the samples) and tau, 0.5 s at 1 kHz. Run from the repository root:
`python tests/data/identify_make.py`.
"""

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

import sys  # noqa: E402

sys.path.insert(0, str(HERE.parent))
import reference_model  # noqa: E402

AMPLITUDE = np.array([0.08, 0.06, 0.07])  # [rad] per harmonic
FREQUENCIES = np.array([1.0, 2.5, 4.0])  # [Hz]
PHASES = np.array([[0.0, 1.3, 2.1], [0.7, 2.4, 4.0], [1.9, 0.2, 3.3]])  # (harmonic, joint)
KP, KD = 100.0, 5.0
RAMP = 0.08  # [s]


def main(duration=0.5, rate=1000):
    robot = reference_model.ReferenceRobot.from_toml(HERE / "identify_truth.toml")
    pose, _ = reference_model.read_initial_state(HERE / "identify_truth.toml")
    q0 = reference_model.assemble(robot, pose)
    home = q0[reference_model.THETA].copy()

    def reference(t):
        # The excursion fades in as 1 - exp(-(t / RAMP)^2): the motion starts at rest
        # and every derivative of the torque is continuous (the output error
        # interpolates the sampled torque, and a kink anywhere would show).
        ramp = 1.0 - np.exp(-((t / RAMP) ** 2))
        ramp_rate = 2.0 * t / RAMP**2 * np.exp(-((t / RAMP) ** 2))
        angle = 2 * np.pi * FREQUENCIES[:, None] * t + PHASES
        w = 2 * np.pi * FREQUENCIES[:, None]
        excursion = np.sum(AMPLITUDE * (np.sin(angle) - np.sin(PHASES)), 0)
        rate = np.sum(AMPLITUDE * w * np.cos(angle), 0)
        return home + ramp * excursion, ramp * rate + ramp_rate * excursion

    qd0 = np.zeros(9)

    def joint_accel(tau):
        return reference_model.accelerations(robot, q0, qd0, tau)[0][reference_model.THETA]

    free = joint_accel(np.zeros(3))
    response = np.stack([joint_accel(e) - free for e in np.eye(3)], 1)
    hold = np.linalg.solve(response, -free)

    def torque(t, theta, thetadot):
        value, rate_ = reference(t)
        return hold + KP * (value - theta) + KD * (rate_ - thetadot)

    t = np.arange(round(duration * rate) + 1) / rate
    out = reference_model.simulate(robot, q0, qd0, t, torque)
    tau = np.array(
        [torque(s, th, thd) for s, th, thd in zip(t, out["theta"], out["thetadot"], strict=True)]
    )
    accel = np.array(
        [
            reference_model.accelerations(robot, q, qd, u)[0][reference_model.THETA]
            for q, qd, u in zip(out["q"], out["qd"], tau, strict=True)
        ]
    )
    table = np.concatenate([t[:, None], out["theta"], out["thetadot"], accel, tau], 1)
    header = "t,theta1,theta2,theta3,thetadot1,thetadot2,thetadot3,"
    header += "thetaddot1,thetaddot2,thetaddot3,tau1,tau2,tau3"
    np.savetxt(HERE / "identify_reference.csv", table, delimiter=",", header=header,
               comments="", fmt="%.17g")  # fmt: skip
    print(f"wrote {HERE / 'identify_reference.csv'}: {t.size} samples, max |tau| "
          f"{np.abs(tau).max():.3g} N m, det Jx in [{out['det_jx'].min():.3g}, "
          f"{out['det_jx'].max():.3g}], det Jq in [{out['det_jq'].min():.3g}, "
          f"{out['det_jq'].max():.3g}]")  # fmt: skip


if __name__ == "__main__":
    main()
