"""Argument helpers shared by the commands."""

from __future__ import annotations

from pathlib import Path


def add_config_argument(parser) -> None:
    """The positional CONFIG argument (a TOML file in the project's format)."""
    parser.add_argument("config", type=Path, help="robot config (TOML, format of canonical-1.toml)")


def load(args):
    """Loads `args.config` in the dtype the command line asked for."""
    import jax.numpy as jnp

    from rrr3jax.config import load_config

    return load_config(args.config, dtype=jnp.float32 if args.float32 else jnp.float64)


def dtype_of(args):
    """The JAX dtype the command line asked for."""
    import jax.numpy as jnp

    return jnp.float32 if args.float32 else jnp.float64


def output_folder(path: Path, force: bool) -> Path:
    """Creates an output folder; refuses a non-empty existing one unless `force`."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f"{path}: the folder {path.parent} does not exist; create it first")
    if path.exists() and any(path.iterdir()) and not force:
        raise ValueError(f"{path} exists and is not empty; pass --force to write into it")
    path.mkdir(exist_ok=True)
    return path
