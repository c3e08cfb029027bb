import numpy as np
import pytest

from panogenpp.quality import frechet_distance


def test_frechet_distance_of_a_set_with_itself_is_zero():
    x = np.random.default_rng(0).normal(size=(500, 6))
    assert frechet_distance(x, x) == pytest.approx(0, abs=1e-8)


def test_frechet_distance_matches_the_closed_form_for_gaussians():
    # N(0, I) vs N(m, s^2 I) in d dims: |m|^2 + d (1 - s)^2
    g = np.random.default_rng(1)
    d, n = 4, 200000
    a = g.normal(size=(n, d))
    b = g.normal(size=(n, d)) * 2.0 + 3.0
    assert frechet_distance(a, b) == pytest.approx(d * 9 + d * (1 - 2) ** 2, rel=0.02)
