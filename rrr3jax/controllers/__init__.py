"""Controllers layer: controllers of the 3RRR and the references they track."""

from rrr3jax.controllers.base import Controller as Controller
from rrr3jax.controllers.base import Gains as Gains
from rrr3jax.controllers.feedback import PD as PD
from rrr3jax.controllers.feedback import ComputedTorque as ComputedTorque
from rrr3jax.controllers.feedback import NoTorque as NoTorque
from rrr3jax.controllers.feedback import PDGravity as PDGravity
from rrr3jax.controllers.open_loop import OpenLoop as OpenLoop
from rrr3jax.controllers.open_loop import read_torque_csv as read_torque_csv
from rrr3jax.controllers.references import CircleTrajectory as CircleTrajectory
from rrr3jax.controllers.references import JointSetpoint as JointSetpoint
from rrr3jax.controllers.references import JointStep as JointStep
from rrr3jax.controllers.references import Motion as Motion
from rrr3jax.controllers.references import PoseSetpoint as PoseSetpoint
