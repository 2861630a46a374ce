"""Kinematics layer: screw-theory kinematics of the planar 3RRR: positions, IK, FK, Jacobians,
singularities."""

from rrr3jax.kinematics.assembly import MAX_ASSEMBLY_MODES as MAX_ASSEMBLY_MODES
from rrr3jax.kinematics.assembly import AssemblyModes as AssemblyModes
from rrr3jax.kinematics.assembly import assembly_modes as assembly_modes
from rrr3jax.kinematics.fk import FKResult as FKResult
from rrr3jax.kinematics.fk import closure_residual as closure_residual
from rrr3jax.kinematics.fk import forward_kinematics as forward_kinematics
from rrr3jax.kinematics.ik import IKResult as IKResult
from rrr3jax.kinematics.ik import inverse_kinematics as inverse_kinematics
from rrr3jax.kinematics.ik import working_modes_of as working_modes_of
from rrr3jax.kinematics.jacobians import distal_directions as distal_directions
from rrr3jax.kinematics.jacobians import distal_rate as distal_rate
from rrr3jax.kinematics.jacobians import jacobian_q as jacobian_q
from rrr3jax.kinematics.jacobians import jacobian_q_diagonal as jacobian_q_diagonal
from rrr3jax.kinematics.jacobians import jacobian_x as jacobian_x
from rrr3jax.kinematics.jacobians import jacobian_x_paper as jacobian_x_paper
from rrr3jax.kinematics.jacobians import joint_rate as joint_rate
from rrr3jax.kinematics.jacobians import platform_wrench as platform_wrench
from rrr3jax.kinematics.jacobians import pose_rate as pose_rate
from rrr3jax.kinematics.jacobians import reciprocal_wrenches as reciprocal_wrenches
from rrr3jax.kinematics.positions import JointPositions as JointPositions
from rrr3jax.kinematics.positions import PassiveAngles as PassiveAngles
from rrr3jax.kinematics.positions import closure_error as closure_error
from rrr3jax.kinematics.positions import distal_angles as distal_angles
from rrr3jax.kinematics.positions import elbows as elbows
from rrr3jax.kinematics.positions import joint_positions as joint_positions
from rrr3jax.kinematics.positions import passive_angles as passive_angles
from rrr3jax.kinematics.positions import platform_joints as platform_joints
from rrr3jax.kinematics.singularity import SingularityMeasures as SingularityMeasures
from rrr3jax.kinematics.singularity import dexterity as dexterity
from rrr3jax.kinematics.singularity import singularity_measures as singularity_measures
from rrr3jax.kinematics.singularity import type_i_margins as type_i_margins
from rrr3jax.kinematics.singularity import type_ii_margin as type_ii_margin
