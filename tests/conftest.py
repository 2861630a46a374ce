"""Test-wide settings: float64 everywhere (the float32 path has its own module)."""

import jax

jax.config.update("jax_enable_x64", True)
