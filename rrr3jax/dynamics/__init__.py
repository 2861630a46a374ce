"""Dynamics layer: the three models of the 3RRR and the protocol they share.

`PaperModel` is the paper's model as printed (eqs. 26, 31, 32-34); `TaskModel` and
`ConstrainedModel` are the full closed-chain rigid-body model in the platform pose and in
redundant coordinates with Lagrange multipliers.
"""

from rrr3jax.dynamics.base import Model as Model
from rrr3jax.dynamics.constrained import ConstrainedModel as ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel as PaperModel
from rrr3jax.dynamics.task import TaskModel as TaskModel
