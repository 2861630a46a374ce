"""Identification layer: measured trajectories, CSV in, validated arrays out, and derivatives.

A trajectory is a CSV with a header row and one sample a row: `t`,
`theta1..3` [s, rad], and optionally `thetadot1..3` [rad/s], `thetaddot1..3`
[rad/s^2] and `tau1..3` [N m] (each group whole or absent). The other
columns that `rrr3jax simulate --csv` writes are accepted and ignored, so its
output can be identified directly; any other column is an error. Every
problem raises a one-line `ValueError` naming the file, the row (the line of
the file, the header being row 1) and the column. A problem found in arrays
(by `validate_measurements`, or later by the estimators) is a `DataError`
naming the sample; `DataError.at` names the file and row instead.
"""

from __future__ import annotations

import csv
import difflib
from pathlib import Path
from typing import NamedTuple

import numpy as np

from rrr3jax.io.results import COLUMNS, write_csv

MIN_SAMPLES = 10
MAX_MAGNITUDE = 1e12
"""The largest magnitude a measured value may have, in SI units: beyond any time [s],
angle [rad], rate or torque [N m] of a robot, and far from where squares overflow."""
GROUPS = {name: COLUMNS[name] for name in ("theta", "theta_rate", "theta_accel", "tau")}
"""The measured fields and their CSV columns (`rrr3jax.io.results.COLUMNS`)."""
_UNMEASURED = ("pose", "pose_rate", "platform_wrench", "working_modes")
IGNORED_COLUMNS = (
    *(column for name in _UNMEASURED for column in COLUMNS[name]),
    "energy", "work", "type_i_margin", "type_ii_margin", "assembly_sign", "closure", "status",
)  # fmt: skip
"""Columns of `rrr3jax simulate --csv` (`rrr3jax.io.results.save_csv`) not needed here."""
_KNOWN = ("t", *(c for group in GROUPS.values() for c in group))


class Measurements(NamedTuple):
    """A measured (or simulated) trajectory of one robot, N samples.

    Attributes:
      t: (N,) strictly increasing times [s].
      theta: (N, 3) actuated joint angles [rad] (absolute, as the full model's).
      theta_rate: (N, 3) [rad/s], or None where not measured.
      theta_accel: (N, 3) [rad/s^2], or None where not measured.
      tau: (N, 3) actuator torques [N m], or None where not measured.
    """

    t: np.ndarray
    theta: np.ndarray
    theta_rate: np.ndarray | None = None
    theta_accel: np.ndarray | None = None
    tau: np.ndarray | None = None


class DataError(ValueError):
    """A problem with measured data, at one sample where it has one.

    Its message names the data `source` and, where the problem is at a sample, the
    sample by index (`sample 6`) or, with `csv_rows`, the CSV row (the header being
    row 1, so sample 6 is row 8) and the column.

    Attributes:
      problem: what is wrong, and how to fix it.
      sample: index of the sample at fault, or None for the data as a whole.
      column: the column(s) at fault ("column t", "columns theta1-theta3"), with `sample`.
      source: what the data is called ("<arrays>", a file name).
      csv_rows: whether the sample is named as a CSV row.
    """

    def __init__(
        self,
        problem: str,
        sample: int | None = None,
        column: str | None = None,
        *,
        source: str = "<arrays>",
        csv_rows: bool = False,
    ):
        self.problem, self.sample, self.column = problem, sample, column
        self.source, self.csv_rows = source, csv_rows
        if sample is None:
            message = f"{source}: {problem}"
        else:
            row = f"row {sample + 2}" if csv_rows else f"sample {sample}"
            message = f"{source}: {row}, {column}: {problem}"
        super().__init__(message)

    def at(self, source: str, csv_rows: bool = False) -> DataError:
        """The same problem, named for a reader of the file `source` (its CSV rows with
        `csv_rows`)."""
        return DataError(self.problem, self.sample, self.column, source=source, csv_rows=csv_rows)


def validate_measurements(data: Measurements) -> Measurements:
    """Checks shapes, finiteness and times; returns float64 copies.

    Args:
      data: the trajectory, arrays of any float type.

    Raises:
      DataError: naming the sample and column of the first problem: a wrong shape, a
        value that is not a finite number or beyond `MAX_MAGNITUDE`, times that do not
        increase strictly (unsorted or repeated), or fewer than `MIN_SAMPLES` samples.
    """
    t = np.asarray(data.t, float)
    if t.ndim != 1:
        raise DataError(f"t must be one-dimensional (N,), got shape {t.shape}")
    if t.shape[0] < MIN_SAMPLES:
        raise DataError(
            f"{t.shape[0]} samples are too few to identify from; give at least {MIN_SAMPLES}"
        )
    arrays = {"t": t}
    for field in GROUPS:
        value = getattr(data, field)
        if value is None:
            if field == "theta":
                raise DataError("theta is required (columns theta1, theta2, theta3)")
            arrays[field] = None
            continue
        value = np.asarray(value, float)
        if value.shape != (t.shape[0], 3):
            raise DataError(f"{field} must have shape ({t.shape[0]}, 3) like t, got {value.shape}")
        arrays[field] = value
    for name, value in arrays.items():
        if value is None:
            continue
        table = value.reshape(t.shape[0], -1)
        bad = ~(np.abs(table) <= MAX_MAGNITUDE)  # NaN too
        if np.any(bad):
            index = int(np.argmax(bad.any(1)))
            k = int(np.argmax(bad[index]))
            column = name if value.ndim == 1 else GROUPS[name][k]
            number = float(table[index, k])
            problem = (
                f"{number} is not a finite number"
                if not np.isfinite(number)
                else f"{number:g} is beyond {MAX_MAGNITUDE:g}; give SI units (s, rad, N m)"
            )
            raise DataError(problem, index, f"column {column}")
    steps = np.diff(t)
    if np.any(steps <= 0):
        index = int(np.argmax(steps <= 0)) + 1
        what = "repeats" if steps[index - 1] == 0 else "is before"
        raise DataError(
            f"t = {t[index]:.9g} s {what} the previous time {t[index - 1]:.9g} s; times must "
            "increase strictly (sort the rows and drop repeated ones)",
            index,
            "column t",
        )
    return Measurements(**arrays)


def read_measurements(path: str | Path) -> Measurements:
    """Reads and validates a trajectory CSV (see the module docstring).

    Raises:
      ValueError: for a missing, unknown or repeated column, a partial column
        group, a row with the wrong number of values, a value that is not a
        finite number, unsorted or repeated times, or too few rows.
      FileNotFoundError: if the file does not exist.
    """
    path = Path(path)
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file; the first row must be a header starting t,theta1")
    header = [name.strip() for name in rows[0]]
    for position, name in enumerate(header, start=1):
        if name in _KNOWN or name in IGNORED_COLUMNS:
            if header.count(name) > 1:
                raise ValueError(f"{path}: row 1, column {name}: the column appears twice")
            continue
        close = difflib.get_close_matches(name, _KNOWN, n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ValueError(
            f"{path}: row 1, column {position}: unknown column {name!r}{hint}; the columns are "
            "t, theta1..3 and optionally thetadot1..3, thetaddot1..3, tau1..3"
        )
    required = ("t", *GROUPS["theta"])
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(
            f"{path}: row 1: missing column(s) {', '.join(missing)}; t and theta1..3 are required"
        )
    present = {}
    for field, columns in GROUPS.items():
        have = [c for c in columns if c in header]
        if have and len(have) < 3:
            absent = [c for c in columns if c not in header]
            raise ValueError(
                f"{path}: row 1: missing column(s) {', '.join(absent)}; give all of "
                f"{', '.join(columns)} or none"
            )
        present[field] = bool(have)
    index = {name: header.index(name) for name in header if name in _KNOWN}
    values = np.full((len(rows) - 1, len(_KNOWN)), np.nan)
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(
                f"{path}: row {line} has {len(row)} values but the header has {len(header)} columns"
            )
        for k, name in enumerate(_KNOWN):
            if name not in index:
                continue
            text = row[index[name]].strip()
            try:
                value = float(text)
            except ValueError:
                value = float("nan")
            if not np.isfinite(value):
                raise ValueError(
                    f"{path}: row {line}, column {name}: {text!r} is not a finite number"
                )
            values[line - 2, k] = value

    def group(field):
        if not present[field]:
            return None
        return values[:, [_KNOWN.index(c) for c in GROUPS[field]]]

    data = Measurements(
        t=values[:, 0],
        theta=group("theta"),
        theta_rate=group("theta_rate"),
        theta_accel=group("theta_accel"),
        tau=group("tau"),
    )
    try:
        return validate_measurements(data)
    except DataError as error:
        raise error.at(str(path), csv_rows=True) from None


def write_measurements(path: str | Path, data: Measurements) -> None:
    """Writes a trajectory CSV that `read_measurements` reads back exactly, atomically.

    Columns `t`, `theta1..3` and the groups of `data` that are not None, at 17
    significant digits.
    """
    names, columns = ["t"], [np.asarray(data.t, float)[:, None]]
    for field, group in GROUPS.items():
        value = getattr(data, field)
        if value is not None:
            names.extend(group)
            columns.append(np.asarray(value, float))
    write_csv(path, names, np.concatenate(columns, 1))


def derivatives(
    t: np.ndarray,
    theta: np.ndarray,
    theta_rate: np.ndarray | None = None,
    *,
    method: str = "spline",
    smoothing=0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint rates and accelerations from sampled angles (and rates, where measured).

    Where `theta_rate` is given it is differentiated once for the accelerations;
    otherwise `theta` is differentiated twice.

    Args:
      t: (N,) increasing times [s].
      theta: (N, 3) [rad]; theta_rate: (N, 3) [rad/s] or None.
      method: `"spline"` (SciPy): with `smoothing=0` an interpolating quintic
        spline (noiseless data: errors of order dt^4), otherwise a cubic smoothing
        spline (`scipy.interpolate.make_smoothing_spline`) with penalty `smoothing`
        (one number, or one per joint, e.g. from `discrepancy_smoothing`), chosen
        by generalized cross-validation where `smoothing` is None; or
        `"central"`: second-order central differences (no smoothing).

    Returns:
      `(theta, theta_rate, theta_accel)`, each (N, 3): the (smoothed) angles, rates
      and accelerations at the sample times.

    Raises:
      ValueError: for an unknown method, or where SciPy is missing for "spline".
    """
    t = np.asarray(t, float)
    theta = np.asarray(theta, float)
    if method == "central":
        rate = np.gradient(theta, t, axis=0, edge_order=2) if theta_rate is None else theta_rate
        return theta, np.asarray(rate, float), np.gradient(rate, t, axis=0, edge_order=2)
    if method != "spline":
        raise ValueError(f"unknown derivative method {method!r}: choose 'spline' or 'central'")
    make_interp_spline, make_smoothing_spline = _scipy_splines()
    per_joint = [None] * 3 if smoothing is None else list(np.broadcast_to(smoothing, (3,)))
    exact = smoothing is not None and all(lam == 0 for lam in per_joint)

    def fit(values):
        if exact:
            return make_interp_spline(t, values, k=5, axis=0)
        splines = [make_smoothing_spline(t, values[:, j], lam=per_joint[j]) for j in range(3)]
        return lambda s, nu=0: np.stack([sp(s, nu) for sp in splines], -1)

    if theta_rate is None:
        spline = fit(theta)
        return spline(t), spline(t, 1), spline(t, 2)
    rate_spline = fit(np.asarray(theta_rate, float))
    smoothed = theta if exact else fit(theta)(t)
    return smoothed, rate_spline(t), rate_spline(t, 1)


def _scipy_splines():
    try:
        from scipy.interpolate import make_interp_spline, make_smoothing_spline
    except ImportError:  # scipy is an optional dependency
        raise ValueError(
            "derivative method 'spline' needs SciPy; install scipy or use method='central'"
        ) from None
    return make_interp_spline, make_smoothing_spline


def smoothing_penalties(t: np.ndarray, values: np.ndarray, sigma: float | None = None):
    """Smoothing-spline penalties (3,), one per column of `values` (N, 3), for `derivatives`.

    Worth computing once and reusing on every dataset of the same kind: a fit by
    generalized cross-validation costs about fifty fits with a given penalty.

    With `sigma` None: the penalty generalized cross-validation chooses (found
    again by bisection on log10 of the penalty to the GCV fit's RMS residual,
    since SciPy does not return it). With a noise level `sigma`: the penalty at
    which the RMS residual equals it (Morozov's discrepancy principle; it
    smooths less than GCV, and the accelerations come out noisier).

    Args:
      t: (N,) increasing sample times [s].
      values: (N, 3) the sampled signal (angles [rad] or rates [rad/s]).
      sigma: its noise standard deviation (units of `values`), or None for GCV.
    """
    _, make_smoothing_spline = _scipy_splines()
    t = np.asarray(t, float)
    values = np.asarray(values, float)
    out = np.empty(values.shape[1])
    for j in range(values.shape[1]):
        column = values[:, j]

        def rms(spline, column=column):
            return np.sqrt(np.mean((spline(t) - column) ** 2))

        target = rms(make_smoothing_spline(t, column)) if sigma is None else sigma
        low, high = -30.0, 5.0
        for _ in range(40):
            mid = 0.5 * (low + high)
            below = rms(make_smoothing_spline(t, column, lam=10.0**mid)) < target
            low, high = (mid, high) if below else (low, mid)
        out[j] = 10.0 ** (0.5 * (low + high))
    return out


class Noise(NamedTuple):
    """Standard deviations of white Gaussian measurement noise, per channel (0 for none).

    Attributes:
      theta: joint angle noise [rad].
      theta_rate: joint rate noise [rad/s].
      tau: torque noise [N m].
    """

    theta: float = 0.0
    theta_rate: float = 0.0
    tau: float = 0.0


def add_noise(data: Measurements, noise: Noise, rng: np.random.Generator) -> Measurements:
    """A copy of `data` with independent Gaussian noise added to the measured channels.

    Args:
      data: the trajectory.
      noise: standard deviation of each channel (0: left as it is).
      rng: the NumPy generator the noise is drawn from.
    """

    def noisy(value, std):
        if value is None or std == 0:
            return value
        return value + std * rng.standard_normal(np.shape(value))

    return data._replace(
        theta=noisy(data.theta, noise.theta),
        theta_rate=noisy(data.theta_rate, noise.theta_rate),
        tau=noisy(data.tau, noise.tau),
    )
