"""Rides at sensor level: the firmware's normal mode (I2C driver, its own schedule, PWM pins)
against the plant through the harness's sensor side channel (bench/hil/sensor_ride.py)."""
from __future__ import annotations

import math
import statistics

import pytest

from bench.hil.ride import RideSpec, run_ride
from bench.hil.sensor_ride import run_sensor_ride

pytestmark = pytest.mark.sim

ONE_G_COUNTS = 256        # ADXL345 full resolution: 256 counts/g
HIL_AGREEMENT_DEG = 1.5   # largest pitch difference from the HIL ride (measured 0.81 deg, upright, seed 1)


def _telemetry(ride, kind: str) -> list:
    return [m.to_dict() for m in ride.telemetry if m.get_type() == kind]


def test_a_sensor_level_ride_balances_and_follows_the_hil_ride(firmware):
    """The same robot, scenario and seed at both levels: the sensor level adds the I2C reads'
    timing and the actuation latency (the PWM reaches the plant step_us after the read, not at
    the sample instant), so the pitch differs a little, step by step."""
    spec = RideSpec(firmware=firmware, scenario="upright", duration_s=5.0, seed=1)
    sensors = run_sensor_ride(spec)
    hil = run_ride(spec).runner.log
    assert len(sensors.steps) >= 490, f"only {len(sensors.steps)} steps in 5 s at sensor level"
    assert sensors.max_pitch_deg() < 10, f"the robot fell at sensor level: {sensors.max_pitch_deg():.1f} deg"
    diffs = [abs(math.degrees(step.pitch_rad - hil.pitch_rad[round(step.time_s / 0.01)]))
             for step in sensors.steps if round(step.time_s / 0.01) < len(hil.pitch_rad)]
    print(f"\nsensor level vs HIL: pitch differs by {max(diffs):.3f} deg at most, {sum(diffs) / len(diffs):.3f} "
          f"deg on average; max pitch {sensors.max_pitch_deg():.2f} deg")
    assert max(diffs) < HIL_AGREEMENT_DEG, (
        f"the sensor-level ride left the HIL one by {max(diffs):.2f} deg (bound {HIL_AGREEMENT_DEG} deg)")


def test_two_sensor_level_rides_are_bit_identical(firmware):
    spec = RideSpec(firmware=firmware, scenario="default", duration_s=2.0, seed=3)
    first, second = run_sensor_ride(spec), run_sensor_ride(spec)
    assert first.steps == second.steps, "the plant's steps differ between two identical rides"
    for kind in ("RAW_IMU", "BALANCE_STATE"):
        assert _telemetry(first, kind) == _telemetry(second, kind), f"the firmware's {kind} differ between the rides"


def test_the_parameters_reach_the_firmware_through_its_own_eeprom_image(firmware):
    ride = run_sensor_ride(RideSpec(firmware=firmware, scenario="upright", duration_s=1.0,
                                    overrides={"FILTER": 0, "TELEM_HZ": 50}))
    assert ride.params["FILTER"] == 0 and ride.params["TELEM_HZ"] == 50, f"saved {ride.params}"
    states = _telemetry(ride, "BALANCE_STATE")
    assert len(states) >= 40, f"{len(states)} BALANCE_STATE in 1 s at TELEM_HZ 50"
    assert {s["filter"] for s in states} == {0}, f"the ride ran filters {sorted({s['filter'] for s in states})}"


def _median_z_counts(ride) -> float:
    return statistics.median(m.zacc for m in ride.telemetry if m.get_type() == "RAW_IMU")


def test_a_driver_reading_the_wrong_byte_order_is_caught_at_sensor_level(firmware):
    """The emulated chips with their data registers in the other byte order (as a driver bug
    would read them): the firmware's RAW_IMU no longer shows the plant's 1 g on z. The HIL
    level cannot see this: it hands the firmware whole counts, past the driver."""
    spec = RideSpec(firmware=firmware, scenario="upright", duration_s=1.0, seed=1)
    good = _median_z_counts(run_sensor_ride(spec))
    swapped = _median_z_counts(run_sensor_ride(spec, imu_swap_bytes=True))
    assert abs(good - ONE_G_COUNTS) < 20, f"the right byte order read {good} counts on z at rest"
    assert abs(swapped - ONE_G_COUNTS) > 100, (
        f"with the bytes swapped the firmware still read {swapped} counts on z: the defect went unseen")
