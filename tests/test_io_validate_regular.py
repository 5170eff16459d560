"""build_table's shortcut for whole frames of every target in one order (``_regular_rows``).

It must give exactly :func:`frame_runs` on such tables and decline every table where a
general check (order, duplicates, time) could have something to say.
"""

import numpy as np
import pytest

# private on purpose: the frame-run detection the validator uses; read_targets reaches it only through whole
# files
from metro.metrology._io._table import frame_runs
from metro.metrology._io._validate import _regular_rows

N_FRAMES, N_IDS = 50, 8


def _regular():
    frame = np.repeat(np.arange(N_FRAMES) * 2 + 5, N_IDS)
    time_s = np.repeat(np.arange(N_FRAMES) * 0.01, N_IDS)
    codes = np.tile(np.array([3, 1, 0, 2, 7, 6, 5, 4]), N_FRAMES)
    return frame, time_s, codes


def test_whole_frames_give_frame_runs():
    frame, time_s, codes = _regular()
    for mine, reference in zip(_regular_rows(frame, time_s, codes, N_IDS), frame_runs(frame), strict=True):
        np.testing.assert_array_equal(mine, reference)
        assert mine.dtype == reference.dtype


def _with(column: str, row: int, value):
    frame, time_s, codes = _regular()
    columns = {"frame": frame, "time": time_s, "codes": codes}
    columns[column] = columns[column].copy()
    columns[column][row] = value
    return columns["frame"], columns["time"], columns["codes"]


@pytest.mark.parametrize(("name", "arrays"), [
    ("duplicate id", _with("codes", 20, 1)),
    ("another order in one frame", (_regular()[0], _regular()[1],
                                    np.r_[_regular()[2][:16], [1, 3], _regular()[2][18:]])),
    ("time differs within a frame", _with("time", 21, 0.5)),
    ("time not increasing", (_regular()[0], np.repeat(np.r_[0.0, 0.0, np.arange(2, N_FRAMES) * 0.01], N_IDS),
                             _regular()[2])),
    ("frame split", _with("frame", 21, 999)),
    ("frames out of order", (np.repeat(np.r_[7, 5, np.arange(2, N_FRAMES) * 2 + 5], N_IDS), _regular()[1],
                             _regular()[2])),
    ("missing target", tuple(a[:-1] for a in _regular())),
    ("NA code", _with("codes", 3, -1)),
])
def test_anything_else_is_declined(name, arrays):
    assert _regular_rows(*arrays, N_IDS) is None


def test_fewer_distinct_ids_than_a_frame_is_declined():
    frame, time_s, codes = _regular()
    assert _regular_rows(frame, time_s, codes, N_IDS + 1) is None
