"""The canonical-1 config shipped in the package is the shared one, byte for byte."""

from importlib import resources

from helpers import canonical_path


def test_packaged_canonical_config_equals_the_shared_file():
    packaged = resources.files("rrr3jax").joinpath("data/canonical-1.toml").read_bytes()
    assert packaged == canonical_path().read_bytes()
