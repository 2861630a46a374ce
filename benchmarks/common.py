"""The scenario every throughput benchmark simulates, and timing helpers.

Scenario (the same for rrr3jax, MuJoCo, NumPy and SciPy): canonical-1 starting
at rest at home, a joint PD without gravity compensation,
`tau = kp (theta_set - theta) - kd thetadot` with `kp = 20 N m/rad`, `kd = 2 N m s/rad`,
stepping to the joint angles of the pose `home + s (0.05 m, 0.03 m, 0.1 rad)`, over
1 s with RK4 at dt = 1e-3 s, the torque evaluated at every RK4 stage (continuous
control; MuJoCo's actuators are evaluated at every stage too). Robot b of a batch
of B has `s = 0.5 + 0.5 b / max(B - 1, 1)`, so robots differ; the accuracy runs
and the gradients use the robot of a batch of one, `s = 0.5`. The robot sags under
gravity (0.16 rad at most) and keeps a type I margin above 0.94 and a type II margin
above 0.95: the fast formulation runs through.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).resolve().parent / "results"

KP = 20.0  # [N m / rad]
KD = 2.0  # [N m s / rad]
STEP = (0.05, 0.03, 0.1)  # set point offset from home, (x, y, phi) [m, m, rad]
DT = 1e-3  # [s]
HORIZON = 1.0  # [s]
NUM_STEPS = int(round(HORIZON / DT))
REFERENCE_DT = 1e-4  # [s], the reference solution (ConstrainedModel, RK4, float64)
ROBOT = "canonical-1"  # the packaged robot every benchmark simulates (`rrr3jax.robots`)


def step_scales(batch: int) -> np.ndarray:
    """Set-point scale `s` (B,) of each robot of a batch (see the module docstring)."""
    return 0.5 + 0.5 * np.arange(batch) / max(batch - 1, 1)


def set_point_poses(home: np.ndarray, batch: int) -> np.ndarray:
    """(B, 3) set-point poses of a batch."""
    return np.asarray(home)[None] + step_scales(batch)[:, None] * np.asarray(STEP)[None]


def load_average() -> list[float]:
    """The 1, 5 and 15 minute load averages of the machine."""
    return [round(v, 2) for v in os.getloadavg()]


def machine() -> dict:
    """What the numbers were measured on."""
    import jax
    import mujoco
    import scipy

    return dict(
        cpus=os.cpu_count(),
        affinity=len(os.sched_getaffinity(0)),
        python=sys.version.split()[0],
        jax=jax.__version__,
        mujoco=mujoco.__version__,
        numpy=np.__version__,
        scipy=scipy.__version__,
        processor=platform.processor() or platform.machine(),
        load_average=load_average(),
    )


def provenance() -> dict:
    """The code and the time a result was measured at: `commit` (short hash of the
    checkout's HEAD, with `+modified` when tracked files outside `benchmarks/results`
    differ from it; None outside a git checkout) and `date` (UTC, ISO 8601)."""
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    git = ["git", "-C", str(REPO)]
    try:
        commit = subprocess.run(
            git + ["rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        changed = subprocess.run(
            git
            + ["status", "--porcelain", "--untracked-files=no", "--", ".", ":!benchmarks/results"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return dict(commit=None, date=date)
    return dict(commit=commit + ("+modified" if changed else ""), date=date)


def cpu_seconds() -> float:
    """User plus system CPU time of this process and its threads [s]."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def measure(run: Callable[[], object], repeats: int, warmup: int = 1) -> dict:
    """Median wall time of `run()` over `repeats` calls after `warmup` calls.

    `run` must block until its work is done (call `block_until_ready` inside).
    Also returns the CPU time per wall second (2 on a busy 2-core machine).
    """
    for _ in range(warmup):
        run()
    walls, cpus = [], []
    for _ in range(repeats):
        cpu0, wall0 = cpu_seconds(), time.perf_counter()
        run()
        wall = time.perf_counter() - wall0
        walls.append(wall)
        cpus.append((cpu_seconds() - cpu0) / wall)
    return dict(
        median_s=statistics.median(walls),
        min_s=min(walls),
        times_s=[round(w, 6) for w in walls],
        cpu_per_wall=round(statistics.median(cpus), 3),
    )


def alternated(calls: dict[str, Callable[[], object]], rounds: int) -> dict:
    """Each of `calls` (blocking) once to warm, then `rounds` rounds calling each in turn:
    per call, the median and fastest wall time and the median CPU time [s]. Alternating
    spreads the machine's drift over all of them alike."""
    walls, cpus = {key: [] for key in calls}, {key: [] for key in calls}
    for call in calls.values():
        call()
    for _ in range(rounds):
        for key, call in calls.items():
            cpu0, wall0 = cpu_seconds(), time.perf_counter()
            call()
            walls[key].append(time.perf_counter() - wall0)
            cpus[key].append(cpu_seconds() - cpu0)
    return {
        key: dict(
            median_s=statistics.median(walls[key]),
            fastest_s=min(walls[key]),
            cpu_median_s=statistics.median(cpus[key]),
            times_s=[round(w, 6) for w in walls[key]],
        )
        for key in calls
    }


def throughput(batch: int, wall: float, num_steps: int = NUM_STEPS, dt: float = DT) -> dict:
    """Robot-steps per second and robot-seconds simulated per wall second."""
    return dict(
        robot_steps_per_s=batch * num_steps / wall,
        robot_s_per_wall_s=batch * num_steps * dt / wall,
    )


def write_json(name: str, payload: dict, folder: Path = RESULTS) -> Path:
    """Writes `folder/name.json` (pretty-printed)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    path.write_text(json.dumps(payload, indent=1, default=_plain) + "\n")
    return path


def _plain(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value)}")
