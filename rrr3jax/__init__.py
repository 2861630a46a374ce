"""rrr3jax: screw-theory kinematics and closed-chain dynamics of the planar 3RRR robot."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("rrr3jax")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"
