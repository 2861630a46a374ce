"""Dynamics layer: the paper's dynamic model as printed (eqs. 26, 31, 32-34).

State `Phase(q, qdot)` with `q` the deviation of the actuated angles from a
linearization configuration `(theta0, X0)`, where both Jacobians are held
constant (eq. 19 "Jx, Jq constant"). The pose deviation is `J q`,
`J = Jx^-1 Jq` (eqs. 19-21). The deviations stay inside the model: what it
observes, and so what a controller sees and a rollout saves, is absolute, as
for every model: joint angles `theta0 + q` and the pose `X0 + J q`. Readings
chosen, and why:

- `Jx^-1` of the 3x6 `Jx`: its columns theta_x, theta_y and z are identically
  zero for the planar robot, so the Moore-Penrose pseudo-inverse is the
  inverse of the planar 3x3 block padded with zero rows; both give the same
  `J` (see `kinematics.jacobians`). We use the planar block.
- Gravity `m g e5` (eqs. 22-31) acts on the platform only, along y; we take
  the force `m_p * gravity` of the config, equal for gravity `(0, -g)`.
- `reading="eq31"` (default): `D_q qddot - J^T [m_p gravity, 0] = tau_q`, the
  joint-space model (eq. 31), dimensionally consistent. Eq. (33) as printed
  multiplies `(J D_q^-1)` (3x3) by `J` (3x3 in the planar reading, but 6x3
  times 6x3 in the paper's own 3x6 reading, which does not conform); with
  `J^T` in place of `J` it is eq. (31) mapped by `Xddot = J qddot`, so it adds
  no third model.
- `reading="eq32_34"`: the state-space form (32) driven through the map (34),
  `qddot = J^-1 D^-1 (tau_x + [m_p gravity, 0])`, `tau_x = J D_q^-1 tau_q`,
  with `D = diag(m_p, m_p, I_zz)` the planar block of eq. (23). Eq. (34) is
  not dimensionally a force (it is an acceleration), so this route gives
  other dynamics than (31) for the Appendix C values: `rrr3jax reproduce-paper`
  simulates both.
- Friction and the links' inertia are not in the paper's model and are ignored.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import Array

from rrr3jax.algebra.linalg import det3, solve3
from rrr3jax.algebra.phase import Phase
from rrr3jax.dynamics.base import OK, Diagnostics, Model, Observation
from rrr3jax.kinematics.ik import inverse_kinematics, working_modes_of
from rrr3jax.kinematics.jacobians import jacobian_q_diagonal, jacobian_x
from rrr3jax.kinematics.positions import closure_error
from rrr3jax.kinematics.singularity import type_i_margins, type_ii_margin
from rrr3jax.robots.params import RobotParams

READINGS = ("eq31", "eq32_34")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PaperModel(Model):
    """The paper's constant-Jacobian model.

    Attributes:
      linearization_pose: (3,) pose `X0` where `Jx`, `Jq` are taken [m, m, rad] (a leaf).
      reading: `"eq31"` or `"eq32_34"` (static), see the module docstring.
    """

    linearization_pose: Array
    reading: str = dataclasses.field(default="eq31", metadata=dict(static=True))

    def __post_init__(self):
        if self.reading not in READINGS:
            raise ValueError(
                f"unknown paper-model reading {self.reading!r}: choose one of {', '.join(READINGS)}"
            )

    def linearization(self, params: RobotParams) -> tuple[Array, Array, Array]:
        """The linearization configuration and its constant Jacobian (eqs. 19-21).

        Returns:
          `(theta0, X0, J)`: joint angles (3,) [rad] by inverse kinematics at the
          linearization pose `X0` (3,), and `J = Jx^-1 Jq` (3, 3) there.
        """
        geometry = params.geometry
        pose = self.linearization_pose
        theta = inverse_kinematics(geometry, pose).theta
        jq = jacobian_q_diagonal(geometry, pose, theta)
        return theta, pose, solve3(jacobian_x(geometry, pose, theta), jnp.diag(jq))

    def for_params(self, params: RobotParams) -> PaperModel:
        """This model with its linearization computed once, for `params` (see
        `Model.for_params`): inverse kinematics and both Jacobians leave the step."""
        theta0, _, jac = self.linearization(params)
        return _Linearized(self.linearization_pose, self.reading, theta0, jac)

    def _gravity_wrench(self, params: RobotParams) -> Array:
        return jnp.concatenate([params.inertia.platform_mass * params.gravity, jnp.zeros(1)])

    def _platform_inertia(self, params: RobotParams) -> Array:
        i = params.inertia
        return jnp.stack([i.platform_mass, i.platform_mass, i.platform_inertia])

    def initial_state(self, params: RobotParams, pose: Array, pose_rate: Array) -> Phase:
        """Deviations `q = J^-1 (X - X0)` and `qdot = J^-1 Xdot` (eqs. 19-20)."""
        _, pose0, jac = self.linearization(params)
        return Phase(solve3(jac, pose - pose0), solve3(jac, pose_rate))

    def vector_field(self, params: RobotParams, state: Phase, tau: Array) -> Phase:
        """`Phase(qdot, qddot)` under torques `tau` (3,) [N m], in the chosen reading.

        "eq31": `qddot = D_q^-1 (tau + J^T [m_p gravity, 0])` (eq. 31); "eq32_34":
        `qddot = J^-1 D^-1 (J D_q^-1 tau + [m_p gravity, 0])` (eqs. 32, 34).
        """
        _, _, jac = self.linearization(params)
        rotor = params.inertia.rotor
        gravity = self._gravity_wrench(params)
        if self.reading == "eq31":
            accel = (tau + jac.T @ gravity) / rotor
        else:
            task_input = jac @ (tau / rotor)  # eq. (34) as printed
            accel = solve3(jac, (task_input + gravity) / self._platform_inertia(params))
        return Phase(state.velocity, accel)

    def observe(self, params: RobotParams, state: Phase) -> Observation:
        """`(theta0 + q, qdot, X0 + J q, J qdot)`: absolute angles and pose of the
        deviations (eqs. 19-20)."""
        theta0, pose0, jac = self.linearization(params)
        q, qdot = state
        return Observation(theta0 + q, qdot, pose0 + jac @ q, jac @ qdot)

    def energy(self, params: RobotParams, state: Phase) -> Array:
        """`qdot^T D_q qdot / 2 - m_p gravity . (X0 + J q)_xy` (eq. 27) [J], zero
        potential at y = 0 as for every model.

        NaN for `eq32_34`: its input map `J^-1 D^-1 J D_q^-1` is not symmetric, so
        no energy function balances its work.
        """
        _, pose0, jac = self.linearization(params)
        q, qdot = state
        kinetic = 0.5 * jnp.sum(params.inertia.rotor * qdot**2)
        energy = kinetic - jnp.dot(self._gravity_wrench(params), pose0 + jac @ q)
        return energy if self.reading == "eq31" else jnp.full_like(energy, jnp.nan)

    def status(self, params: RobotParams, state: Phase) -> Array:
        """`OK` () int32 always: the linear model has no singularity of its own."""
        return jnp.asarray(OK, jnp.int32)

    def diagnostics(
        self, params: RobotParams, state: Phase, status: Array | None = None
    ) -> Diagnostics:
        """`Diagnostics` at the configuration the linear model implies, `(theta0 + q, X0 + J q)`.

        Its `closure` is how far that configuration is from closing the real chains [m].
        """
        theta, _, pose, _ = self.observe(params, state)
        geometry = params.geometry
        return Diagnostics(
            type_i_margin=jnp.min(type_i_margins(geometry, pose, theta)),
            type_ii_margin=type_ii_margin(geometry, pose, theta),
            working_modes=working_modes_of(geometry, pose, theta),
            assembly_sign=jnp.sign(det3(jacobian_x(geometry, pose, theta))),
            closure=jnp.max(jnp.abs(closure_error(geometry, pose, theta))),
            status=self.status(params, state) if status is None else status,
        )

    def platform_wrench(self, params: RobotParams, observation: Observation, tau: Array) -> Array:
        """The paper's `tau_x` (3,) of torques `tau` (3,) [N m].

        `J^-T tau` (equal power) for eq31; eq. (34) as printed for eq32_34.
        """
        _, _, jac = self.linearization(params)
        if self.reading == "eq31":
            return solve3(jac.T, tau)
        return jac @ (tau / params.inertia.rotor)

    def inverse_dynamics(
        self, params: RobotParams, observation: Observation, joint_acceleration: Array
    ) -> Array:
        """Torques (3,) [N m] for a joint acceleration `qddot` (3,) [rad/s^2], in the reading.

        The model is linear and its Jacobians constant, so only the acceleration matters,
        not the observed state.
        """
        _, _, jac = self.linearization(params)
        rotor = params.inertia.rotor
        gravity = self._gravity_wrench(params)
        if self.reading == "eq31":
            return rotor * joint_acceleration - jac.T @ gravity
        task_input = self._platform_inertia(params) * (jac @ joint_acceleration) - gravity
        return rotor * solve3(jac, task_input)

    def inverse_dynamics_task(
        self, params: RobotParams, observation: Observation, pose_acceleration: Array
    ) -> Array:
        """Torques (3,) [N m] for a pose acceleration `Xddot = J qddot` (3,) [m/s^2, rad/s^2]."""
        _, _, jac = self.linearization(params)
        return self.inverse_dynamics(params, observation, solve3(jac, pose_acceleration))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class _Linearized(PaperModel):
    """A `PaperModel` whose linearization `(theta0, J)` was computed for one robot
    (`PaperModel.for_params`); it must be called with that robot's `params`."""

    theta0: Array | None = None
    jacobian: Array | None = None

    def linearization(self, params: RobotParams) -> tuple[Array, Array, Array]:
        """The stored `(theta0, X0, J)` (`params` unused)."""
        return self.theta0, self.linearization_pose, self.jacobian

    def for_params(self, params: RobotParams) -> PaperModel:
        """Itself: its linearization is already computed."""
        return self
