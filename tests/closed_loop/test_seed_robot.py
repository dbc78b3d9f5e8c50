"""What the paper's controller does on the seed robot (no rider, IMU as it comes): asserted as it is.

The paper's controller is its filter and PID verbatim with the speed hold off (bench.hil.paper).
Measured with this bench (`bench ride --paper --scenario tilt_forward|tilt_back|upright --duration 10
--set FILTER=N`): with the paper's gains the seed robot does not balance with any filter.
The PID acts on pitch alone, so nothing holds the wheels in place; the accelerometer's
zero-g offset (tens of mg, within the ADXL345's datasheet spread) and the filter's lag
make the robot lean a little and accelerate to hold that lean, until the motors reach
their top speed (about 1 m/s: 12 V over the back-EMF constant times the gear ratio, times
the wheel radius); then nothing is left to catch the lean and the robot falls, 2.6-4.1 s
in. The tests pin the fall window and the runaway, so a firmware or plant change that
alters this shows up.
"""
from __future__ import annotations

import pytest

TOP_SPEED_M_S = 12.0 / (0.047 * 32.0) * 0.127   # seed.toml: supply / (ke * N) * wheel radius


@pytest.mark.parametrize("scenario", ["tilt_forward", "tilt_back", "upright"])
@pytest.mark.parametrize("filter_id", [0, 1, 2, 3], ids=["none", "seed-kf", "enkf", "textbook-kf"])
def test_paper_gains_run_away_and_fall(hil, scenario, filter_id):
    ride = hil(scenario, duration_s=10.0, overrides={"FILTER": filter_id}, paper=True)
    s = ride.summary
    assert not s.balanced, f"{scenario}, FILTER {filter_id}: balanced for 10 s, which it did not when measured"
    assert 2.0 <= s.fell_at_s <= 6.0, f"{scenario}, FILTER {filter_id}: fell at {s.fell_at_s:.2f} s, measured 2.6-4.1 s"
    assert abs(s.final_x_m) > 0.8, f"{scenario}, FILTER {filter_id}: drifted only {s.final_x_m:+.2f} m before falling"
    assert s.max_abs_speed_m_s > 0.9 * TOP_SPEED_M_S, (
        f"{scenario}, FILTER {filter_id}: top speed {s.max_abs_speed_m_s:.2f} m/s, the motors' limit is "
        f"{TOP_SPEED_M_S:.2f} m/s; the runaway should reach it ({s.record})")
