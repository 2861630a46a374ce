"""Tuning layer: gradient descent on a simulation's controller gains, through the simulation.

`tune(sim, loss, scenarios, options)` minimizes the `rrr3jax.tuning.objective.objective` of a
`rrr3jax.tuning.losses.Loss` over the gains of a `Simulation`, per joint `Kp` and `Kd` (or
one of each shared by the joints), and any array field of its controller named in
`TuneOptions.controller_fields` (e.g. the samples of an `OpenLoop` torque),
differentiating through the `lax.scan` of `rrr3jax.simulation.rollout`. Optimizers:
Adam (`optax.adam`), L-BFGS (`optax.lbfgs` with its zoom line search, the value and
gradient reused through `optax.value_and_grad_from_state`), any optax
`GradientTransformation`, or SciPy's L-BFGS-B on the host (`"scipy_lbfgs"`: one
compiled loss-and-gradient function, called by SciPy's line search, so the
simulation is compiled once rather than once per evaluation the optax L-BFGS step
holds). Gains stay positive through the `Parametrization`, `k = exp(z)` or
`k = softplus(z)`; the optimizer works on `z`. Controller fields are unconstrained.

The loss is averaged over a batch of `rrr3jax.tuning.scenarios.Scenarios` (references,
robot parameters and initial states, e.g. several set points times several platform
masses for a robust design), simulated as one `jax.vmap` of `rollout`. With
`checkpoint=True` the rollout is differentiated with `jax.checkpoint` (memory grows
with the saved samples, not the steps). With `gradient="forward"` the gradient is
made of one forward-mode derivative (`jax.jvp`) per tuned variable instead of
reverse mode (`rrr3jax.tuning.objective.forward_gradient`): for a few variables (e.g.
`tie_joints`, two) through a long scan it compiles and runs faster and needs no
memory for the backward pass.

The compiled step takes the `Simulation` as an argument and returns how many times it
evaluated the loss, so calls on simulations of one structure share it and each call
counts its own evaluations; `tune` keeps no state between calls and prints nothing.
"""

from rrr3jax.tuning._tune import GRADIENTS as GRADIENTS
from rrr3jax.tuning._tune import OPTIMIZERS as OPTIMIZERS
from rrr3jax.tuning._tune import TuneOptions as TuneOptions
from rrr3jax.tuning._tune import TuneResult as TuneResult
from rrr3jax.tuning._tune import evaluate as evaluate
from rrr3jax.tuning._tune import format_iteration as format_iteration
from rrr3jax.tuning._tune import tune as tune

__all__ = [
    "GRADIENTS",
    "OPTIMIZERS",
    "TuneOptions",
    "TuneResult",
    "evaluate",
    "format_iteration",
    "tune",
]
