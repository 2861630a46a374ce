"""Identification layer: the inertial parameters of the 3RRR from measured trajectories.

Three estimators on one measured (or simulated) trajectory: linear least
squares on the regressor of the inverse dynamics (the baseline, with the
identifiable base parameters), equation error (the inverse dynamics against
the measured torques) and output error (multiple shooting through the
simulator), the last two by gradient descent with optax on a physically
consistent parametrization. `identify(sim, data, options)` runs them on the
robot and model of a `rrr3jax.simulation.Simulation`, as `IdentifyOptions`
says; `noise_study` repeats them over many noisy copies of a dataset. A problem
with the data is a `DataError`, which names the sample at fault.

Examples:
  >>> from rrr3jax.identification import IdentifyOptions
  >>> options = IdentifyOptions(estimators=("least_squares", "equation_error"))
  >>> options.estimators, options.derivative, options.smoothing
  (('least_squares', 'equation_error'), 'spline', 0.0)
"""

from rrr3jax.identification.api import Estimate as Estimate
from rrr3jax.identification.api import Identification as Identification
from rrr3jax.identification.api import identify as identify
from rrr3jax.identification.api import markdown_table as markdown_table
from rrr3jax.identification.api import physical_table as physical_table
from rrr3jax.identification.api import relative_errors as relative_errors
from rrr3jax.identification.data import DataError as DataError
from rrr3jax.identification.data import Measurements as Measurements
from rrr3jax.identification.data import Noise as Noise
from rrr3jax.identification.data import add_noise as add_noise
from rrr3jax.identification.data import derivatives as derivatives
from rrr3jax.identification.data import read_measurements as read_measurements
from rrr3jax.identification.data import smoothing_penalties as smoothing_penalties
from rrr3jax.identification.data import validate_measurements as validate_measurements
from rrr3jax.identification.data import write_measurements as write_measurements
from rrr3jax.identification.excitation import MultiSinePose as MultiSinePose
from rrr3jax.identification.excitation import excitation_data as excitation_data
from rrr3jax.identification.excitation import multisine_pose as multisine_pose
from rrr3jax.identification.least_squares import LeastSquares as LeastSquares
from rrr3jax.identification.least_squares import least_squares as least_squares
from rrr3jax.identification.options import IdentifyOptions as IdentifyOptions
from rrr3jax.identification.physical import Parametrization as Parametrization
from rrr3jax.identification.physical import default_free as default_free
from rrr3jax.identification.physical import parametrization as parametrization
from rrr3jax.identification.regressor import Identifiability as Identifiability
from rrr3jax.identification.regressor import identifiability as identifiability
from rrr3jax.identification.regressor import linear_names as linear_names
from rrr3jax.identification.regressor import linear_parameters as linear_parameters
from rrr3jax.identification.regressor import params_from_linear as params_from_linear
from rrr3jax.identification.regressor import regressor as regressor
from rrr3jax.identification.regressor import stacked_regressor as stacked_regressor
from rrr3jax.identification.samples import Samples as Samples
from rrr3jax.identification.samples import prepare as prepare
from rrr3jax.identification.study import Study as Study
from rrr3jax.identification.study import noise_study as noise_study
from rrr3jax.identification.summary import write_report as write_report
