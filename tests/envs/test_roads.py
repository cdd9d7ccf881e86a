"""suspension_gym.roads: ISO 8608 profiles."""

from __future__ import annotations

import numpy as np
import pytest

from suspension_gym import roads


def test_shape_spacing_and_rms():
    z = roads.iso8608(road_class="C", length=250.0, dx=0.05, seed=0)
    assert z.shape == (5000,) and z.dtype == np.float64
    # Long profile: RMS within 5 % of sqrt(Gd(n0) n0^2 (1/n1 - 1/n2)).
    for road_class, expected in [("A", 3.8e-3), ("C", 15.2e-3)]:
        long = roads.iso8608(road_class=road_class, length=20_000.0, dx=0.05, seed=1)
        assert abs(long.std() - expected) / expected < 0.05


def test_seed_determinism():
    a = roads.iso8608(road_class="B", seed=5)
    b = roads.iso8608(road_class="B", seed=5)
    c = roads.iso8608(road_class="B", seed=6)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_classes_scale_by_two_in_amplitude():
    a = roads.iso8608(road_class="A", seed=2)
    b = roads.iso8608(road_class="B", seed=2)
    np.testing.assert_allclose(b, 2.0 * a, rtol=1e-12, atol=1e-15)
    assert roads.class_gd_n0("H") == pytest.approx(262144e-6)


def test_thesis_parametrisation():
    # eq 5.13 with k = 3 is Gd(n0) = 32e-6 m^3.
    k3 = roads.iso8608(thesis_k=3, seed=0)
    gd = roads.iso8608(gd_n0=32e-6, seed=0)
    np.testing.assert_array_equal(k3, gd)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"road_class": "X"}, "road_class"),
        ({"length": -1.0}, "length"),
        ({"dx": 0.0}, "dx"),
        ({"dx": 0.5}, "dx"),
        ({"gd_n0": -1.0}, "gd_n0"),
        ({"waviness": 0.0}, "waviness"),
        ({"bogus": 1}, "bogus"),
    ],
)
def test_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        roads.iso8608(**kwargs)
