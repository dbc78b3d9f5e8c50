"""The shipped scenarios at both injection points: the HIL level (samples over the link) and the
sensor level (the firmware's normal mode, its I2C driver and motor pins), with the same verdict.

Calibrated scenarios calibrate through HIL samples, and register-level faults exist only on
the emulated bus: those ride at the one level that has them."""
from __future__ import annotations

import pytest

from bench.hil.ride import RideSpec, run_ride
from bench.hil.runner import RideError
from bench.hil.scenario import list_scenarios, load_scenario

pytestmark = pytest.mark.sim

RIDE_S = 5.0
PITCH_AGREEMENT_DEG = 3.0   # largest difference of the two levels' max |pitch| while both stay up
MARGIN_DEG = 10.0           # a HIL ride whose max |pitch| stays below this is clearly up: the sensor level
                            # must agree. Above it the loop is at its edge (no filter: 16-21 deg), and
                            # its outcome depends on the latency and even the plant's step at sensor level


def _levels(name: str) -> tuple[str, ...]:
    scenario = load_scenario(name)
    if scenario.bus_faults:
        return ("sensors",)
    if scenario.calibrate is not None or (scenario.link_faults is not None and scenario.link_faults.active):
        return ("hil",)
    return ("hil", "sensors")


BOTH = [name for name in list_scenarios() if _levels(name) == ("hil", "sensors")]


@pytest.mark.parametrize("name", BOTH)
def test_a_scenario_has_the_same_outcome_at_both_levels(hil, name):
    at_hil = hil(name, duration_s=RIDE_S, inject="hil").summary
    at_sensors = hil(name, duration_s=RIDE_S, inject="sensors").summary
    print(f"{name}: HIL {'up' if at_hil.balanced else f'fell at {at_hil.fell_at_s:.2f} s'}, max pitch "
          f"{at_hil.max_abs_pitch_deg:.2f} deg; sensors {'up' if at_sensors.balanced else 'fell'}, max pitch "
          f"{at_sensors.max_abs_pitch_deg:.2f} deg")
    if at_hil.balanced and at_hil.max_abs_pitch_deg >= MARGIN_DEG:
        pytest.skip(f"{name}: at the edge of stability at HIL level (max pitch {at_hil.max_abs_pitch_deg:.1f} deg): "
                    f"no verdict to compare")
    assert at_hil.balanced == at_sensors.balanced, (
        f"{name}: {'balanced' if at_hil.balanced else 'fell'} at HIL level but "
        f"{'balanced' if at_sensors.balanced else 'fell'} at sensor level ({at_hil.record}, {at_sensors.record})")
    if at_hil.balanced:
        assert abs(at_hil.max_abs_pitch_deg - at_sensors.max_abs_pitch_deg) < PITCH_AGREEMENT_DEG, (
            f"{name}: max pitch {at_hil.max_abs_pitch_deg:.2f} deg at HIL level, {at_sensors.max_abs_pitch_deg:.2f} "
            f"deg at sensor level")


def test_every_shipped_scenario_rides_at_some_level():
    assert set(BOTH) | {n for n in list_scenarios() if _levels(n)} == set(list_scenarios())
    assert len(BOTH) >= 6, f"only {BOTH} ride at both levels"


def test_register_level_faults_are_refused_at_hil_level_with_the_way_out(firmware):
    with pytest.raises(RideError, match="--inject sensors"):
        run_ride(RideSpec(firmware=firmware, scenario="i2c_faults", duration_s=0.1))


def test_the_firmware_survives_each_fault_of_its_bus(hil):
    """i2c_faults: a gyro that does not acknowledge, the bus held low, frozen accelerometer
    registers and a supply dip, one after another: normal mode says what happened, keeps the
    motors off while the IMU is gone and balances again."""
    ride = hil("i2c_faults", inject="sensors")
    texts = [m.text for m in ride.runner.telemetry if m.get_type() == "STATUSTEXT"]
    expected = ["IMU absent on I2C (error 2): motors off", "IMU answering again",
                "IMU absent on I2C (error 5): motors off", "IMU answering again",
                "IMU had reset (supply dip?): configured again"]
    said = [t for t in texts if t in expected]
    assert said == expected, f"the firmware said {texts}"
    assert ride.summary.balanced, f"the robot fell at {ride.summary.fell_at_s} s ({ride.summary.record})"
    # the gyro's window, 2.0-2.1 s on the chips' clock (the firmware's, from power-on), in the ride's time
    start_us, end_us = (t_us - ride.runner.offset_us for t_us in (2_000_000, 2_100_000))
    changes = [e for e in ride.runner.events if e.chip == 0 and start_us < e.time_us < end_us]
    stopped = next((i for i, e in enumerate(changes) if e.pwm == (0, 0)), None)
    assert stopped is not None, f"the motors never stopped while the gyro was gone: {changes}"
    assert changes[stopped].time_us - changes[0].time_us < 1000, f"the motors took long to stop: {changes}"
    assert all(e.pwm == (0, 0) for e in changes[stopped:]), f"the motors ran again while the gyro was gone: {changes}"
