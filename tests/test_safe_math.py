"""`rrr3jax.algebra.safe_math` against closed forms and central differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from rrr3jax.algebra.safe_math import quotient


def test_quotient_is_a_over_b_with_its_exact_derivatives():
    rng = np.random.default_rng(0)
    a = jnp.asarray(rng.normal(size=32))
    b = jnp.asarray(rng.uniform(0.2, 3.0, size=32) * rng.choice([-1.0, 1.0], size=32))
    np.testing.assert_array_equal(quotient(a, b), a / b)
    da, db = jax.vmap(jax.grad(quotient, (0, 1)))(a, b)
    np.testing.assert_allclose(da, 1.0 / b, rtol=1e-15)
    np.testing.assert_allclose(db, -a / b**2, rtol=1e-14)
    # forward mode, and a central difference of the composition the models use
    tangent = jax.jvp(quotient, (a, b), (jnp.ones_like(a), jnp.ones_like(b)))[1]
    np.testing.assert_allclose(tangent, (b - a) / b**2, rtol=1e-14)
    h = 1e-6
    f = lambda s: quotient(jnp.sin(s) * a, 1.0 + s * b)  # noqa: E731
    central = (f(h) - f(-h)) / (2 * h)
    np.testing.assert_allclose(jax.jacfwd(f)(0.0), central, rtol=1e-8, atol=1e-10)
