"""Replay of recorded rides back into the firmware under test, open loop, with a diff."""
from __future__ import annotations

import random
from pathlib import Path

import pytest

import protocol
from bench.hil.replay import ReplayError, read_recording, replay_into
from bench.hil.ride import RideSpec, run_ride
from bench.mavlink.tlog import TlogReader, TlogWriter


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, bench_target, firmware):
    """A 2 s bench ride with R_ANGLE = 0.05, recorded (the simulated target: its plant's truth is recorded).

    The speed hold is off (TRIM_RATE = 0): its setpoint feeds on the firmware's own output, so
    in an open-loop replay, where no plant answers the output, it amplifies any difference
    (a changed R_ANGLE of 0.02 % reaches 10 PWM in a second) and no tolerance would hold."""
    if not bench_target.is_sim:
        pytest.skip("needs the simavr target (--bench-target sim)")
    path = tmp_path_factory.mktemp("replay") / "ride.tlog"
    run_ride(RideSpec(firmware=firmware, duration_s=2.0, overrides={"R_ANGLE": 0.05, "TRIM_RATE": 0}, record=path))
    return path


def _replay(path, firmware, **kwargs):
    return replay_into(Path(path), "sim", baud=1_000_000, firmware=firmware, overrides=kwargs.pop("overrides", {}),
                       **kwargs)


def test_replay_into_the_same_firmware_is_bit_exact(recorded, firmware):
    report = _replay(recorded, firmware)
    assert report.steps == report.compared == 200, f"{report.compared} of {report.steps} steps compared"
    assert report.passed and report.first_divergence is None, f"replay diverged: {report.first_divergence}"
    assert all(d["max_abs"] == 0 for d in report.fields.values()), f"differences: {report.fields}"


def test_parameters_come_from_the_recording(recorded, firmware):
    report = _replay(recorded, firmware)
    assert report.params["R_ANGLE"] == pytest.approx(0.05), f"R_ANGLE {report.params['R_ANGLE']} not the ride's"


def test_a_changed_parameter_names_the_first_divergent_step_and_fields(recorded, firmware):
    report = _replay(recorded, firmware, overrides={"R_ANGLE": 0.03})
    assert not report.passed, "R_ANGLE 0.03 against a ride at 0.05 did not diverge"
    first = report.first_divergence
    assert first["step"] == 0 and "estimate" in first["fields"], f"first divergence: {first}"
    assert report.fields["estimate"]["max_abs"] > 0 and report.fields["estimate"]["rms"] > 0, report.fields


def test_tolerance_accepts_small_differences(recorded, firmware):
    report = _replay(recorded, firmware, overrides={"R_ANGLE": 0.0501}, tolerance=1.0)
    assert report.passed, f"tolerance 1.0 refused {report.first_divergence}"


def _as_robot_recording(bench_tlog: Path, out: Path, jitter_us: int = 0) -> None:
    """What the real robot records: RAW_IMU (from the firmware) and BALANCE_STATE, no HIL frames,
    stamps as the firmware's own clock gives them (jittered by its 4 us resolution)."""
    d = protocol.dialect()
    firmware_mav = d.MAVLink(None, srcSystem=1, srcComponent=1)
    rng = random.Random(2)
    with TlogWriter(out) as log:
        for record in TlogReader(bench_tlog):
            msg = record.msg
            kind = msg.get_type()
            if kind == "BALANCE_HIL_IMU":
                raw = d.MAVLink_raw_imu_message(msg.time_usec + rng.choice((0, jitter_us)),
                                                msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro,
                                                0, 0, 0, 0, 0)
                log.write(record.time_us, raw.pack(firmware_mav))
            elif kind in ("BALANCE_STATE", "PARAM_VALUE"):
                log.write(record.time_us, record.frame)


def test_robot_recording_replays_from_raw_imu(recorded, firmware, tmp_path):
    robot = tmp_path / "robot.tlog"
    _as_robot_recording(recorded, robot)
    report = _replay(robot, firmware)
    assert report.source == "RAW_IMU", f"replayed from {report.source}"
    assert report.passed and report.compared == 200, f"robot replay: {report.first_divergence}, {report.compared}"


def test_robot_recording_without_every_step_is_refused(recorded, tmp_path):
    """RAW_DIV 4 (RAW_IMU every 4th step, a ground station's slower stream) cannot be replayed step by step."""
    every_step, robot = tmp_path / "every_step.tlog", tmp_path / "robot.tlog"
    _as_robot_recording(recorded, every_step)
    d = protocol.dialect()
    every_4th = d.MAVLink_param_value_message(b"RAW_DIV", 4.0, d.MAV_PARAM_TYPE_UINT8, 25, 24)
    with TlogWriter(robot) as log:
        for record in TlogReader(every_step):
            log.write(record.time_us, record.frame)
        log.write(record.time_us, every_4th.pack(d.MAVLink(None, srcSystem=1, srcComponent=1)))
    with pytest.raises(ReplayError, match=r"every 4th step only \(RAW_DIV 4\).*record with RAW_DIV 1"):
        _replay(robot, None)


def test_robot_clock_jitter_gets_the_dt_the_firmware_used(recorded, firmware, tmp_path):
    """Normal mode uses LOOP_MS as dt within 5 %: the replay rebuilds the same dts from jittered stamps."""
    robot = tmp_path / "robot.tlog"
    _as_robot_recording(recorded, robot, jitter_us=4)
    recording = read_recording(robot)
    assert len({b.time_us - a.time_us for a, b in zip(recording.samples, recording.samples[1:])}) > 1, "no jitter"
    report = _replay(robot, firmware)
    assert report.passed, f"jittered robot stamps diverged: {report.first_divergence}"


def test_truncated_recording_replays_up_to_the_damage(recorded, firmware, tmp_path):
    data = recorded.read_bytes()
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(data[: len(data) // 2 + 7])
    report = _replay(cut, firmware)
    assert report.damage and "truncated" in report.damage, f"damage not reported: {report.damage}"
    assert 0 < report.steps < 200 and report.passed, f"{report.steps} steps before the cut, {report.first_divergence}"


def test_a_file_without_samples_is_a_clear_error(tmp_path, firmware):
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    with pytest.raises(ReplayError, match="no BALANCE_HIL_IMU or RAW_IMU samples"):
        _replay(empty, firmware)


def test_cli_replay_into_exits_1_on_divergence_and_0_when_identical(recorded, firmware):
    import json
    import subprocess
    import sys

    base = [sys.executable, "-m", "bench.cli", "replay", str(recorded), "--into", "sim", "--firmware", str(firmware)]
    same = subprocess.run([*base, "--json"], capture_output=True, text=True, timeout=120)
    assert same.returncode == 0, f"identical replay exited {same.returncode}: {same.stderr}"
    assert json.loads(same.stdout)["passed"] is True, same.stdout
    changed = subprocess.run([*base, "--set", "R_ANGLE=0.03"], capture_output=True, text=True, timeout=120)
    assert changed.returncode == 1, f"diverging replay exited {changed.returncode}: {changed.stderr}"
    assert "first divergence at step 0" in changed.stdout and "estimate" in changed.stdout, changed.stdout


def _with_nan_estimates(bench_tlog: Path, out: Path, steps: set[int]) -> None:
    """The recording with BALANCE_STATE.estimate replaced by NaN at the given steps (CRCs redone):
    what a recording of a firmware whose filter blew up would hold."""
    d = protocol.dialect()
    mav = d.MAVLink(None, srcSystem=1, srcComponent=1)
    states = 0
    with TlogWriter(out) as log:
        for record in TlogReader(bench_tlog):
            msg = record.msg
            if msg.get_type() == "BALANCE_STATE" and msg.get_srcSystem() == 1:
                if states in steps:
                    msg.estimate = float("nan")
                    mav.seq = msg.get_seq()
                    log.write(record.time_us, msg.pack(mav))
                    states += 1
                    continue
                states += 1
            log.write(record.time_us, record.frame)


def test_nan_on_one_side_is_a_divergence(recorded, firmware, tmp_path):
    """abs(nan - x) > tolerance is False: a NaN must not pass as 'identical'."""
    poisoned = tmp_path / "nan.tlog"
    _with_nan_estimates(recorded, poisoned, {5, 6, 7})
    report = _replay(poisoned, firmware, tolerance=1.0)
    assert not report.passed, "NaN estimates in the recording replayed as within tolerance"
    assert (
        report.first_divergence["step"] == 5 and report.first_divergence["fields"]["estimate"]["recorded"] == "nan"
    ), f"first divergence: {report.first_divergence}"
    assert report.fields["estimate"]["nonfinite"] == 3, f"estimate: {report.fields['estimate']}"
    assert report.fields["estimate"]["max_abs"] < 1.0, "finite steps should still be compared as numbers"
