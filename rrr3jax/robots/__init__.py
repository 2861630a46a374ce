"""Robot layer: the robots that ship with rrr3jax, by name.

Each packaged robot is a TOML file in the project's config format (see
`rrr3jax.robots.config`), read through `importlib.resources`, so it is found wherever the
package is installed. `canonical-1` is the reference robot of every default, test,
benchmark and example.

Examples:
  >>> from rrr3jax import robots
  >>> robots.names()
  ('canonical-1',)
  >>> config = robots.load("canonical-1")
  >>> config.simulation.dt
  0.001
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from rrr3jax.robots.config import Config, ConfigError, load_config

_SUFFIX = ".toml"


def names() -> tuple[str, ...]:
    """The names of the packaged robots, sorted (e.g. `("canonical-1",)`)."""
    files = resources.files(__name__).iterdir()
    return tuple(sorted(f.name[: -len(_SUFFIX)] for f in files if f.name.endswith(_SUFFIX)))


def path(name: str) -> Path:
    """The file of packaged robot `name` on disk.

    Raises:
      ConfigError: `name` is not a packaged robot (the message lists those there are).
    """
    if name not in names():
        raise ConfigError(
            f"{name!r} is not a packaged robot (packaged: {', '.join(names())}); "
            "give one of those or the path of a TOML config file"
        )
    return Path(str(resources.files(__name__).joinpath(name + _SUFFIX)))


def text(name: str) -> str:
    """The TOML text of packaged robot `name`, comments included, to copy and edit."""
    return path(name).read_text()


def load(name: str, dtype=None) -> Config:
    """Packaged robot `name` as a validated `Config`.

    Args:
      name: one of `names()`, e.g. "canonical-1".
      dtype: float dtype of the parameters (default: JAX's default float).
    """
    return load_config(path(name), dtype=dtype)


def find(config: str | Path) -> Path:
    """The config file a user named: an existing file, else a packaged robot's.

    A file that exists wins over a packaged robot of the same name.

    Raises:
      ConfigError: neither a file nor a packaged robot, saying which robots there are.
    """
    candidate = Path(config)
    if candidate.exists():
        return candidate
    if str(config) in names():
        return path(str(config))
    raise ConfigError(
        f"{config}: no such config file, and no packaged robot of that name "
        f"(packaged: {', '.join(names())}; `rrr3jax robots` lists them)"
    )
