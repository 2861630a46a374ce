"""Integrators layer: fixed-step integrators for `Phase` states, and a `lax.scan` rollout.

Every integrator has the signature `step(vector_field, state, t, dt) -> Phase`
(see `Integrator`); `get(name)` maps a config name to one. Importing an
integrator's module registers it under its name.

Examples:
  >>> from rrr3jax import integrators
  >>> integrators.NAMES
  ('euler', 'heun', 'rk4', 'semi_implicit_euler')
  >>> integrators.get("rk4") is integrators.rk4, integrators.ORDER["rk4"]
  (True, 4)
"""

from rrr3jax.integrators.base import Integrator as Integrator
from rrr3jax.integrators.base import VectorField as VectorField
from rrr3jax.integrators.base import get as get
from rrr3jax.integrators.base import names as _names
from rrr3jax.integrators.base import order as _order
from rrr3jax.integrators.euler import euler as euler
from rrr3jax.integrators.heun import heun as heun
from rrr3jax.integrators.rk4 import rk4 as rk4
from rrr3jax.integrators.rollout import integrate as integrate
from rrr3jax.integrators.semi_implicit_euler import semi_implicit_euler as semi_implicit_euler

NAMES: tuple[str, ...] = _names()
"""Valid names for `get`, sorted."""

ORDER: dict[str, int] = {name: _order(name) for name in NAMES}
"""Theoretical global order of accuracy of each integrator, by name."""
