"""The packaged robots: canonical-1 ships with the package, with the values of the paper's
Appendix C where the paper gives them, and is found by name."""

import numpy as np
import pytest

from rrr3jax import robots
from rrr3jax.robots.config import ConfigError, load_config


def test_canonical_1_is_packaged_and_loads_by_name():
    assert "canonical-1" in robots.names()
    path = robots.path("canonical-1")
    assert path.is_file() and path.name == "canonical-1.toml"
    assert robots.text("canonical-1") == path.read_text()
    by_name, by_path = robots.load("canonical-1"), load_config(path)
    np.testing.assert_array_equal(by_name.params.geometry.base, by_path.params.geometry.base)
    np.testing.assert_array_equal(by_name.initial_pose, by_path.initial_pose)


def test_canonical_1_has_the_values_of_the_paper_appendix_c():
    """l1 = l2 = 0.4 m, platform side h = 0.6 m, m_p = 0.3 kg, I_zz = 0.1 kg m^2,
    D_q = 0.1 kg m^2; an equilateral base of side 1.5 m; home at the centroid of the base."""
    config = robots.load("canonical-1")
    geometry, inertia = config.params.geometry, config.params.inertia
    np.testing.assert_array_equal(geometry.proximal_length, [0.4, 0.4, 0.4])
    np.testing.assert_array_equal(geometry.distal_length, [0.4, 0.4, 0.4])
    platform, base = np.asarray(geometry.platform), np.asarray(geometry.base)
    sides = [np.linalg.norm(p - np.roll(p, 1, axis=0), axis=1) for p in (platform, base)]
    np.testing.assert_allclose(sides[0], 0.6, rtol=1e-7)
    np.testing.assert_allclose(sides[1], 1.5, rtol=1e-7)
    np.testing.assert_allclose(platform.mean(axis=0), 0.0, atol=1e-8)
    assert float(inertia.platform_mass) == 0.3
    assert float(inertia.platform_inertia) == 0.1
    np.testing.assert_array_equal(inertia.rotor, [0.1, 0.1, 0.1])
    np.testing.assert_allclose(config.initial_pose, [*base.mean(axis=0), 0.0], atol=1e-7)
    np.testing.assert_array_equal(config.params.gravity, [0.0, -9.81])


def test_find_prefers_an_existing_file_and_names_the_packaged_robots(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert robots.find("canonical-1") == robots.path("canonical-1")
    (tmp_path / "canonical-1").write_text(robots.text("canonical-1"))
    assert robots.find("canonical-1").resolve() == (tmp_path / "canonical-1").resolve()
    with pytest.raises(
        ConfigError, match=r"no packaged robot of that name \(packaged: canonical-1"
    ):
        robots.find("canonical-2")
    with pytest.raises(ConfigError, match="is not a packaged robot"):
        robots.path("canonical-2")
