"""rrr3jax: screw-theory kinematics and closed-chain dynamics of the planar 3RRR robot.

The public API, name by name: a `Simulation` built from a packaged robot or a config,
run by `simulate` and batched by `simulate_batch`, swept (`sweep`), tuned (`tune`) and
identified (`identify`). Import from the subpackages for their other names, e.g.
`from rrr3jax.sweeps.batches import grid`.
"""

from importlib.metadata import PackageNotFoundError, version

from rrr3jax.algebra.phase import Phase as Phase
from rrr3jax.controllers import PD as PD
from rrr3jax.controllers import CircleTrajectory as CircleTrajectory
from rrr3jax.controllers import ComputedTorque as ComputedTorque
from rrr3jax.controllers import Gains as Gains
from rrr3jax.controllers import JointSetpoint as JointSetpoint
from rrr3jax.controllers import JointStep as JointStep
from rrr3jax.controllers import NoTorque as NoTorque
from rrr3jax.controllers import OpenLoop as OpenLoop
from rrr3jax.controllers import PDGravity as PDGravity
from rrr3jax.controllers import PoseSetpoint as PoseSetpoint
from rrr3jax.dynamics.constrained import ConstrainedModel as ConstrainedModel
from rrr3jax.dynamics.paper import PaperModel as PaperModel
from rrr3jax.dynamics.task import TaskModel as TaskModel
from rrr3jax.identification import identify as identify
from rrr3jax.robots.config import Config as Config
from rrr3jax.robots.config import ConfigError as ConfigError
from rrr3jax.robots.config import config_from_dict as config_from_dict
from rrr3jax.robots.config import load_config as load_config
from rrr3jax.robots.params import Geometry as Geometry
from rrr3jax.robots.params import Inertia as Inertia
from rrr3jax.robots.params import RobotParams as RobotParams
from rrr3jax.robots.params import make_params as make_params
from rrr3jax.simulation import Actuation as Actuation
from rrr3jax.simulation import InitialState as InitialState
from rrr3jax.simulation import Simulation as Simulation
from rrr3jax.simulation import State as State
from rrr3jax.simulation import Trajectory as Trajectory
from rrr3jax.simulation import batch_axes as batch_axes
from rrr3jax.simulation import ideal_actuation as ideal_actuation
from rrr3jax.simulation import init as init
from rrr3jax.simulation import rollout as rollout
from rrr3jax.simulation import simulate as simulate
from rrr3jax.simulation import simulate_batch as simulate_batch
from rrr3jax.simulation import step as step
from rrr3jax.simulation import with_values as with_values
from rrr3jax.sweeps import sweep as sweep
from rrr3jax.tuning import tune as tune

try:
    __version__ = version("rrr3jax")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"
