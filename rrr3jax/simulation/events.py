"""Simulation layer: events along a saved trajectory: working-mode and assembly-mode changes,
the stop."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rrr3jax.dynamics.base import STATUS_NAMES


class Event(NamedTuple):
    """Something that happened between two saved samples.

    Attributes:
      index: the first sample after it.
      time: that sample's time [s].
      kind: "type I" (working mode changed), "type II" (assembly mode changed) or
        "stop" (the model status left OK).
      text: what happened, in words.
    """

    index: int
    time: float
    kind: str
    text: str


def find_events(arrays: dict[str, np.ndarray]) -> list[Event]:
    """Working-mode and assembly-mode changes and the stop of one trajectory, by time.

    Args:
      arrays: the saved samples of one trajectory (`rrr3jax.io.results.trajectory_arrays`
        or `load_npz`): at least `t` (N,), `working_modes` (N, 3), `assembly_sign`
        (N,) and `status` (N,).

    Returns:
      The `Event`s, sorted by sample.
    """
    t = arrays["t"]
    events = []
    modes = np.asarray(arrays["working_modes"]).astype(int)
    for i in np.flatnonzero(np.any(modes[1:] != modes[:-1], axis=1)) + 1:
        chains = ", ".join(
            f"chain {c + 1} {modes[i - 1, c]:+d} -> {modes[i, c]:+d}"
            for c in np.flatnonzero(modes[i] != modes[i - 1])
        )
        events.append(Event(int(i), float(t[i]), "type I", f"type I singularity crossed: {chains}"))
    sign = np.sign(np.asarray(arrays["assembly_sign"]))
    last = 0.0  # the last nonzero sign: a sample exactly at det Jx = 0 is no change by itself
    for i, s in enumerate(sign):
        if s != 0 and last != 0 and s != last:
            events.append(
                Event(
                    i,
                    float(t[i]),
                    "type II",
                    f"type II singularity crossed: assembly mode {last:+.0f} -> {s:+.0f}",
                )
            )
        last = s if s != 0 else last
    status = np.asarray(arrays["status"]).astype(int)
    stopped = np.flatnonzero(status != 0)
    if stopped.size:
        i = int(stopped[0])
        name = STATUS_NAMES.get(int(status[i]), f"status {status[i]}")
        events.append(Event(i, float(t[i]), "stop", f"stopped: {name}"))
    return sorted(events, key=lambda e: (e.index, e.kind))
