"""The IMU chips' own filters: what the signal goes through before it reaches an output register.

- ITG3200 gyro with its digital low-pass on (DLPF_CFG 1..6): the rate is sampled at the
  internal rate (1 kHz) and filtered there. The data sheet gives the -3 dB bandwidth (42 Hz
  at DLPF_CFG = 3); InvenSense's MPU-6000/6050 register map, whose gyro filter has the same
  settings, gives its delay (4.8 ms). The model is the second-order low-pass with exactly
  that bandwidth and that group delay at low frequency (the overdamped solution, no
  peaking), discretised with the bilinear transform prewarped at the bandwidth. The output
  register takes a filtered sample at the output rate, internal rate / (SMPLRT_DIV + 1).
- ADXL345 accelerometer: the output data rate's decimation filter, whose bandwidth is ODR/2
  (data sheet, Table 7): the mean of the signal over the last output period (a boxcar of
  1/ODR: -3 dB at 0.44 ODR, delay 1/(2 ODR)), one output sample per period.

Between two plant samples the physical signal is taken as linear (the plant is sampled once
per control period). Output samples are taken at multiples of the output period after
`output_phase_s`; a read returns the latest one, so its age is up to one output period.
"""

from __future__ import annotations

import math
from collections import deque

from plant.robot import Robot


class FilterDesignError(ValueError):
    """A bandwidth and delay that no overdamped second-order low-pass has."""


def second_order_lowpass(bandwidth_hz: float, delay_s: float) -> tuple[float, float]:
    """(omega0 rad/s, zeta) of omega0^2 / (s^2 + 2 zeta omega0 s + omega0^2) with its -3 dB point at
    bandwidth_hz and a low-frequency group delay 2 zeta / omega0 = delay_s."""
    omega_c = 2 * math.pi * bandwidth_hz
    product = delay_s * omega_c
    if not 1.0 < product <= math.sqrt(2.0):
        raise FilterDesignError(
            f"no overdamped second-order low-pass has a {bandwidth_hz:g} Hz bandwidth and a {delay_s * 1e3:g} ms "
            f"delay: the delay must lie between {1e3 / omega_c:.3g} and {1e3 * math.sqrt(2) / omega_c:.3g} ms")
    ratio = 1.0 - math.sqrt(2.0 - product**2)          # (omega_c / omega0)^2
    omega0 = omega_c / math.sqrt(ratio)
    return omega0, delay_s * omega0 / 2


def _biquad(omega0: float, zeta: float, rate_hz: float, prewarp_hz: float) -> tuple[float, ...]:
    """Bilinear-transform coefficients (b0, b1, b2, a1, a2; a0 = 1) of the low-pass, prewarped at prewarp_hz."""
    omega_p = 2 * math.pi * prewarp_hz
    k = omega_p / math.tan(omega_p / (2 * rate_hz))      # s = k (z - 1) / (z + 1)
    w2 = omega0**2
    a0 = k * k + 2 * zeta * omega0 * k + w2
    return (w2 / a0, 2 * w2 / a0, w2 / a0, (2 * w2 - 2 * k * k) / a0, (k * k - 2 * zeta * omega0 * k + w2) / a0)


class GyroFilter:
    """ITG3200: second-order low-pass at the internal rate, sampled into the output register."""

    def __init__(self, robot: Robot) -> None:
        omega0, zeta = second_order_lowpass(robot.gyro_bandwidth_hz, robot.gyro_filter_delay_s)
        self.tick_s = 1.0 / robot.gyro_internal_rate_hz
        self._coefficients = _biquad(omega0, zeta, robot.gyro_internal_rate_hz, robot.gyro_bandwidth_hz)
        self.output_ticks = _ticks(robot.gyro_internal_rate_hz / robot.gyro_output_rate_hz, "gyro")
        self.phase_ticks = round(robot.imu_output_phase_s / self.tick_s) % self.output_ticks
        self._state: list[list[float]] = []        # per axis: x[n-1], x[n-2], y[n-1], y[n-2]
        self.output: list[float] = []

    def start(self, signal: list[float]) -> list[float]:
        """At rest on signal: the filter settled, the register holding it."""
        self._state = [[v, v, v, v] for v in signal]
        self.output = list(signal)
        return self.output

    def step(self, values: list[float], tick: int) -> None:
        """One internal tick with input values (tick counts from the start)."""
        b0, b1, b2, a1, a2 = self._coefficients
        outputs = []
        for value, state in zip(values, self._state):
            x1, x2, y1, y2 = state
            out = b0 * value + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2
            state[:] = (value, x1, out, y1)
            outputs.append(out)
        if tick % self.output_ticks == self.phase_ticks:
            self.output = outputs


class AccelFilter:
    """ADXL345: the mean over the last output period, one output sample per period."""

    def __init__(self, robot: Robot, tick_s: float) -> None:
        self._length = _ticks(1.0 / (robot.accel_output_rate_hz * tick_s), "accelerometer")
        self.phase_ticks = round(robot.imu_output_phase_s / tick_s) % self._length
        self._window: deque = deque()
        self._sums: list[float] = []
        self.output: list[float] = []

    def start(self, signal: list[float]) -> list[float]:
        """At rest on signal."""
        self._window = deque([list(signal) for _ in range(self._length)])
        self._sums = [v * self._length for v in signal]
        self.output = list(signal)
        return self.output

    def step(self, values: list[float], tick: int) -> None:
        """One internal tick: the tick's mean value (the signal is linear within it)."""
        oldest = self._window.popleft()
        self._window.append(values)
        self._sums = [total + new - old for total, new, old in zip(self._sums, values, oldest)]
        if tick % self._length == self.phase_ticks:
            self.output = [total / self._length for total in self._sums]


class ChipFilters:
    """Both chips' filters on a common internal clock (the gyro's internal rate)."""

    def __init__(self, robot: Robot) -> None:
        self.gyro = GyroFilter(robot)
        self.accel = AccelFilter(robot, self.gyro.tick_s)
        self._tick = 0
        self._clock = TickClock()
        self._last: tuple[list[float], list[float]] | None = None

    def advance(self, dt_s: float, accel, gyro) -> tuple[list[float], list[float]]:
        """The output registers after dt_s in which the signals went linearly from the last ones to these."""
        accel, gyro = [float(v) for v in accel], [float(v) for v in gyro]
        if self._last is None or dt_s <= 0:
            self._last = (accel, gyro)
            return list(self.accel.start(accel)), list(self.gyro.start(gyro))
        tick_s = self.gyro.tick_s
        start_ticks = self._clock.ticks
        self._clock.advance(dt_s / tick_s)
        accel0, gyro0 = self._last
        accel_slope = [(new - old) / dt_s for new, old in zip(accel, accel0)]
        gyro_slope = [(new - old) / dt_s for new, old in zip(gyro, gyro0)]
        while self._tick < self._clock.whole:
            self._tick += 1
            end_s = (self._tick - start_ticks) * tick_s           # this tick's end, from the period's start
            middle_s = end_s - 0.5 * tick_s                        # the accelerometer averages over the tick
            self.gyro.step([v + k * end_s for v, k in zip(gyro0, gyro_slope)], self._tick)
            self.accel.step([v + k * middle_s for v, k in zip(accel0, accel_slope)], self._tick)
        self._last = (accel, gyro)
        return list(self.accel.output), list(self.gyro.output)


class TickClock:
    """Time in internal ticks, exact for steps of whole ticks and never drifting for others.

    Summing dt_s in seconds drifts (0.01 s is not a binary fraction): after 48 s of 10 ms
    steps the sum falls 1e-12 s short of a tick boundary, and from then on every read would
    miss the tick at its own instant and return a sample one output period old. Whole ticks
    are counted as an integer; the rest of a step, if any, is kept as a fraction in [0, 1).
    """

    WHOLE_TOLERANCE = 1e-9    # of a tick: a step this close to a whole number of ticks is one

    def __init__(self) -> None:
        self.whole = 0
        self.fraction = 0.0

    @property
    def ticks(self) -> float:
        """The time in ticks (whole plus fraction)."""
        return self.whole + self.fraction

    def advance(self, step_ticks: float) -> None:
        """Move on by step_ticks (>= 0)."""
        nearest = round(step_ticks)
        if abs(step_ticks - nearest) <= self.WHOLE_TOLERANCE * max(1.0, step_ticks):
            self.whole += nearest
            return
        self.fraction += step_ticks
        carried = math.floor(self.fraction + self.WHOLE_TOLERANCE)
        self.whole += carried
        self.fraction = max(self.fraction - carried, 0.0)


def _ticks(ratio: float, chip: str) -> int:
    """A whole number of internal ticks per output sample."""
    ticks = round(ratio)
    if ticks < 1 or abs(ratio - ticks) > 1e-6 * ratio:
        raise ValueError(f"the {chip}'s output rate must divide the gyro's internal rate, got a ratio of {ratio:g}")
    return ticks
