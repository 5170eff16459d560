"""Today's pose path and uncoded tracker give the results of the release before them.

tests/data/pose_reference.npz holds the corpus of tests/pose_corpus.py run on the code
of commit ef1b5b3 (the per-block NumPy pose path and the per-epoch tracking loop;
``tools/make_pose_reference.py``). Tolerances: poses 1e-9 mm and 1e-9 deg; each
covariance entry within 1e-9 of ``sqrt(C_ii C_jj)`` (its scale: 1e-9 in correlation);
U within 1e-9 relative; flags, warnings and the non-numeric parameters exact; uncoded
targets: the same rows, IDs and points.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pose_corpus import pose_cases, uncoded_cases, warning_text

REFERENCE = Path(__file__).resolve().parent / "data" / "pose_reference.npz"


@pytest.fixture(scope="module")
def reference():
    with np.load(REFERENCE) as stored:
        return {key: stored[key] for key in stored.files}


def _close_numbers(actual, expected, path="parameters"):
    """Equal JSON trees, numbers to 1e-9 relative (plus 1e-15 absolute for zeros)."""
    if isinstance(expected, dict):
        assert sorted(actual) == sorted(expected), path
        for key in expected:
            _close_numbers(actual[key], expected[key], f"{path}.{key}")
    elif isinstance(expected, list):
        assert len(actual) == len(expected), path
        for k, (a, e) in enumerate(zip(actual, expected, strict=True)):
            _close_numbers(a, e, f"{path}[{k}]")
    elif isinstance(expected, float) and not isinstance(expected, bool):
        assert actual == pytest.approx(expected, rel=1e-9, abs=1e-15), path
    else:
        assert actual == expected, path


@pytest.mark.parametrize("name", list(pose_cases()))
def test_poses_equal_the_previous_release(reference, name):
    from metro.metrology import derive_poses

    table, base_ids, platform_ids, kwargs = pose_cases()[name]
    series = derive_poses(table, base_ids, platform_ids, **kwargs)
    key = f"pose/{name}/"
    np.testing.assert_array_equal(series.flags, reference[key + "flags"])
    expected = reference[key + "poses"]
    np.testing.assert_array_equal(np.isnan(series.poses), np.isnan(expected))
    np.testing.assert_allclose(series.poses, expected, rtol=0, atol=1e-9, equal_nan=True)  # mm and deg
    if key + "covariance" in reference:
        covariance = reference[key + "covariance"]
        finite = np.isfinite(covariance).all(axis=(1, 2))
        assert finite.sum() > 0.9 * np.isfinite(expected).all(axis=1).sum()
        np.testing.assert_array_equal(np.isfinite(series.covariance).all(axis=(1, 2)), finite)
        scale = np.sqrt(np.abs(np.einsum("fii->fi", covariance[finite])))
        scale = scale[:, :, None] * scale[:, None, :]
        np.testing.assert_allclose(series.covariance[finite] / scale, covariance[finite] / scale, rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(series.expanded_uncertainty, reference[key + "expanded"], rtol=1e-9,
                                   equal_nan=True)
    else:
        assert series.covariance is None
    assert warning_text(series.warnings) == str(reference[key + "warnings"])
    _close_numbers(json.loads(json.dumps(series.parameters, sort_keys=True)),
                   json.loads(str(reference[key + "parameters"])))


@pytest.mark.parametrize("name", list(uncoded_cases()))
def test_uncoded_assignments_equal_the_previous_release(reference, name):
    import importlib.util

    from metro.metrology import assign_target_ids

    spec = importlib.util.spec_from_file_location(
        "make_pose_reference", Path(__file__).resolve().parent.parent / "tools" / "make_pose_reference.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    table, layout = uncoded_cases()[name]
    result = assign_target_ids(table, layout)
    key = f"uncoded/{name}/"
    ids = list(layout.target_ids)
    np.testing.assert_array_equal(result.data["frame"].to_numpy(), reference[key + "frame"])
    np.testing.assert_array_equal([ids.index(t) for t in result.data["target_id"]], reference[key + "target"])
    np.testing.assert_array_equal(tool.point_in_epoch(table, result), reference[key + "point"])
    assert warning_text(result.warnings) == str(reference[key + "warnings"])
