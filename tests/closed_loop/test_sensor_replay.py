"""A sensor-level ride from the command line, its recording replayed into the firmware at
sensor level (and, from its RAW_IMU, at HIL level) and into rerun."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bench.hil.replay import ReplayError
from bench.hil.sensor_replay import read_sensor_recording, replay_sensors_into_sim

pytestmark = pytest.mark.sim

BENCH = [sys.executable, "-m", "bench.cli"]


def _bench(*args: str, timeout_s: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*BENCH, *args], capture_output=True, text=True, timeout=timeout_s)


@pytest.fixture(scope="module")
def ride(tmp_path_factory, firmware):
    """`bench ride --inject sensors --json`, 2 s, the speed hold off (TRIM_RATE 0: in an open-loop
    replay nothing answers its output, so it would amplify any difference); its summary and tlog."""
    record = tmp_path_factory.mktemp("sensor-replay") / "ride.tlog"
    done = _bench("ride", "--inject", "sensors", "--duration", "2", "--json", "--firmware", str(firmware),
                  "--set", "TRIM_RATE=0", "--record", str(record))
    assert done.returncode == 0, f"bench ride --inject sensors failed: {done.stderr}"
    return json.loads(done.stdout), record


def test_the_command_line_rides_at_sensor_level_and_summarises_it(ride):
    summary, record = ride
    assert summary["balanced"], f"the sensor-level ride fell: {summary}"
    assert 195 <= summary["steps"] <= 200, f"{summary['steps']} steps summarised in 2 s"
    assert summary["est_rms_deg"] is not None and summary["max_step_cycles"], f"summary {summary}"
    assert summary["params"]["TELEM_HZ"] == 100, "the sensor level asks for BALANCE_STATE at every step"
    assert record.stat().st_size > 10_000, f"the recording {record} is {record.stat().st_size} bytes"


def test_a_replay_into_the_same_firmware_at_sensor_level_is_bit_exact(ride, firmware):
    _, record = ride
    done = _bench("replay", str(record), "--into", "sim", "--firmware", str(firmware), "--json")
    assert done.returncode == 0, f"the replay diverged or failed: {done.stdout} {done.stderr}"
    report = json.loads(done.stdout)
    recording = read_sensor_recording(record)
    assert report["source"] == "BENCH_SENSOR_READ", f"replayed as {report['source']}, not at sensor level"
    assert report["steps"] == len(recording.reads) and report["compared"] == len(recording.states), report
    assert all(d["max_abs"] == 0 for d in report["fields"].values()), f"differences: {report['fields']}"
    assert {"pwm_left", "pwm_right", "estimate", "output"} <= set(report["fields"]), sorted(report["fields"])


def test_a_changed_gain_shows_as_the_first_divergent_step(ride, firmware):
    _, record = ride
    report = replay_sensors_into_sim(record, firmware=firmware, overrides={"PID_P": 1500.0})
    assert not report.passed, "PID_P 1500 against a ride at the default did not diverge"
    first = report.first_divergence
    assert "estimate" not in first["fields"], f"the filter's estimate changed with a PID gain: {first}"
    assert {"p_term", "output"} & set(first["fields"]), f"first divergence: {first}"
    assert report.fields["estimate"]["max_abs"] == 0, "the replayed reads changed the estimate"


def test_the_same_recording_replays_at_hil_level_from_its_raw_imu(ride, firmware):
    """What the firmware read (RAW_IMU) goes into HIL mode as a robot recording does, without the
    reads normal mode ran no step on (the accelerometer still turning on): the same steps, bit
    for bit, so a sensor-level ride's difference from the HIL level lies in the loop, not the
    firmware's arithmetic."""
    _, record = ride
    done = _bench("replay", str(record), "--into", "sim", "--inject", "hil", "--firmware", str(firmware), "--json")
    assert done.returncode == 0, f"the HIL-level replay diverged or failed: {done.stdout} {done.stderr}"
    report = json.loads(done.stdout)
    assert report["source"] == "RAW_IMU", f"--inject hil replayed {report['source']}"
    assert report["compared"] >= 195, f"only {report['compared']} steps compared"
    assert all(d["max_abs"] == 0 for d in report["fields"].values()), f"differences: {report['fields']}"


def test_the_recording_views_in_rerun(ride, tmp_path):
    _, record = ride
    rrd = tmp_path / "ride.rrd"
    done = _bench("replay", str(record), "--rrd", str(rrd))
    assert done.returncode == 0, f"bench replay --rrd failed: {done.stderr}"
    assert rrd.stat().st_size > 10_000, f"the rrd is {rrd.stat().st_size} bytes"


def test_a_sensor_level_ride_goes_into_rerun_as_it_rides(tmp_path, firmware):
    rrd = tmp_path / "live.rrd"
    done = _bench("ride", "--inject", "sensors", "--duration", "0.5", "--firmware", str(firmware),
                  "--record", str(tmp_path / "live.tlog"), "--rrd", str(rrd))
    assert done.returncode == 0, f"bench ride --inject sensors --rrd failed: {done.stderr}"
    assert rrd.stat().st_size > 5_000, f"the live rrd is {rrd.stat().st_size} bytes"


def test_a_hil_recording_is_not_replayed_at_sensor_level(tmp_path, firmware):
    from bench.hil.ride import RideSpec, run_ride

    record = tmp_path / "hil.tlog"
    run_ride(RideSpec(firmware=firmware, duration_s=0.2, record=record))
    with pytest.raises(ReplayError, match="not a sensor-level recording"):
        replay_sensors_into_sim(record, firmware=firmware, overrides={})
    done = _bench("replay", str(record), "--into", "/dev/null", "--inject", "sensors")
    assert done.returncode != 0 and "--into sim" in done.stderr, f"bench replay said {done.stderr}"
