"""TargetTable.target_ids / frames from the cached row index equal the direct pandas/numpy answers."""

from __future__ import annotations

import numpy as np
import pandas as pd

from metro.metrology import TargetTable, read_targets


def _direct(table):
    return [str(t) for t in pd.unique(table.data["target_id"])], np.unique(table.data["frame"].to_numpy())


def test_first_appearance_order_with_a_target_missing_in_the_first_frame(rng):
    ids = ["B1", "B2", "B3", "P1"]
    visible = np.ones((6, 4), bool)
    visible[0, 0] = False  # B1 first appears after B2
    visible[:, 3] = False  # P1 never seen
    table = TargetTable.from_arrays(np.arange(6) * 2, np.arange(6) * 0.1, ids, rng.normal(size=(6, 4, 3)),
                                    visible=visible)
    assert table._index_valid()
    ids_direct, frames_direct = _direct(table)
    assert table.target_ids == ids_direct == ["B2", "B3", "B1"]
    np.testing.assert_array_equal(table.frames, frames_direct)


def test_unsorted_file_rows(tmp_path):
    path = tmp_path / "points.csv"
    path.write_text("Frame,Time [s],Point ID,X [mm],Y [mm],Z [mm]\n"
                    "1,0.01,B2,1,2,3\n1,0.01,B1,4,5,6\n0,0.00,B1,1,2,3\n0,0.00,B3,2,3,4\n", encoding="utf-8")
    table = read_targets(path)
    assert table._index_valid()
    ids_direct, frames_direct = _direct(table)
    assert table.target_ids == ids_direct
    np.testing.assert_array_equal(table.frames, frames_direct)
    frames = table.frames
    frames[0] = 99  # a copy: the cache is not modified
    np.testing.assert_array_equal(table.frames, frames_direct)


def _regular_and_gappy(rng):
    """The ids and two tables of them: every frame complete (with sigmas), and one target missing once."""
    ids = ["B1", "B2", "B3", "P1"]
    xyz = rng.normal(size=(7, 4, 3))
    visible = np.ones((7, 4), bool)
    regular = TargetTable.from_arrays(np.arange(7), np.arange(7) * 0.1, ids, xyz,
                                      sigma_mm=rng.uniform(0.001, 0.01, (7, 4)))
    visible[2, 1] = False
    gappy = TargetTable.from_arrays(np.arange(7), np.arange(7) * 0.1, ids, xyz, visible=visible)
    return ids, regular, gappy


def test_component_layout_equals_the_transposed_dense_arrays(rng):
    ids, regular, gappy = _regular_and_gappy(rng)
    for table in (regular, gappy):
        for wanted in (ids, ["P1", "B1", "B2", "B3"], ["B2", "X9"]):
            dense = table.as_arrays(wanted)
            frame, time_s, components, sigma = table._dense(wanted, components_first=True)
            np.testing.assert_array_equal(frame, dense.frame)
            np.testing.assert_array_equal(time_s, dense.time_s)
            np.testing.assert_array_equal(components, dense.xyz_mm.transpose(2, 1, 0))
            np.testing.assert_array_equal(sigma, dense.sigma_mm.transpose(2, 1, 0))


def test_frame_columns_equal_the_dense_arrays(rng):
    # the pose code's per-coordinate (F, n) columns: views of the table's own columns when every
    # frame lists the requested targets in their order, else the dense arrays' columns
    ids, regular, gappy = _regular_and_gappy(rng)
    for table in (regular, gappy):
        for wanted in (ids, ["P1", "B1", "B2", "B3"], ["B2", "X9"], ["B1", "B2"]):
            dense = table.as_arrays(wanted)
            frame, time_s, xyz_columns, sigma_columns = table._frame_columns(wanted)
            np.testing.assert_array_equal(frame, dense.frame)
            np.testing.assert_array_equal(time_s, dense.time_s)
            np.testing.assert_array_equal(np.stack(xyz_columns, axis=-1), dense.xyz_mm)
            np.testing.assert_array_equal(np.stack(sigma_columns, axis=-1), dense.sigma_mm)
    frame, time_s, xyz_columns, _ = regular._frame_columns(ids)
    assert np.shares_memory(xyz_columns[0], regular.data["x_mm"].to_numpy())  # no copy of the run
