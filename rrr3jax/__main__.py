"""`python -m rrr3jax`: the `rrr3jax` command line (`rrr3jax.cli.main`)."""

import sys

from rrr3jax.cli import main

if __name__ == "__main__":
    sys.exit(main())
