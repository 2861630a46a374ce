"""Viz layer: reading a saved result for people: loading (one trajectory or a batch), the events
it went through, its key numbers, the standard figures and a one-page `summary.md`.

A result is an npz of `rrr3jax.io.results.save_npz`: per-sample arrays `(N, ...)` for
one trajectory or `(B, N, ...)` for a batch (told apart by `t.ndim`), and metadata
holding the config as `config_to_dict` wrote it, from which the robot is rebuilt.
`theta` and `pose` are absolute for every model (`load_npz` converts files of format
version 1, where the paper model's were deviations).
"""

from __future__ import annotations

import dataclasses
import functools
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
from matplotlib.figure import Figure

from rrr3jax.controllers import CircleTrajectory, JointSetpoint, JointStep
from rrr3jax.dynamics.base import STATUS_NAMES
from rrr3jax.io.results import config_of, load_npz
from rrr3jax.robots.config import FEEDBACK_KINDS, Config
from rrr3jax.simulation import Trajectory
from rrr3jax.simulation._config import build_model, build_reference
from rrr3jax.simulation.events import Event, find_events
from rrr3jax.simulation.metrics import response_metrics
from rrr3jax.viz.plotting import CHAIN_COLORS

SAMPLE_FIELDS = tuple(name for name in Trajectory._fields if name != "final_state")
"""The per-sample arrays of a result: every `Trajectory` field but the final state."""
_VECTOR_FIELDS = (
    "theta",
    "theta_rate",
    "pose",
    "pose_rate",
    "tau",
    "platform_wrench",
    "working_modes",
)
GRID_LIMIT = 16
"""Elements of a batched result shown together at most (`--grid`)."""
SETTLING_BAND = 0.02
"""The settling band of the summary's metrics, a fraction of the step (2%)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """A saved result.

    Attributes:
      arrays: per-sample arrays, `(N, ...)` or `(B, N, ...)` for a batch.
      metadata: the npz metadata. config: the `Config` rebuilt from it.
      path: the file.
    """

    arrays: dict[str, np.ndarray]
    metadata: dict
    config: Config
    path: Path

    @property
    def batch_size(self) -> int | None:
        """B for a batch, None for one trajectory."""
        t = self.arrays["t"]
        return t.shape[0] if t.ndim == 2 else None

    def element(self, k: int) -> Result:
        """The trajectory `k` of a batch (`k = 0` of a single result is itself)."""
        size = self.batch_size
        if size is None:
            if k != 0:
                raise ValueError(
                    f"{self.path}: element {k} out of range: the file holds one "
                    "trajectory; drop --element"
                )
            return self
        if not 0 <= k < size:
            raise ValueError(
                f"{self.path}: element {k} out of range: the batch has {size} "
                f"elements, 0 to {size - 1}"
            )
        arrays = {name: value[k] for name, value in self.arrays.items()}
        return dataclasses.replace(self, arrays=arrays)


def load_result(path: str | Path) -> Result:
    """Reads a result npz (one trajectory or a batch); `ValueError` if it is not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file; give a result of rrr3jax simulate")
    if not zipfile.is_zipfile(path):  # np.load would give an array (.npy) or a pickle error
        raise ValueError(f"{path}: not an npz archive; give a result of rrr3jax simulate")
    arrays, metadata = load_npz(path)
    t = arrays["t"]
    if t.ndim not in (1, 2) or t.shape[-1] < 1:
        raise ValueError(f"{path}: t has shape {t.shape}; expected (N,) or a batch (B, N)")
    for name in SAMPLE_FIELDS:
        want = t.shape + ((3,) if name in _VECTOR_FIELDS else ())
        if arrays[name].shape != want:
            raise ValueError(
                f"{path}: {name} has shape {arrays[name].shape}, expected {want} "
                f"(t has shape {t.shape}); the file is damaged"
            )
    return Result(arrays, metadata, config_of(metadata, path), path)


def choose_elements(result: Result, element: int | None, grid: bool) -> list[int]:
    """Indices to show: `[element]`, up to `GRID_LIMIT` evenly spread ones for `grid`,
    or `[0]` for a single trajectory. `ValueError` for a batch with neither."""
    size = result.batch_size
    if grid:
        if size is None:
            return [0]
        return sorted(set(np.round(np.linspace(0, size - 1, min(size, GRID_LIMIT))).astype(int)))
    if element is not None:
        result.element(element)  # checks the range
        return [element]
    if size is not None:
        raise ValueError(
            f"{result.path}: a batch of {size} results; pick one with --element K "
            f"(0 to {size - 1}) or show several with --grid"
        )
    return [0]


_response_metrics = jax.jit(response_metrics)


def controller_reference(result: Result) -> tuple[np.ndarray, np.ndarray | None, bool] | None:
    """What the feedback controller of one trajectory tracked, at every saved sample:
    its joint target (N, 3), its pose target (N, 3) (None for a joint set point or
    step) and whether it moves. None without feedback."""
    if result.config.controller.kind not in FEEDBACK_KINDS:
        return None
    config, dtype = result.config, jnp.result_type(float)
    model = build_model(config, dtype)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), config.params)
    # as `Simulation.from_config` builds it, traced once rather than run op by op (seconds)
    reference = jax.jit(lambda p: build_reference(config, model, p, dtype))(params)
    t = jnp.asarray(result.arrays["t"], dtype)
    joints = np.asarray(_reference_at(reference, params, t, "joints"))
    pose = None
    if not isinstance(reference, JointSetpoint | JointStep):
        pose = np.asarray(_reference_at(reference, params, t, "pose"))
    return joints, pose, isinstance(reference, CircleTrajectory)


@functools.partial(jax.jit, static_argnames="space")
def _reference_at(reference, params, t, space: str):
    return jax.vmap(lambda s: getattr(reference, space)(params, s).value)(t)


def summary_numbers(result: Result) -> dict:
    """Key numbers of one trajectory (see `write_summary`); the response to the
    controller target is `rrr3jax.simulation.metrics.response_metrics`."""
    a = result.arrays
    t = np.asarray(a["t"], dtype=float)
    status = np.asarray(a["status"]).astype(int)
    stopped = np.flatnonzero(status != 0)
    tau = np.abs(np.asarray(a["tau"], dtype=float))
    margins = {k: np.asarray(a[f"{k}_margin"], dtype=float) for k in ("type_i", "type_ii")}
    numbers = dict(
        duration=float(t[-1] - t[0]),
        samples=len(t),
        status=STATUS_NAMES.get(int(status[-1]), f"status {status[-1]}"),
        stop_time=float(t[stopped[0]]) if stopped.size else None,
        peak_torque=tau.max(axis=0),
        peak_torque_time=float(t[np.argmax(tau.max(axis=1))]),
        energy_drift=float(np.max(np.abs(a["energy"] - a["energy"][0] - a["work"]))),
        work_scale=float(np.max(np.abs(a["work"]))),
        damped=bool(np.any(np.asarray(result.config.params.inertia.joint_damping) > 0)),
        **{f"min_{k}": (float(m.min()), float(t[m.argmin()])) for k, m in margins.items()},
        max_closure=float(np.max(a["closure"])),
        events=find_events(a),
        response=None,
    )
    reference = controller_reference(result)
    if reference is not None:
        joints, pose, moving = reference
        trajectory = Trajectory(**{k: jnp.asarray(a[k]) for k in SAMPLE_FIELDS}, final_state=None)
        response = _response_metrics(trajectory, jnp.asarray(joints, trajectory.theta.dtype))
        final_pose = np.asarray(a["pose"][-1], dtype=float)
        numbers["response"] = dict(
            {k: float(v) for k, v in response._asdict().items()},
            moving=moving,
            step=float(np.max(np.abs(joints[-1] - a["theta"][0]))),
            joint_error=joints[-1] - np.asarray(a["theta"][-1], dtype=float),
            pose_error=None if pose is None else pose[-1] - final_pose,
            targets=dict(theta=joints, pose=pose),
        )
    return numbers


def _g(x: float) -> str:
    return f"{x:.3g}"


def _error_text(r: dict | None) -> str:
    if r is None:
        return "n/a (no feedback controller, no target)"
    text = f"joints: max |e| = {_g(np.max(np.abs(r['joint_error'])))} rad"
    if (e := r["pose_error"]) is not None:
        text += f"; pose: |e_xy| = {_g(np.hypot(e[0], e[1]))} m, e_phi = {_g(e[2])} rad"
    return text


def _response_text(r: dict | None, duration: float) -> tuple[str, str]:
    if r is None:
        return "n/a (no target)", "n/a"
    if r["moving"]:
        settling = "n/a (a moving reference)"
    elif np.isinf(r["settling_time"]):
        settling = f"not settled within {_g(duration)} s"
    else:
        band = "" if r["step"] > 0 else f" (no step: a band of {SETTLING_BAND:g} rad)"
        settling = f"{_g(r['settling_time'])} s{band}"
    overshoot = "n/a" if np.isnan(r["overshoot"]) else f"{_g(r['overshoot'])} %"
    return settling, f"{overshoot}, IAE {_g(r['iae'])} rad s"


def _rows(n: dict) -> list[tuple[str, str]]:
    stop = f" (from t = {_g(n['stop_time'])} s)" if n["stop_time"] is not None else ""
    damping = "; includes what joint damping dissipated" if n["damped"] else ""
    peaks = ", ".join(_g(v) for v in n["peak_torque"])
    (m1, t1), (m2, t2) = n["min_type_i"], n["min_type_ii"]
    settling, overshoot = _response_text(n["response"], n["duration"])
    return [
        ("status", n["status"] + stop),
        ("final error (controller target)", _error_text(n["response"])),
        (f"settling time ({SETTLING_BAND:.0%} band)", settling),
        ("overshoot, IAE (joints)", overshoot),
        ("peak torque |tau_i|", f"{peaks} N m (largest at t = {_g(n['peak_torque_time'])} s)"),
        (
            "energy drift max |E - E0 - W|",
            f"{_g(n['energy_drift'])} J (max |W| = {_g(n['work_scale'])} J{damping})",
        ),
        ("smallest type I margin", f"{_g(m1)} at t = {_g(t1)} s"),
        ("smallest type II margin", f"{_g(m2)} at t = {_g(t2)} s"),
        ("largest closure error", f"{_g(n['max_closure'])} m"),
        ("events", str(len(n["events"]))),
    ]


def _cells(values) -> str:
    """A markdown table row; `|` inside a cell (as in |e|) escaped."""
    return "| " + " | ".join(str(v).replace("|", r"\|") for v in values) + " |"


def write_summary(path: Path, result: Result, per_element: list, figures: list[Path]) -> None:
    """Writes `summary.md`: the key numbers (`per_element`: pairs of an element index
    and its `summary_numbers`) and events of each element shown.

    The numbers: status at the end (and when the model stopped), final error
    against the controller target (pose or joints, absolute), settling time into a
    2% band of the step, peak torques, the energy balance error, the smallest
    singularity margins, the largest closure error, and the events with times.
    """
    meta, c = result.metadata, result.config
    controller = meta["config"].get("controller", {}).get("kind", "none")
    batch = f"; a batch of {result.batch_size}" if result.batch_size else ""
    lines = [
        f"# Report: {result.path.name}",
        "",
        f"Source `{meta.get('source', '?')}`; model {c.model.kind} "
        f"({c.model.formulation or c.model.reading}); controller {controller}; "
        f"dt {_g(c.simulation.dt)} s, {c.simulation.integrator}{batch}.",
        "",
    ]
    if len(per_element) == 1:
        k, n = per_element[0]
        label = f"element {k}, " if result.batch_size else ""
        lines += [
            f"{label}{_g(n['duration'])} s, {n['samples']} samples.",
            "",
            "| quantity | value |",
            "|---|---|",
        ]
        lines += [_cells(row) for row in _rows(n)]
    else:
        names = [name for name, _ in _rows(per_element[0][1])]
        lines += [_cells(["element", *names]), "|---" * (len(names) + 1) + "|"]
        lines += [_cells([k, *(v for _, v in _rows(n))]) for k, n in per_element]
    lines += ["", "## Events", ""]
    for k, n in per_element:
        label = f"element {k}: " if len(per_element) > 1 else ""
        lines += [f"- {label}t = {e.time:.4g} s: {e.text}" for e in n["events"]]
    if not any(n["events"] for _, n in per_element):
        lines.append("none: no working-mode or assembly-mode change, no stop")
    lines += ["", "## Figures", ""] + [f"- [{p.stem}]({p.name})" for p in figures]
    path.write_text("\n".join(lines) + "\n")


_SERIES = (  # file, field, axis labels per component
    ("joint_angles", "theta", ("theta1 [rad]", "theta2 [rad]", "theta3 [rad]")),
    ("joint_rates", "theta_rate", ("thetadot1 [rad/s]", "thetadot2 [rad/s]", "thetadot3 [rad/s]")),
    ("joint_torques", "tau", ("tau1 [N m]", "tau2 [N m]", "tau3 [N m]")),
    ("platform_wrench", "platform_wrench", ("tau_x fx [N]", "tau_x fy [N]", "tau_x mz [N m]")),
    ("pose", "pose", ("x [m]", "y [m]", "phi [rad]")),
)
_EVENT_COLORS = {"type I": "tab:orange", "type II": "tab:red", "stop": "k"}


def _colors(count: int):
    return [matplotlib.colormaps["viridis"](v) for v in np.linspace(0.0, 0.9, count)]


def _mark_events(ax, events: list[Event]) -> None:
    for e in events:
        ax.axvline(e.time, color=_EVENT_COLORS[e.kind], lw=0.8, ls=":")


def save_report_figures(out_dir: Path, result: Result, per_element: list) -> list[Path]:
    """The standard figures of the elements (overlaid for several) as PNGs in `out_dir`;
    `per_element` as in `write_summary` (for the events and the controller targets)."""
    out_dir = Path(out_dir)
    chosen = [(k, result.element(k).arrays) for k, _ in per_element]
    targets = [(n["response"] or {}).get("targets", {}) for _, n in per_element]
    single = len(chosen) == 1
    colors = _colors(len(chosen))
    events = per_element[0][1]["events"] if single else []
    label = (lambda k: None) if single else (lambda k: f"element {k}")  # noqa: E731
    paths = []

    def save(fig, name):
        fig.tight_layout()
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=100)
        paths.append(path)

    for name, field, ylabels in _SERIES:
        fig = Figure(figsize=(7, 6))
        axes = fig.subplots(3, 1, sharex=True)
        for i, ax in enumerate(axes):
            for j, (k, a) in enumerate(chosen):
                color = CHAIN_COLORS[i] if single else colors[j]
                ax.plot(a["t"], a[field][:, i], color=color, lw=1.2, label=label(k))
                if targets[j].get(field) is not None:
                    ax.plot(
                        a["t"],
                        targets[j][field][:, i],
                        color=color,
                        lw=0.8,
                        ls="--",
                        label="target" if single and i == 0 else None,
                    )
            _mark_events(ax, events)
            ax.set_ylabel(ylabels[i])
            ax.grid(alpha=0.3)
        axes[-1].set_xlabel("t [s]")
        if not single or targets[0].get(field) is not None:
            axes[0].legend(fontsize=7, ncol=4)
        save(fig, name)

    fig = Figure(figsize=(7, 5))
    top, bottom = fig.subplots(2, 1, sharex=True)
    for j, (k, a) in enumerate(chosen):
        color = "tab:blue" if single else colors[j]
        top.plot(a["t"], a["energy"], color=color, label="E = T + V" if single else label(k))
        top.plot(
            a["t"],
            a["energy"][0] + a["work"],
            color=color,
            ls="--",
            label="E0 + W (actuator work)" if single else None,
        )
        bottom.plot(a["t"], a["energy"] - a["energy"][0] - a["work"], color=color)
    top.set_ylabel("energy [J]")
    bottom.set_ylabel("E - E0 - W [J]")
    bottom.set_xlabel("t [s]")
    for ax in (top, bottom):
        _mark_events(ax, events)
        ax.grid(alpha=0.3)
    top.legend(fontsize=7, ncol=2)
    save(fig, "energy")

    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    for j, (_, a) in enumerate(chosen):
        c1, c2 = ("tab:orange", "tab:red") if single else (colors[j], colors[j])
        ax.semilogy(
            a["t"],
            np.maximum(a["type_i_margin"], 1e-16),
            color=c1,
            label="type I (smallest chain)" if single or j == 0 else None,
        )
        ax.semilogy(
            a["t"],
            np.maximum(a["type_ii_margin"], 1e-16),
            color=c2,
            ls="--",
            label="type II" if single or j == 0 else None,
        )
    _mark_events(ax, events)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("singularity margin")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    save(fig, "margins")

    fig = Figure(figsize=(7, 3.5))
    ax = fig.subplots()
    for j, (k, a) in enumerate(chosen):
        ax.semilogy(
            a["t"],
            np.maximum(a["closure"], 1e-18),
            color="k" if single else colors[j],
            label=label(k),
        )
    _mark_events(ax, events)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("closure error [m] (floor 1e-18)")
    ax.grid(alpha=0.3, which="both")
    save(fig, "closure")
    return paths


def write_report(out_dir: Path, result: Result, elements: list[int]) -> list[Path]:
    """The figures and `summary.md` of `elements` of `result` in the folder `out_dir`."""
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        raise ValueError(f"{out_dir}: no such folder; create it first")
    per_element = [(k, summary_numbers(result.element(k))) for k in elements]
    figures = save_report_figures(out_dir, result, per_element)
    summary = out_dir / "summary.md"
    write_summary(summary, result, per_element, figures)
    return [*figures, summary]
