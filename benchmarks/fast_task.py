"""Prototype: `TaskModel` + joint PD + RK4 + status, written on scalars, for one robot.

The same closed-loop step as `rrr3jax.simulate.rollout(TaskModel(), PD(), ...)`
with continuous control (same equations as `rrr3jax.dynamics.reduced`, same
branch of the joint angles, same status and freeze), written so that XLA sees
the vmapped batch as a few dozen (B,) vectors instead of (B, 3), (B, 3, 2, 3)
blocks and batched dots:

- every chain unrolled in Python and every matrix entry a scalar, so that under
  `jax.vmap` each value is one contiguous (B,) vector (structure of arrays): one
  fused elementwise loop, SIMD across robots, no slices, concatenates or dots;
- `e(theta_i)` and `e(psi_i)` from the inverse kinematics' own triangle (a
  rotation of `(C_i - A_i) / |C_i - A_i|` by the elbow angle, and
  `(C_i - B_i) / l2_i`) instead of cos/sin of angles computed by atan2: per
  evaluation 2 sin/cos (of phi), 6 sqrt and 6 atan2 (the angles `theta_i`,
  which only the PD needs);
- the observation, the vector field, the power and the status share one
  inverse kinematics per stage (rrr3jax calls `reduced.assemble` three times per
  stage and relies on XLA's CSE);
- the status after a step needs no atan2 (reach and `|sin(psi - theta)|` only).

`final_state` returns what rollout's `final_state`, `work[-1]` and `status[-1]`
hold, and the throughput script checks it against rollout (1e-9 over 1 s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from rrr3jax.dynamics.base import NON_FINITE, NOT_ASSEMBLED, OK, TYPE_I_SINGULAR
from rrr3jax.phase import Phase


def _constants(params, gains, reference, actuation):
    """Per-robot scalars that stay fixed over the rollout (a dict of 0-d arrays)."""
    g, i = params.geometry, params.inertia
    l1, l2 = g.proximal_length, g.distal_length
    r1, r2 = i.proximal_com * l1, i.distal_com * l2
    center = jnp.mean(g.base, 0)
    k = {}
    for c in range(3):
        to_center = center - g.base[c]
        k |= {
            f"ax{c}": g.base[c, 0],
            f"ay{c}": g.base[c, 1],
            f"cx{c}": g.platform[c, 0],
            f"cy{c}": g.platform[c, 1],
            f"l1{c}": l1[c],
            f"l2{c}": l2[c],
            f"inv_l2{c}": 1.0 / l2[c],
            f"mode{c}": g.working_modes[c],
            f"center{c}": jnp.arctan2(to_center[1], to_center[0]),
            f"a{c}": i.rotor[c]
            + i.proximal_inertia[c]
            + i.proximal_mass[c] * r1[c] ** 2
            + i.distal_mass[c] * l1[c] ** 2,
            f"b{c}": i.distal_inertia[c] + i.distal_mass[c] * r2[c] ** 2,
            f"cc{c}": i.distal_mass[c] * l1[c] * r2[c],
            f"pm{c}": i.proximal_mass[c] * r1[c] + i.distal_mass[c] * l1[c],
            f"dm{c}": i.distal_mass[c] * r2[c],
            f"damp{c}": i.joint_damping[c],
            f"kp{c}": gains.kp[c],
            f"kd{c}": gains.kd[c],
            f"set{c}": reference.theta[c],
            f"limit{c}": actuation.torque_limit[c],
        }
    k |= dict(
        one=i.platform_mass / i.platform_mass,  # a runtime 1 XLA cannot fold (_materialize)
        gx=params.gravity[0],
        gy=params.gravity[1],
        mp=i.platform_mass,
        izz=i.platform_inertia,
    )
    return k


def _chain_geometry(k, c, x, y, cos_phi, sin_phi):
    """Inverse kinematics of chain c on scalars: unit vectors, offsets, reach status."""
    ox = cos_phi * k[f"cx{c}"] - sin_phi * k[f"cy{c}"]
    oy = sin_phi * k[f"cx{c}"] + cos_phi * k[f"cy{c}"]
    dx, dy = x + ox - k[f"ax{c}"], y + oy - k[f"ay{c}"]
    l1, l2 = k[f"l1{c}"], k[f"l2{c}"]
    reach = jnp.sqrt(dx * dx + dy * dy)
    cos_g = (l1 * l1 + reach * reach - l2 * l2) / (2.0 * l1 * jnp.maximum(reach, 1e-300))
    one_minus = 1.0 - cos_g * cos_g
    positive = one_minus > 0.0
    sin_g = jnp.where(positive, jnp.sqrt(jnp.where(positive, one_minus, 1.0)), 0.0)
    cos_g = jnp.clip(cos_g, -1.0, 1.0)
    m = k[f"mode{c}"]
    inv_reach = 1.0 / reach
    ct = (dx * cos_g - m * dy * sin_g) * inv_reach  # e(theta) = R(m gamma) (C - A) / |C - A|
    st = (dy * cos_g + m * dx * sin_g) * inv_reach
    ux = (dx - l1 * ct) * k[f"inv_l2{c}"]  # e(psi) = (C - B) / l2
    uy = (dy - l1 * st) * k[f"inv_l2{c}"]
    reached = (reach <= l1 + l2) & (reach >= jnp.abs(l1 - l2))
    return dict(
        dx=dx,
        dy=dy,
        ox=ox,
        oy=oy,
        ct=ct,
        st=st,
        ux=ux,
        uy=uy,
        cos_g=cos_g,
        sin_g=sin_g,
        reached=reached,
    )


def _theta(k, c, geo):
    """`theta_c` on rrr3jax's branch (`reduced.branch_shift`) [rad]."""
    heading = jnp.arctan2(geo["dy"], geo["dx"])
    shift = 2.0 * jnp.pi * jnp.round((k[f"center{c}"] - heading) / (2.0 * jnp.pi))
    return heading + shift + k[f"mode{c}"] * jnp.arctan2(geo["sin_g"], geo["cos_g"])


BARRIERS = {"phi", "rates"}
"""Where `_materialize` acts (names below); the default measured best (see bound.py)."""


def _materialize(k, name, tree):
    """Makes XLA compute `tree` once and store it, instead of copying the arithmetic that
    produces it into every fusion that reads it (XLA's CPU fusion duplicates cheap
    producers, and sin/cos too, into each consumer: without this, one step of the batch
    ran 21 000 multiplies and 54 sines per robot instead of 5 300 and 5). A division is
    "expensive" to XLA, so it is not duplicated; `k["one"]` is a 1 XLA cannot fold.
    `lax.optimization_barrier` does not do this on CPU (measured)."""
    if name not in BARRIERS:
        return tree
    return jax.tree_util.tree_map(lambda v: v / k["one"], tree)


def _rates(k, state):
    """Pose acceleration (3 scalars) and actuator power of the closed loop at `state`."""
    x, y, phi, xd, yd, phid = _materialize(k, "state", state)
    cos_phi, sin_phi = _materialize(k, "phi", (jnp.cos(phi), jnp.sin(phi)))
    mass = [[0.0] * 3 for _ in range(3)]
    mass[0][0], mass[1][1], mass[2][2] = k["mp"], k["mp"], k["izz"]
    rhs = [k["mp"] * k["gx"], k["mp"] * k["gy"], 0.0]  # J^T tau - b_X, completed below
    power = 0.0
    for c in range(3):
        geo = _materialize(k, "geometry", _chain_geometry(k, c, x, y, cos_phi, sin_phi))
        ct, st, ux, uy, ox, oy = (geo[n] for n in ("ct", "st", "ux", "uy", "ox", "oy"))
        l1, l2 = k[f"l1{c}"], k[f"l2{c}"]
        k00, k10 = -l1 * st, l1 * ct  # K = [l1 perp(e_theta), l2 perp(e_psi)]
        k01, k11 = -l2 * uy, l2 * ux
        inv_det = 1.0 / (k00 * k11 - k01 * k10)
        # G = -K^-1 P, P = [-I, -perp(R c)]: rows d(theta, psi)/dX
        g0 = (k11 * inv_det, -k01 * inv_det, -(k11 * oy + k01 * ox) * inv_det)
        g1 = (-k10 * inv_det, k00 * inv_det, (k10 * oy + k00 * ox) * inv_det)
        g0, g1 = _materialize(k, "jacobian", (g0, g1))
        theta_rate = g0[0] * xd + g0[1] * yd + g0[2] * phid
        psi_rate = g1[0] * xd + g1[1] * yd + g1[2] * phid
        bias_x = -l1 * ct * theta_rate**2 - l2 * ux * psi_rate**2 + ox * phid**2
        bias_y = -l1 * st * theta_rate**2 - l2 * uy * psi_rate**2 + oy * phid**2
        gamma_t = -(k11 * bias_x - k01 * bias_y) * inv_det
        gamma_p = -(-k10 * bias_x + k00 * bias_y) * inv_det
        cos_tp = ct * ux + st * uy  # cos(theta - psi)
        coupling = k[f"cc{c}"] * cos_tp
        s = k[f"cc{c}"] * (st * ux - ct * uy)  # c sin(theta - psi)
        a, b = k[f"a{c}"], k[f"b{c}"]
        free_t = (
            k[f"pm{c}"] * (-st * k["gx"] + ct * k["gy"])
            - k[f"damp{c}"] * theta_rate
            - s * psi_rate**2
        )
        free_p = k[f"dm{c}"] * (-uy * k["gx"] + ux * k["gy"]) + s * theta_rate**2
        rhs_t = free_t - (a * gamma_t + coupling * gamma_p)
        rhs_p = free_p - (coupling * gamma_t + b * gamma_p)
        theta = _theta(k, c, geo)
        tau = k[f"kp{c}"] * (k[f"set{c}"] - theta) - k[f"kd{c}"] * theta_rate
        tau = jnp.clip(tau, -k[f"limit{c}"], k[f"limit{c}"])
        power = power + tau * theta_rate
        for r in range(3):
            mg0 = a * g0[r] + coupling * g1[r]
            mg1 = coupling * g0[r] + b * g1[r]
            for col in range(r, 3):
                mass[r][col] = mass[r][col] + mg0 * g0[col] + mg1 * g1[col]
            rhs[r] = rhs[r] + g0[r] * (rhs_t + tau) + g1[r] * rhs_p
    mass, rhs = _materialize(k, "mass", (mass, rhs))
    return _materialize(k, "rates", (_solve_symmetric3(mass, rhs), power))


def _solve_symmetric3(m, b):
    """`m x = b` for a symmetric 3x3 `m` (upper triangle given) by cofactors."""
    m00, m01, m02, m11, m12, m22 = m[0][0], m[0][1], m[0][2], m[1][1], m[1][2], m[2][2]
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    inv_det = 1.0 / (m00 * c00 + m01 * c01 + m02 * c02)
    return (
        (c00 * b[0] + c01 * b[1] + c02 * b[2]) * inv_det,
        (c01 * b[0] + c11 * b[1] + c12 * b[2]) * inv_det,
        (c02 * b[0] + c12 * b[1] + c22 * b[2]) * inv_det,
    )


def _status(k, state, threshold):
    x, y, phi = state[:3]
    cos_phi, sin_phi = _materialize(k, "phi", (jnp.cos(phi), jnp.sin(phi)))
    margin, reached = None, None
    for c in range(3):
        geo = _chain_geometry(k, c, x, y, cos_phi, sin_phi)
        m = jnp.abs(geo["st"] * geo["ux"] - geo["ct"] * geo["uy"])
        margin = m if margin is None else jnp.minimum(margin, m)
        reached = geo["reached"] if reached is None else reached & geo["reached"]
    status = jnp.where(margin < threshold, TYPE_I_SINGULAR, OK)
    return jnp.where(reached, status, NOT_ASSEMBLED).astype(jnp.int32)


def make_step(
    params,
    gains,
    reference,
    initial_pose,
    initial_pose_rate,
    actuation,
    dt,
    *,
    type_i_threshold=0.1,
):
    """`(advance, carry0)`: one RK4 step with status and freeze, and the initial carry."""
    k = _constants(params, gains, reference, actuation)
    dtype = initial_pose.dtype
    dt = jnp.asarray(dt, dtype)

    def field(state):
        accel, power = _rates(k, state)
        return (*state[3:6], *accel, power)

    def advance(carry, _=None):
        state, work, status = carry
        full = (*state, work)
        k1 = field(state)
        k2 = field(tuple(s + 0.5 * dt * r for s, r in zip(full, k1, strict=True))[:6])
        k3 = field(tuple(s + 0.5 * dt * r for s, r in zip(full, k2, strict=True))[:6])
        k4 = field(tuple(s + dt * r for s, r in zip(full, k3, strict=True))[:6])
        new = tuple(
            s + dt * (r1 / 6 + r2 / 3 + r3 / 3 + r4 / 6)
            for s, r1, r2, r3, r4 in zip(full, k1, k2, k3, k4, strict=True)
        )
        finite = jnp.all(jnp.isfinite(jnp.stack(new[:6])))
        new_status = jnp.where(finite, _status(k, new[:6], type_i_threshold), NON_FINITE)
        stop = (status != OK) | (new_status != OK)
        kept = tuple(jnp.where(stop, old, n) for old, n in zip(full, new, strict=True))
        return (kept[:6], kept[6], jnp.where(status != OK, status, new_status))

    state0 = (*initial_pose, *initial_pose_rate)
    carry0 = (state0, jnp.zeros((), dtype), _status(k, state0, type_i_threshold))
    return advance, carry0


def final_state(
    params,
    gains,
    reference,
    initial_pose,
    initial_pose_rate,
    actuation,
    dt,
    *,
    num_steps,
    type_i_threshold=0.1,
    save=False,
):
    """`(Phase(pose, pose_rate), work, status)` after `num_steps` RK4 steps of `dt` [s];
    with `save`, also the poses (num_steps, 3) after every step."""
    advance, carry0 = make_step(
        params,
        gains,
        reference,
        initial_pose,
        initial_pose_rate,
        actuation,
        dt,
        type_i_threshold=type_i_threshold,
    )

    def body(carry, _):
        carry = advance(carry)
        return carry, (jnp.stack(carry[0][:3]) if save else None)

    (state, work, status), poses = jax.lax.scan(body, carry0, None, length=num_steps)
    final = (Phase(jnp.stack(state[:3]), jnp.stack(state[3:])), work, status)
    return (*final, poses) if save else final
