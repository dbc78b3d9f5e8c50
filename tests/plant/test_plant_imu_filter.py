"""The chips' own filters against their data sheets: the gyro's delay and bandwidth, the
accelerometer's averaging over its output period, and where a read's sample comes from."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import plant
from plant.imu_filter import ChipFilters, FilterDesignError, second_order_lowpass

TICK_S = 0.001          # the gyro's internal rate on both shipped robots
DATASHEET_DELAY_S = 0.0048   # ITG3200 / MPU-6000 DLPF_CFG = 3
DATASHEET_BANDWIDTH_HZ = 42.0


def _every_tick(robot: plant.Robot) -> plant.Robot:
    """The robot with both output registers updated at every internal tick (to see the filters themselves)."""
    return dataclasses.replace(robot, gyro_output_rate_hz=robot.gyro_internal_rate_hz)


def _response(filters: ChipFilters, signal, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """(accel outputs, gyro outputs) of the filters fed signal(t) on the x axis at every tick."""
    filters.advance(0.0, [signal(0.0), 0, 0], [signal(0.0), 0, 0])
    accel, gyro = [], []
    for k in range(1, ticks + 1):
        value = signal(k * TICK_S)
        a, g = filters.advance(TICK_S, [value, 0, 0], [value, 0, 0])
        accel.append(a[0])
        gyro.append(g[0])
    return np.array(accel), np.array(gyro)


def _amplitude(values: np.ndarray, times_s: np.ndarray, frequency_hz: float) -> float:
    """Amplitude of the frequency_hz component (least squares on sine and cosine)."""
    basis = np.column_stack([np.sin(2 * np.pi * frequency_hz * times_s), np.cos(2 * np.pi * frequency_hz * times_s)])
    coefficients, *_ = np.linalg.lstsq(basis, values, rcond=None)
    return float(np.hypot(*coefficients))


def test_the_design_has_the_data_sheet_bandwidth_and_delay():
    omega0, zeta = second_order_lowpass(DATASHEET_BANDWIDTH_HZ, DATASHEET_DELAY_S)
    omega_c = 2 * math.pi * DATASHEET_BANDWIDTH_HZ
    gain = omega0**2 / abs(complex(omega0**2 - omega_c**2, 2 * zeta * omega0 * omega_c))
    assert gain == pytest.approx(1 / math.sqrt(2), rel=1e-9), f"-3 dB point: gain {gain:.6f} at 42 Hz"
    assert 2 * zeta / omega0 == pytest.approx(DATASHEET_DELAY_S, rel=1e-9) and zeta >= 1 / math.sqrt(2), (
        f"delay {2 * zeta / omega0 * 1e3:.3f} ms, damping {zeta:.3f}: the overdamped solution")


def test_an_impossible_bandwidth_and_delay_is_refused():
    with pytest.raises(FilterDesignError, match="delay must lie between"):
        second_order_lowpass(42.0, 0.020)


def test_a_step_in_pitch_rate_reaches_the_gyro_with_the_data_sheet_delay(seed_robot):
    """The delay of a low-pass is the area between a unit step and its response: for the internal
    samples of a step that starts at the first tick, sum (1 - y) over the ticks times the tick."""
    _, gyro = _response(ChipFilters(_every_tick(seed_robot)), lambda t: 1.0 if t > 0 else 0.0, 200)
    delay_s = float(np.sum(1.0 - gyro)) * TICK_S
    print(f"gyro step delay {delay_s * 1e3:.2f} ms, data sheet {DATASHEET_DELAY_S * 1e3:g} ms")
    assert abs(delay_s - seed_robot.gyro_filter_delay_s) < 0.001, (
        f"a step in rate appears {delay_s * 1e3:.2f} ms late, the data sheet's delay is "
        f"{seed_robot.gyro_filter_delay_s * 1e3:g} ms")
    assert gyro[-1] == pytest.approx(1.0, abs=1e-9), f"the gyro settles at {gyro[-1]} of a unit step"


@pytest.mark.parametrize("frequency_hz", [20.0, 42.0, 100.0, 200.0])
def test_the_gyro_attenuates_a_sinusoid_as_its_filter_says(seed_robot, frequency_hz):
    """Up to 100 Hz within 5 % of the continuous design; towards the internal rate's Nyquist
    frequency (500 Hz) the digital filter attenuates more than it."""
    omega0, zeta = second_order_lowpass(seed_robot.gyro_bandwidth_hz, seed_robot.gyro_filter_delay_s)
    omega = 2 * math.pi * frequency_hz
    expected = omega0**2 / abs(complex(omega0**2 - omega**2, 2 * zeta * omega0 * omega))
    _, gyro = _response(ChipFilters(_every_tick(seed_robot)), lambda t: math.sin(omega * t), 1000)
    times = np.arange(1, 1001) * TICK_S
    measured = _amplitude(gyro[500:], times[500:], frequency_hz)
    print(f"gyro at {frequency_hz:g} Hz: gain {measured:.4f}, continuous design {expected:.4f}")
    if frequency_hz <= 100.0:
        assert measured == pytest.approx(expected, rel=0.05), (
            f"gyro gain at {frequency_hz:g} Hz {measured:.4f}, the filter's {expected:.4f}")
    else:
        assert measured <= expected, (
            f"gyro gain at {frequency_hz:g} Hz {measured:.4f}, above the filter's {expected:.4f}")


@pytest.mark.parametrize("frequency_hz", [10.0, 30.0, 44.0])
def test_the_accelerometer_averages_over_its_output_period(seed_robot, frequency_hz):
    period_s = 1.0 / seed_robot.accel_output_rate_hz
    x = math.pi * frequency_hz * period_s
    expected = abs(math.sin(x) / x)                       # a mean over one period: |sinc|
    accel, _ = _response(ChipFilters(seed_robot), lambda t: math.sin(2 * math.pi * frequency_hz * t), 2000)
    ticks_per_output = round(period_s / TICK_S)
    times = np.arange(1, 2001) * TICK_S
    # the register holds the mean of the period before each output sample, centred half a period earlier
    samples, centres = accel[ticks_per_output - 1::ticks_per_output], times[ticks_per_output - 1::ticks_per_output]
    measured = _amplitude(samples[20:], centres[20:] - period_s / 2 + TICK_S / 2, frequency_hz)
    print(f"accel at {frequency_hz:g} Hz: gain {measured:.4f}, mean over {period_s * 1e3:g} ms {expected:.4f}")
    assert measured == pytest.approx(expected, rel=0.02), (
        f"accelerometer gain at {frequency_hz:g} Hz {measured:.4f}, a mean over {period_s * 1e3:g} ms gives "
        f"{expected:.4f}")


def test_a_read_between_output_samples_returns_the_last_one(seed_robot):
    """The gyro's register takes a sample every 10 ms (SMPLRT_DIV 9): reads in between repeat it."""
    filters = ChipFilters(seed_robot)
    filters.advance(0.0, [0, 0, 0], [0, 0, 0])
    reads = [filters.advance(TICK_S, [0, 0, 0], [float(k), 0, 0])[1][0] for k in range(1, 31)]
    changes = [k + 1 for k in range(1, 30) if reads[k] != reads[k - 1]]
    assert changes == [10, 20, 30], f"the gyro register changed after ticks {changes}, expected every 10"


@pytest.mark.parametrize("step_s", [0.01, 0.0073], ids=["10ms", "7.3ms"])
def test_a_read_at_an_output_instant_gets_that_instants_sample_however_long_the_ride(seed_robot, step_s):
    """The accelerometer's register at a read on an output instant holds the mean of the period
    that just ended, after 300 s of steps as in the first second (the internal clock must not
    drift: summing 0.01 s in seconds misses a tick boundary after 48 s)."""
    filters = ChipFilters(seed_robot)
    filters.advance(0.0, [0, 0, 0], [0, 0, 0])
    period_s = 1.0 / seed_robot.accel_output_rate_hz
    steps = round(300.0 / step_s)
    late = []
    for k in range(1, steps + 1):
        time_s = k * step_s
        accel, _ = filters.advance(step_s, [time_s, 0, 0], [0, 0, 0])    # a ramp: the signal is the time
        on_instant = abs(time_s / period_s - round(time_s / period_s)) < 1e-6
        if on_instant and abs(accel[0] - (time_s - period_s / 2)) > 1e-6:
            late.append(round(time_s, 4))
    assert not late, (f"{step_s * 1e3:g} ms steps: at {len(late)} output instants, first at {late[0]} s, the read "
                      f"was not the mean of the period just ended")
