"""Instrument model (standard vs bound), expanded uncertainty, J S J^T."""

from __future__ import annotations

import math

import numpy as np
import pytest

from metro.metrology import InstrumentModel, MetrologyError, expanded_uncertainty

# private on purpose: the propagation steps checked one by one; derive_poses returns only their product
from metro.metrology._uncertainty import covariance_from_jacobian, target_sigma


def test_instrument_figure_standard_and_bound():
    point = np.array([[0.0], [3000.0], [4000.0]])  # 5 m from the camera
    standard = InstrumentModel()
    bound = InstrumentModel(kind="bound")
    assert standard.figure_mm(point)[0] == pytest.approx(0.005 + 0.010 * 5)
    assert standard.standard_uncertainty_mm(point)[0] == pytest.approx(0.055)
    assert bound.standard_uncertainty_mm(point)[0] == pytest.approx(0.055 / math.sqrt(3))
    record = bound.assumption()
    assert record["kind"] == "bound"
    assert record["divisor"] == pytest.approx(math.sqrt(3))
    assert record["coverage_factor"] == 2.0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"kind": "uniform"}, "expected 'standard' or 'bound'"),
    ({"constant_mm": -1.0}, "must be >= 0"),
])
def test_instrument_rejects_bad_values(kwargs, match):
    with pytest.raises(MetrologyError, match=match):
        InstrumentModel(**kwargs)


def test_export_sigmas_win_over_the_instrument():
    xyz = np.zeros((3, 2, 1))
    exported = np.full((3, 2, 1), np.nan)
    exported[:, 0] = 0.002
    sigma, from_instrument = target_sigma(xyz, exported, InstrumentModel())
    assert sigma[:, 0, 0].tolist() == [0.002] * 3
    assert sigma[:, 1, 0].tolist() == pytest.approx([0.005] * 3)
    assert from_instrument[:, 1].all()
    assert not from_instrument[:, 0].any()


def test_covariance_and_expanded_uncertainty(rng):
    jac = rng.normal(size=(5, 6, 12))
    sigma = rng.uniform(0.001, 0.01, size=(3, 4, 5))
    cov = covariance_from_jacobian([jac], [sigma])
    flat = sigma.transpose(2, 1, 0).reshape(5, 12)
    expected = np.einsum("cai,ci,cbi->cab", jac, flat**2, jac)
    np.testing.assert_allclose(cov, expected, rtol=1e-12)
    np.testing.assert_allclose(expanded_uncertainty(cov), 2 * np.sqrt(np.diagonal(expected, 0, 1, 2)))
