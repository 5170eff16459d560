"""Commanded vs measured: interpolation by time, span, clock alignment (shared, offset, xcorr)."""

from __future__ import annotations

import numpy as np
import pytest

from metro.kinematics import Trajectory
from metro.metrology import AlignmentWarning, MetrologyError, PoseSeries, compute_pose_errors, parse_alignment


def sine(time_s, lag_s=0.0):
    t = time_s - lag_s
    poses = np.zeros((t.shape[0], 6))
    poses[:, 0] = 20.0 * np.sin(2 * np.pi * 0.5 * t)
    poses[:, 1] = 10.0 * np.cos(2 * np.pi * 0.3 * t)
    poses[:, 2] = 600.0 + 5.0 * np.sin(2 * np.pi * 0.2 * t)
    poses[:, 5] = 2.0 * np.sin(2 * np.pi * 0.4 * t)
    return poses


def measured_series(time_s, poses, flags=None):
    return PoseSeries(frame=np.arange(time_s.shape[0]), time_s=time_s, poses=poses, flags=flags)


def test_shared_clock_errors_and_span():
    commands = Trajectory(np.arange(0, 10.0, 0.001), sine(np.arange(0, 10.0, 0.001)))
    time_s = np.arange(-0.5, 10.5, 0.01)
    offset = np.array([0.05, -0.02, 0.01, 0.0, 0.0, 0.003])
    flags = np.zeros(time_s.shape[0], np.uint32)
    flags[500] = 1
    series = measured_series(time_s, sine(time_s) + offset, flags)
    errors = compute_pose_errors(series, commands)
    inside = (time_s >= 0) & (time_s <= commands.time_s[-1])
    assert errors.alignment == "shared-clock"
    assert errors.offset_s == 0.0
    np.testing.assert_array_equal(errors.valid, inside & (np.arange(time_s.shape[0]) != 500))
    np.testing.assert_allclose(errors.error[errors.valid], np.broadcast_to(offset, (errors.valid.sum(), 6)),
                               atol=2e-4)  # linear interpolation of a 1 kHz command
    assert np.isnan(errors.error[~errors.valid]).all()
    assert np.isnan(errors.commanded[~inside]).all()
    assert any("outside the commanded span" in note for note in errors.notes)


def test_known_offset_and_xcorr_recover_a_clock_shift():
    commands = Trajectory(np.arange(0, 20.0, 0.002), sine(np.arange(0, 20.0, 0.002)))
    time_s = np.arange(1.0, 19.0, 0.01)
    shift = 0.137  # commanded clock - measurement clock
    series = measured_series(time_s, sine(time_s + shift))
    known = compute_pose_errors(series, commands, align=f"offset={shift}")
    assert known.alignment == "offset"
    assert np.abs(known.error[known.valid]).max() < 1e-3
    with pytest.warns(AlignmentWarning, match="also absorbs real dynamic lag"):
        estimated = compute_pose_errors(series, commands, align="xcorr")
    assert estimated.offset_s == pytest.approx(shift, abs=1e-3)
    assert "absorbs real dynamic lag" in estimated.notes[0]
    unaligned = compute_pose_errors(series, commands)
    assert np.abs(unaligned.error[unaligned.valid, 0]).max() > 1.0


@pytest.mark.parametrize(("spec", "expected"), [
    ("shared-clock", ("shared-clock", None)), ("xcorr", ("xcorr", None)),
    ("offset=0.25", ("offset", 0.25)), ("-0.1", ("offset", -0.1)), (0.5, ("offset", 0.5)),
])
def test_parse_alignment(spec, expected):
    assert parse_alignment(spec) == expected


def test_bad_alignment_is_named():
    with pytest.raises(MetrologyError, match="expected shared-clock, xcorr or offset=SECONDS"):
        parse_alignment("offset=soon")
