"""Sweeps layer: swept values checked as the config loader checks a config, before any
element runs: each value within its key's bounds (lengths > 0, masses, inertias, gains
and damping >= 0, elbow signs of 1 or -1), and the robot assembled at the initial pose
and the pose set point of every element whose geometry or poses are swept.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.kinematics import inverse_kinematics
from rrr3jax.robots.config_schema import PARAM_KEYS, violations
from rrr3jax.simulation import Leaf, Simulation, with_values
from rrr3jax.sweeps.batches import Batch, grid

CONFIG_KEYS = {
    **PARAM_KEYS,
    "gains.kp": "controller.kp",
    "gains.kd": "controller.kd",
    "actuation.torque_limit": "controller.torque_limit",
    "actuation.noise_std": "controller.noise_std",
}
"""The swept leaves whose values follow a config key's rule, and the key."""
POSE_LEAVES = ("initial.pose", "reference.pose_target")
"""Poses at which every element must be assembled, where they or the geometry are swept."""
ASSEMBLY_CHUNK = 65536
"""Elements whose assembly one compiled call checks."""


def _shown(values: np.ndarray) -> str:
    return np.array2string(np.asarray(values), precision=6, separator=", ")


def check_bounds(leaves: tuple[Leaf, ...], batch: Batch) -> None:
    """Raises `ValueError` for the first swept value outside its config key's bounds.

    Args:
      leaves: the resolved leaves of `batch.names`, in order.
      batch: the swept values.
    """
    what = "grid axis" if batch.kind == "grid" else "sample"
    for leaf, values in zip(leaves, batch.values, strict=True):
        key = CONFIG_KEYS.get(leaf.name.split("[")[0])
        if key is None or (found := violations(key, values)) is None:
            continue
        bad, rule = found
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ValueError(
                f"{leaf.name}: {what} value {i} ({_shown(values[i])}) is out of range; make "
                f"every value {rule} (as {key} in a config)"
            )


@functools.partial(jax.jit, static_argnums=(2, 3))
def _assembly_status(sim: Simulation, rows: tuple, names: tuple[str, ...], poses: tuple):
    """(n, len(poses)) bool: whether the robot of each element is assembled at each pose."""

    def element(values):
        one = with_values(sim, dict(zip(names, values, strict=True)))
        found = {"initial.pose": one.initial.pose}
        if hasattr(one.reference, "pose_target"):
            found["reference.pose_target"] = one.reference.pose_target
        return jnp.stack(
            [jnp.all(inverse_kinematics(one.params.geometry, found[p]).status == 0) for p in poses]
        )

    return jax.vmap(element)(rows)


def check_assembly(sim: Simulation, leaves: tuple[Leaf, ...], batch: Batch) -> None:
    """Raises `ValueError` where the robot of an element cannot be assembled at its
    initial pose or its pose set point (checked where a geometry or pose leaf is swept;
    for a grid, over the axes that move them).

    Args:
      sim: the nominal simulation.
      leaves: the resolved leaves of `batch.names`, in order.
      batch: the swept values.
    """
    moving = [
        k
        for k, leaf in enumerate(leaves)
        if leaf.name.startswith("geometry.") or leaf.name.split("[")[0] in POSE_LEAVES
    ]
    if not moving:
        return
    poses = ("initial.pose",) + (
        ("reference.pose_target",) if hasattr(sim.reference, "pose_target") else ()
    )
    names = tuple(leaves[k].name for k in moving)
    dtypes = tuple(leaves[k].dtype for k in moving)
    values = tuple(batch.values[k] for k in moving)
    part = grid(dict(zip(names, values, strict=True))) if batch.kind == "grid" else None
    size = part.size if part is not None else batch.size
    for start in range(0, size, ASSEMBLY_CHUNK):
        stop = min(start + ASSEMBLY_CHUNK, size)
        rows = part.rows(start, stop) if part is not None else tuple(v[start:stop] for v in values)
        rows = tuple(jnp.asarray(r, d) for r, d in zip(rows, dtypes, strict=True))
        assembled = np.asarray(_assembly_status(sim, rows, names, poses))
        if not assembled.all():
            i, p = np.argwhere(~assembled)[0]
            at = ", ".join(f"{n} = {_shown(r[i])}" for n, r in zip(names, rows, strict=True))
            element = "" if part is not None else f"sample {start + i}: "
            raise ValueError(
                f"{element}the robot with {at} cannot be assembled at its {poses[p]}; "
                "sweep values for which every chain reaches it"
            )
