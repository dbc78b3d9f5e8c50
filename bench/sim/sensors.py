"""The harness's side channel for a sensor-level ride (`--sensor-fd`, bench/simavr/sensorlink.h).

A stream socket pair: the harness holds one end, the bench the other. The harness asks for a
sample each time the firmware starts reading a chip's data registers, with the AVR cycle of
that instant and the number of bytes the firmware has written to its UART by then, and waits
(emulated time stands still) until the bench answers with the raw counts; it reports every
change of the motor outputs (each side's PWM duty 0..255 and direction pin) with its cycle.
Records are little endian and fixed in size.
"""
from __future__ import annotations

import socket
import struct
from dataclasses import dataclass

from bench.errors import HarnessError

GYRO, ACCEL = 1, 2                  # imu_i2c.h: IMU_I2C_GYRO, IMU_I2C_ACCEL
READ = struct.Struct("<cBQQ")       # 'S', chip, cycle, UART bytes written
MOTOR_TAIL = struct.Struct("<BBBQ")  # after 'M': left duty, right duty, dirs, cycle
SAMPLE = struct.Struct("<6h")       # ax, ay, az, gx, gy, gz


@dataclass(frozen=True)
class SampleRequest:
    """A data read of one chip begins at `cycle`: the harness waits for `SensorChannel.answer`."""

    chip: int      # GYRO or ACCEL
    cycle: int
    uart_bytes: int = 0   # bytes the firmware had written to its UART by `cycle`


@dataclass(frozen=True)
class MotorChange:
    """What the H-bridge sees from `cycle` on: duties 0..255, direction pins (True: high, reverse)."""

    cycle: int
    duty_left: int
    duty_right: int
    reverse_left: bool
    reverse_right: bool


class SensorChannel:
    """The bench's end of the side channel; give it to SimHarness(sensors=...) before start()."""

    def __init__(self, timeout_s: float = 10.0):
        self._bench, self._harness = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self._bench.settimeout(timeout_s)
        self._buffer = b""

    @property
    def harness_fd(self) -> int:
        """The descriptor the harness inherits (valid until handed_over)."""
        return self._harness.fileno()

    def handed_over(self) -> None:
        """The harness has its end: close ours of it, so its exit reads as end of file here."""
        self._harness.close()

    def _take(self, n: int) -> bytes:
        while len(self._buffer) < n:
            try:
                chunk = self._bench.recv(4096)
            except TimeoutError as error:
                raise HarnessError("the harness sent nothing on the sensor channel in time "
                                   "(is the firmware in normal mode with --imu?)") from error
            if not chunk:
                raise HarnessError("the harness closed the sensor channel (it has exited)")
            self._buffer += chunk
        taken, self._buffer = self._buffer[:n], self._buffer[n:]
        return taken

    def next_event(self) -> SampleRequest | MotorChange:
        """The harness's next record: a sample request (answer it) or a motor change."""
        kind = self._take(1)
        if kind == b"S":
            _, chip, cycle, uart_bytes = READ.unpack(kind + self._take(READ.size - 1))
            return SampleRequest(chip, cycle, uart_bytes)
        if kind == b"M":
            left, right, dirs, cycle = MOTOR_TAIL.unpack(self._take(MOTOR_TAIL.size))
            return MotorChange(cycle, left, right, bool(dirs & 1), bool(dirs & 2))
        raise HarnessError(f"unknown record {kind!r} on the sensor channel")

    def answer(self, accel: tuple[int, int, int], gyro: tuple[int, int, int]) -> None:
        """The raw counts for the pending request: the chip being read returns its half."""
        self._bench.sendall(SAMPLE.pack(*accel, *gyro))

    def close(self) -> None:
        self._bench.close()
        if self._harness.fileno() >= 0:
            self._harness.close()
