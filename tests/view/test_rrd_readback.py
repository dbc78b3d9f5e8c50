"""A recorded ride into an .rrd: the entities, one row per step, the values and the layout."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader
from rrd_rows import row_counts, scalars_by_step, temporal_columns

from bench.cli import main
from bench.mavlink.tlog import TlogReader

BENCH = [sys.executable, "-m", "bench.cli"]
PER_STEP_ENTITIES = [
    "pitch_deg/truth", "pitch_deg/estimate", "pitch_deg/accel", "rate_deg_s/gyro", "rate_deg_s/bias",
    "pwm/left", "pwm/right", "pid/p", "pid/i", "pid/d", "pid/output", "filter/variance_rad2", "filter/std_deg",
    "firmware/step_us", "imu_counts/accel_x", "imu_counts/gyro_y",
    "world/robot", "world/robot/chassis", "world/robot/chassis/wheel_left", "world/robot/chassis/wheel_right",
]


@pytest.fixture(scope="module")
def ride_rrd(ride_recording, tmp_path_factory) -> tuple[Path, Path, int]:
    """The ride recording replayed into an .rrd: (tlog, rrd, steps)."""
    tlog, steps = ride_recording
    rrd = tmp_path_factory.mktemp("view-rrd") / "ride.rrd"
    assert main(["replay", str(tlog), "--rrd", str(rrd)]) == 0, "bench replay --rrd failed"
    return tlog, rrd, steps


def test_every_per_step_signal_has_one_row_per_step(ride_rrd):
    _, rrd, steps = ride_rrd
    counts = row_counts(rrd)
    wrong = {entity: counts.get(f"/{entity}") for entity in PER_STEP_ENTITIES if counts.get(f"/{entity}") != steps}
    assert not wrong, f"entities without exactly one row for each of the {steps} steps: {wrong}"


def test_steps_and_simulated_time_are_the_ride_s(ride_rrd):
    _, rrd, steps = ride_rrd
    rows = temporal_columns(rrd)["/pitch_deg/truth"]
    assert rows["step"] == list(range(steps)), "the step axis is not 0, 1, ... steps-1 for the truth"
    assert [t.total_seconds() for t in rows["sim_time"]][:3] == pytest.approx([0.0, 0.01, 0.02]), (
        "sim_time of the truth is not step x LOOP_MS")


def test_pitch_is_logged_in_degrees_from_the_recording(ride_rrd):
    tlog, rrd, _ = ride_rrd
    truth = [r.msg for r in TlogReader(tlog) if r.msg.get_type() == "PLANT_TRUTH"]
    logged = scalars_by_step(rrd, "/pitch_deg/truth")
    expected = {n: math.degrees(msg.pitch) for n, msg in enumerate(truth)}
    assert logged == pytest.approx(expected), "pitch_deg/truth is not PLANT_TRUTH.pitch in degrees, step by step"


def test_statustext_and_firmware_heartbeats_are_logged(ride_rrd):
    tlog, rrd, _ = ride_rrd
    texts = [r.msg.text for r in TlogReader(tlog) if r.msg.get_type() == "STATUSTEXT"]
    logged = [row[0] for row in temporal_columns(rrd)["/log"]["TextLog:text"]]
    assert logged == texts, "the text log does not hold the recording's STATUSTEXT, in order"


def test_the_rrd_carries_the_default_layout(ride_rrd):
    _, rrd, _ = ride_rrd
    assert RrdReader(rrd).blueprints(), "no blueprint in the .rrd: the first view would be rerun's guess"


def test_ride_with_rrd_records_the_same_tlog_as_without(tmp_path, firmware, bench_target):
    if not bench_target.is_sim:
        pytest.skip("rides the simavr target")
    ride = [*BENCH, "ride", "--duration", "1", "--firmware", str(firmware), "--json", "--record"]
    plain, viewed, rrd = tmp_path / "plain.tlog", tmp_path / "viewed.tlog", tmp_path / "viewed.rrd"
    subprocess.run([*ride, str(plain)], check=True, capture_output=True, timeout=60)
    done = subprocess.run([*ride, str(viewed), "--rrd", str(rrd)], check=True, capture_output=True, timeout=60,
                          text=True)
    assert plain.read_bytes() == viewed.read_bytes(), "bench ride --rrd changed the ride's recording"
    assert row_counts(rrd).get("/pitch_deg/truth") == 100, (
        f"the viewer did not follow the whole ride: {done.stderr}")
