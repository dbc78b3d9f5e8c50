"""An unpaced replay logs the frequent messages column-wise: it must give the rows the
one-message-at-a-time logger gives, for a sim recording and for one without truth."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from rrd_rows import temporal_columns

from bench.mavlink.tlog import TlogReader, TlogWriter
from bench.view.replay import replay_frames_unpaced
from bench.view.viewer import Viewer, ViewerOutput


def _rrd_one_at_a_time(tlog: Path, rrd: Path) -> Path:
    viewer = Viewer(ViewerOutput("rrd", rrd_path=rrd), name="rows")
    try:
        frames = [frame for _, _, frame in TlogReader(tlog).frames()]
        for at in range(0, len(frames), 500):
            viewer.logger.log_frames(frames[at:at + 500])
    finally:
        viewer.close()
    return rrd


def _rrd_by_columns(tlog: Path, rrd: Path) -> Path:
    viewer = Viewer(ViewerOutput("rrd", rrd_path=rrd), name="columns")
    try:
        replay_frames_unpaced(viewer.logger, TlogReader(tlog))
    finally:
        viewer.close()
    return rrd


def _assert_same_rows(expected: Path, actual: Path) -> None:
    want, got = temporal_columns(expected), temporal_columns(actual)
    assert sorted(got) == sorted(want), f"entities differ: {sorted(set(got) ^ set(want))}"
    for entity, columns in want.items():
        for name, values in columns.items():
            mine = got[entity][name]
            assert len(mine) == len(values), f"{entity} {name}: {len(mine)} rows, expected {len(values)}"
            if "quaternion" in name.lower():   # numpy's vectorised sin/cos: within an ulp of libm's
                assert np.allclose(np.array(mine, float), np.array(values, float), rtol=0, atol=1e-15), entity
            else:
                assert mine == values, f"{entity} {name}: the column-wise replay logged other values"


def test_columns_give_the_rows_of_a_ride(ride_recording, tmp_path):
    tlog, _ = ride_recording
    _assert_same_rows(_rrd_one_at_a_time(tlog, tmp_path / "rows.rrd"), _rrd_by_columns(tlog, tmp_path / "cols.rrd"))


def test_columns_give_the_rows_of_a_recording_without_truth(ride_recording, tmp_path):
    tlog, _ = ride_recording
    robot = tmp_path / "no-truth.tlog"
    with TlogWriter(robot) as writer:
        for record in TlogReader(tlog):
            if record.msg.get_type() != "PLANT_TRUTH":
                writer.write(record.time_us, record.frame)
    rows, cols = _rrd_one_at_a_time(robot, tmp_path / "rows.rrd"), _rrd_by_columns(robot, tmp_path / "cols.rrd")
    assert "/world/robot/chassis" in temporal_columns(cols), "no pose from the estimate without truth"
    _assert_same_rows(rows, cols)
