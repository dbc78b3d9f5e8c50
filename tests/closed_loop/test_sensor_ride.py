"""Rides at sensor level: the firmware's normal mode (I2C driver, its own schedule, PWM pins)
against the plant through the harness's sensor side channel (bench/hil/sensor_ride.py)."""
from __future__ import annotations

import math
import statistics

import pytest

from bench.hil.ride import RideSpec, run_ride
from bench.hil.runner import RideError
from bench.hil.sensor_ride import pair_with_steps
from bench.mavlink.mav import FIRMWARE_SYSTEM_ID
from bench.mavlink.tlog import TlogReader
from bench.sim.sensors import ACCEL, GYRO

pytestmark = pytest.mark.sim

ONE_G_COUNTS = 256        # ADXL345 full resolution: 256 counts/g
HIL_AGREEMENT_DEG = 1.0   # largest pitch difference from the HIL ride (measured 0.40 deg, upright, seed 1)
TRANSFER_US = (100, 200)  # a data read's transfer at 400 kHz, between the read's start and the step's (139-150 us)
EXPLAINED = 0.75          # the latency model cuts the mean difference by a quarter at least (measured 0.174 ->
                          # 0.103 deg)


def _telemetry(ride, kind: str) -> list:
    return [m.to_dict() for m in ride.runner.telemetry if m.get_type() == kind]


def _sensor_ride(firmware, tmp_path=None, name: str = "ride", **spec):
    record = tmp_path / f"{name}.tlog" if tmp_path is not None else None
    return run_ride(RideSpec(firmware=firmware, inject="sensors", record=record, **spec))


def _pitch_diffs_deg(sensor_ride, hil_log) -> list[float]:
    """|pitch at sensor level - pitch at HIL level| at each sensor-level step's gyro read."""
    period_s = sensor_ride.period_us / 1e6
    return [abs(math.degrees(step.pitch_rad - hil_log.pitch_rad[round(step.time_s / period_s)]))
            for step in sensor_ride.steps if round(step.time_s / period_s) < len(hil_log.pitch_rad)]


def _first_motor_changes(ride) -> list[tuple[object, object, object]]:
    """(gyro read, accelerometer read, first motor change after them) of each step whose PWM changed."""
    found, events = [], ride.events
    for i, event in enumerate(events[:-2]):
        if event.chip != GYRO or events[i + 1].chip != ACCEL:
            continue
        change = next((e for e in events[i + 2:] if e.chip == 0 or e.chip == GYRO), None)
        if change is not None and change.chip == 0:
            found.append((event, events[i + 1], change))
    return found


@pytest.fixture(scope="module")
def upright_rides(firmware):
    """The same robot, scenario and seed at sensor level and at HIL level, 5 s."""
    spec = dict(firmware=firmware, scenario="upright", duration_s=5.0, seed=1)
    return run_ride(RideSpec(inject="sensors", **spec)), run_ride(RideSpec(**spec)), spec


def test_a_sensor_level_ride_balances_and_follows_the_hil_ride(upright_rides):
    """The sensor level adds the I2C reads' timing and the actuation latency (the PWM reaches the
    plant when the firmware's step is done, not at the sample instant), so the pitch differs a
    little, step by step."""
    sensors, hil, _ = upright_rides
    steps = sensors.runner.steps
    assert len(steps) >= 490, f"only {len(steps)} steps in 5 s at sensor level"
    assert sensors.summary.balanced and sensors.runner.max_pitch_deg() < 10, (
        f"the robot fell at sensor level: {sensors.runner.max_pitch_deg():.1f} deg")
    diffs = _pitch_diffs_deg(sensors.runner, hil.runner.log)
    print(f"\nsensor level vs HIL: pitch differs by {max(diffs):.3f} deg at most, {statistics.mean(diffs):.3f} "
          f"deg on average; max pitch {sensors.runner.max_pitch_deg():.2f} deg")
    assert max(diffs) < HIL_AGREEMENT_DEG, (
        f"the sensor-level ride left the HIL one by {max(diffs):.2f} deg (bound {HIL_AGREEMENT_DEG} deg)")


def test_the_pwm_changes_when_the_firmwares_step_is_done(upright_rides):
    """From the accelerometer's read (the step's last) to the PWM change is the step's own
    step_us, measured by the firmware, plus the read's transfer at 400 kHz."""
    runner = upright_rides[0].runner
    states = {id(step): state for step, state in
              pair_with_steps(runner.steps, [m for m in runner.telemetry if m.get_type() == "BALANCE_STATE"],
                              runner.period_us, runner.offset_us)}
    by_read_us = {step.read_us: step for step in runner.steps}
    gaps = []
    for gyro, accel, change in _first_motor_changes(runner):
        state = states.get(id(by_read_us[gyro.time_us]))
        if state is not None:
            gaps.append(change.time_us - accel.time_us - state.step_us)
    assert len(gaps) > 100, f"only {len(gaps)} steps with a PWM change and a BALANCE_STATE"
    print(f"\nPWM change - accelerometer read - step_us: {min(gaps)}..{max(gaps)} us over {len(gaps)} steps")
    assert all(TRANSFER_US[0] <= gap <= TRANSFER_US[1] for gap in gaps), (
        f"the PWM changed {min(gaps)}..{max(gaps)} us after the read plus step_us, not the read's transfer "
        f"({TRANSFER_US[0]}..{TRANSFER_US[1]} us): the latency is not the firmware's step")


def test_the_actuation_latency_explains_most_of_the_difference_from_the_hil_level(upright_rides):
    """A HIL ride whose plant takes each PWM as late as the sensor-level ride measured it
    (DelayedActuation) comes closer to the sensor level. Most of what is left is the start: at
    sensor level the ADXL345 reads 0 for its turn-on time after the firmware configures it, so
    normal mode runs no control step on the first two reads and the loop starts two steps
    later; then the I2C timing (the accelerometer is read some 180 us after the gyro, and each
    step's PWM lands 1135-1242 us after its read, not at the median)."""
    sensors, hil, spec = upright_rides
    latency_us = statistics.median(change.time_us - gyro.time_us for gyro, _, change in
                                   _first_motor_changes(sensors.runner))
    delayed = run_ride(RideSpec(actuation_delay_s=latency_us * 1e-6, **spec))
    plain = statistics.mean(_pitch_diffs_deg(sensors.runner, hil.runner.log))
    late = statistics.mean(_pitch_diffs_deg(sensors.runner, delayed.runner.log))
    print(f"\nlatency {latency_us:.0f} us from the gyro read; mean pitch difference from the sensor level: "
          f"{plain:.3f} deg at HIL level, {late:.3f} deg with the latency")
    assert late < EXPLAINED * plain, (
        f"with the measured {latency_us:.0f} us latency the HIL ride is {late:.3f} deg from the sensor level, "
        f"against {plain:.3f} deg without it: the latency does not explain the difference")


def test_each_step_is_paired_with_its_own_telemetry(firmware):
    """The summary pairs each BALANCE_STATE with the step whose gyro read follows its stamp;
    paired the same way, each RAW_IMU (stamped like the step's BALANCE_STATE) carries exactly
    the counts the bench gave that step's gyro read."""
    ride = _sensor_ride(firmware, scenario="default", duration_s=2.0, seed=2)
    runner, summary = ride.runner, ride.summary
    raws = [m for m in runner.telemetry if m.get_type() == "RAW_IMU" and m.get_srcSystem() == FIRMWARE_SYSTEM_ID]
    assert len(raws) >= 195, f"{len(raws)} RAW_IMU in 2 s at RAW_DIV 1"
    assert summary.steps == len(runner.log.time_s) >= 195, f"{summary.steps} steps summarised in 2 s"
    assert summary.est_rms_deg is not None and summary.est_rms_deg < 10, f"estimate rms {summary.est_rms_deg}"
    pairs = pair_with_steps(runner.steps, raws, runner.period_us, runner.offset_us)
    assert len(pairs) == len(raws), f"{len(raws) - len(pairs)} RAW_IMU found no step"
    for step, raw in pairs:
        assert (raw.xgyro, raw.ygyro, raw.zgyro) == step.gyro_counts, (
            f"RAW_IMU of {raw.time_usec} us read {(raw.xgyro, raw.ygyro, raw.zgyro)}, but the bench gave "
            f"{step.gyro_counts} to the gyro read at {step.read_us} us it was paired with")


def test_two_sensor_level_rides_record_the_same_bytes(firmware, tmp_path):
    spec = dict(scenario="default", duration_s=2.0, seed=3)
    first = _sensor_ride(firmware, tmp_path, "first", **spec)
    second = _sensor_ride(firmware, tmp_path, "second", **spec)
    assert first.runner.steps == second.runner.steps, "the plant's steps differ between two identical rides"
    one, two = (tmp_path / "first.tlog").read_bytes(), (tmp_path / "second.tlog").read_bytes()
    first_difference = next((i for i, (a, b) in enumerate(zip(one, two)) if a != b), min(len(one), len(two)))
    assert one == two, (f"the recordings of two identical sensor-level rides differ ({len(one)} and {len(two)} "
                        f"bytes, first at byte {first_difference})")


def test_the_recording_holds_the_bench_records_and_the_firmware_telemetry_in_emulated_time(firmware, tmp_path):
    ride = _sensor_ride(firmware, tmp_path, scenario="default", duration_s=1.0, seed=1)
    records = list(TlogReader(tmp_path / "ride.tlog"))
    kinds = [r.msg.get_type() for r in records]
    steps = len(ride.runner.steps)
    assert kinds.count("PLANT_TRUTH") == steps, f"{kinds.count('PLANT_TRUTH')} PLANT_TRUTH for {steps} steps"
    # a gyro and an accelerometer read per step; the ride ends at the first read at or past its
    # end: the last step's gyro read, or its accelerometer read when the gyro's came just before
    reads = kinds.count("BENCH_SENSOR_READ")
    assert reads in (2 * steps - 1, 2 * steps), f"{reads} reads recorded for {steps} steps"
    assert "BENCH_MOTOR_OUTPUT" in kinds, "no motor output recorded"
    assert kinds.count("PARAM_VALUE") == len(ride.summary.params), "the parameters are not all in the recording"
    for kind in ("RAW_IMU", "BALANCE_STATE", "HEARTBEAT"):
        assert kind in kinds, f"no {kind} from the firmware in the recording"
    stamps = [r.time_us for r in records]
    assert stamps == sorted(stamps), "the recording's stamps go back in time"
    # a state sent before the first control step (while the ADXL345 turns on) carries stamp 0
    states = [r for r in records if r.msg.get_type() == "BALANCE_STATE" and r.msg.time_usec > 0]
    late_us = [record.time_us - record.msg.time_usec for record in states]
    print(f"\nBALANCE_STATE recorded {min(late_us)}-{max(late_us)} us after its step's stamp")
    assert all(0 <= late < 2 * ride.runner.period_us for late in late_us), (
        f"a BALANCE_STATE recorded {min(late_us)} to {max(late_us)} us after its own stamp: before its step, "
        f"or more than the step after it")


def test_a_live_tap_sees_the_bench_records_and_the_firmware_telemetry(firmware):
    """What a live viewer gets: the firmware's frames as they arrive and the bench's records on
    the firmware's clock, during the ride."""
    import protocol
    from bench.mavlink.frames import decode_frame

    parser, seen = protocol.dialect().MAVLink(None), []
    _sensor_ride(firmware, scenario="upright", duration_s=1.0,
                 taps=(lambda direction, frame: seen.append((direction, decode_frame(parser, frame).get_type())),))
    kinds = {kind for _, kind in seen}
    assert {"PLANT_TRUTH", "BENCH_SENSOR_READ", "BALANCE_STATE", "RAW_IMU"} <= kinds, f"the tap saw {sorted(kinds)}"
    truths = sum(1 for _, kind in seen if kind == "PLANT_TRUTH")
    assert truths >= 95, f"the tap saw {truths} PLANT_TRUTH in a 1 s ride"


def test_the_parameters_reach_the_firmware_through_its_own_eeprom_image(firmware):
    ride = _sensor_ride(firmware, scenario="upright", duration_s=1.0, overrides={"FILTER": 0, "TELEM_HZ": 50})
    assert ride.summary.params["FILTER"] == 0 and ride.summary.params["TELEM_HZ"] == 50, f"saved {ride.summary.params}"
    states = _telemetry(ride, "BALANCE_STATE")
    assert len(states) >= 40, f"{len(states)} BALANCE_STATE in 1 s at TELEM_HZ 50"
    assert {s["filter"] for s in states} == {0}, f"the ride ran filters {sorted({s['filter'] for s in states})}"


def _median_z_counts(ride) -> float:
    return statistics.median(m.zacc for m in ride.runner.telemetry if m.get_type() == "RAW_IMU")


def test_a_driver_reading_the_wrong_byte_order_is_caught_at_sensor_level(firmware):
    """The emulated chips with their data registers in the other byte order (as a driver bug
    would read them): the firmware's RAW_IMU no longer shows the plant's 1 g on z. The HIL
    level cannot see this: it hands the firmware whole counts, past the driver."""
    spec = dict(scenario="upright", duration_s=1.0, seed=1)
    good = _median_z_counts(_sensor_ride(firmware, **spec))
    swapped = _median_z_counts(_sensor_ride(firmware, harness_options={"imu_swap_bytes": True}, **spec))
    assert abs(good - ONE_G_COUNTS) < 20, f"the right byte order read {good} counts on z at rest"
    assert abs(swapped - ONE_G_COUNTS) > 100, (
        f"with the bytes swapped the firmware still read {swapped} counts on z: the defect went unseen")


@pytest.mark.parametrize("spec, why", [
    (dict(scenario="calibrated"), "--inject hil"),
    (dict(scenario="default", baud=115200), "1000000-baud"),
    (dict(scenario="default", target="/dev/null"), "--target sim"),
    (dict(scenario="default", inject="pins"), "choose one of hil, sensors"),
])
def test_what_a_sensor_level_ride_cannot_do_is_refused_with_the_way_out(firmware, spec, why):
    spec.setdefault("inject", "sensors")
    with pytest.raises(RideError, match=why):
        run_ride(RideSpec(firmware=firmware, duration_s=1.0, **spec))
