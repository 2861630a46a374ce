"""Simulation layer: one closed-loop experiment as a pytree, and how it runs.

`Simulation` holds a model, a controller, the robot, gains, reference, initial state,
actuation and the integrator's settings; `init`, `step` and `rollout` (a `lax.scan` of
`step`) run it, `simulate` is `rollout` jitted, and `simulate_batch` runs a batch of
variations addressed by dotted names (`gains.kp`, `inertia.platform_mass`).

Examples:
  >>> from rrr3jax import robots
  >>> from rrr3jax.simulation import Simulation, simulate
  >>> sim = Simulation.from_config(robots.load("canonical-1")).replace(num_steps=100)
  >>> trajectory = simulate(sim)
  >>> trajectory.theta.shape, int(trajectory.status[-1])
  ((101, 3), 0)
"""

from rrr3jax.simulation._batch import batch_mesh as batch_mesh
from rrr3jax.simulation._batch import rollout_batch as rollout_batch
from rrr3jax.simulation._batch import simulate as simulate
from rrr3jax.simulation._batch import simulate_batch as simulate_batch
from rrr3jax.simulation._leaves import ELEMENT_FIELDS as ELEMENT_FIELDS
from rrr3jax.simulation._leaves import Leaf as Leaf
from rrr3jax.simulation._leaves import batch_axes as batch_axes
from rrr3jax.simulation._leaves import leaf_names as leaf_names
from rrr3jax.simulation._leaves import refresh_reference as refresh_reference
from rrr3jax.simulation._leaves import resolve as resolve
from rrr3jax.simulation._leaves import with_values as with_values
from rrr3jax.simulation._rollout import State as State
from rrr3jax.simulation._rollout import Trajectory as Trajectory
from rrr3jax.simulation._rollout import init as init
from rrr3jax.simulation._rollout import rollout as rollout
from rrr3jax.simulation._rollout import step as step
from rrr3jax.simulation._simulation import CONTROL_MODES as CONTROL_MODES
from rrr3jax.simulation._simulation import Actuation as Actuation
from rrr3jax.simulation._simulation import InitialState as InitialState
from rrr3jax.simulation._simulation import Simulation as Simulation
from rrr3jax.simulation._simulation import ideal_actuation as ideal_actuation
from rrr3jax.simulation._xla import COMPILER_OPTIONS as COMPILER_OPTIONS
from rrr3jax.simulation._xla import DEFAULT_CHUNK as DEFAULT_CHUNK

__all__ = [
    "Simulation",
    "InitialState",
    "Actuation",
    "ideal_actuation",
    "State",
    "Trajectory",
    "init",
    "step",
    "rollout",
    "simulate",
    "rollout_batch",
    "simulate_batch",
    "batch_mesh",
    "leaf_names",
    "resolve",
    "with_values",
    "batch_axes",
    "refresh_reference",
    "Leaf",
    "ELEMENT_FIELDS",
    "CONTROL_MODES",
    "COMPILER_OPTIONS",
    "DEFAULT_CHUNK",
]
