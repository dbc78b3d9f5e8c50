"""The firmware in simavr: build it, start the harness, find its pty, read its cycle counts.

The harness (bench/simavr) loads the real AVR ELF, the very binary that is flashed on the
robot, and bridges its UART0 to a pty of its own; the bench opens that pty like a serial
device. Builds are run through make, under a lock so parallel test workers do not race.
"""
from __future__ import annotations

import contextlib
import ctypes
import fcntl
import json
import os
import select
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from bench.errors import FirmwareBuildError, HarnessError
from bench.sim.sensors import SensorChannel

REPO = Path(__file__).resolve().parents[2]
FIRMWARE_DIR = REPO / "firmware"
HARNESS_DIR = REPO / "bench" / "simavr"
HARNESS_BIN = HARNESS_DIR / "build" / "balancebot-simavr"
BUILD_DIR = REPO / "build"
START_TIMEOUT_S = 10.0
STOP_TIMEOUT_S = 2.0
EXIT_WAIT_S = 1.0        # after its output closed: the harness exiting, for its stderr
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")   # from libsimavr-dev: the harness builds against it
# optiboot 4.4, the Nano's bootloader, built by `make -C bench/simavr optiboot` from the source
# in Debian's arduino-core-avr: the package's own optiboot_atmega328.hex is 532 bytes, which fit
# neither the 512-byte boot section nor the flash (the harness refuses it).
DEBIAN_OPTIBOOT_DIR = Path("/usr/share/arduino/hardware/arduino/avr/bootloaders/optiboot")
OPTIBOOT_HEX = HARNESS_DIR / "build" / "optiboot_atmega328.hex"
FT232R_OUTPUT_HOLD = (62, 16.0)   # the Nano's USB-serial bridge: 62 bytes or 16 ms (its latency timer)
HOLD_MAX_BYTES = 65536
HOLD_MAX_MS = 60000.0
I2C_FAULT_KINDS = ("stuck", "nack", "bus_low", "dip")
I2C_FAULT_CHIPS = ("gyro", "accel", "both")


@dataclass(frozen=True)
class I2CFault:
    """A fault of the emulated IMU chips from start_us of AVR time for duration_us (the
    harness's --i2c-fault): "stuck" (data registers frozen), "nack" (address not acknowledged),
    "bus_low" (SDA held low, the whole bus: the firmware's I2C driver times out) or "dip" (a
    supply dip at start_us, like imu_reset_us; duration_us 0). chip: "gyro", "accel" or "both"."""

    kind: str
    chip: str
    start_us: int
    duration_us: int = 0

    def __post_init__(self) -> None:
        if self.kind not in I2C_FAULT_KINDS:
            raise ValueError(f"I2CFault kind must be one of {', '.join(I2C_FAULT_KINDS)}, not {self.kind!r}")
        if self.chip not in I2C_FAULT_CHIPS:
            raise ValueError(f"I2CFault chip must be one of {', '.join(I2C_FAULT_CHIPS)}, not {self.chip!r}")
        for name in ("start_us", "duration_us"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"I2CFault {name} must be a whole number of microseconds >= 0, not {value!r}")
        if self.kind == "dip" and self.duration_us != 0:
            raise ValueError(f"I2CFault dip happens at start_us: duration_us must be 0, not {self.duration_us}")
        if self.kind != "dip" and self.duration_us == 0:
            raise ValueError(f"I2CFault {self.kind} needs a window: duration_us must be above 0")

    def option(self) -> str:
        """The value of the harness's --i2c-fault for this fault."""
        return f"{self.kind},{self.chip},{self.start_us},{self.duration_us}"


@contextlib.contextmanager
def _build_lock():
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".make.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield


def _run_make(args: list[str], what: str, error: type[Exception], hint: str) -> None:
    if shutil.which("make") is None:
        raise error(f"make not found: apt-get install make ({what})")
    with _build_lock():
        proc = subprocess.run(["make", "--no-print-directory", *args], capture_output=True, text=True)
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
        raise error(f"building {what} failed: {' | '.join(tail)} ({hint})")


def firmware_elf(baud: int) -> Path:
    """Where `make -C firmware BAUD=baud` puts the ELF."""
    return BUILD_DIR / "firmware" / f"baud{baud}" / "balancebot.elf"


def build_firmware(baud: int) -> Path:
    """Build the firmware for baud (a no-op when up to date) and return its ELF."""
    if shutil.which("avr-gcc") is None:
        raise FirmwareBuildError("avr-gcc not found: apt-get install gcc-avr avr-libc arduino-core-avr")
    _run_make(["-C", str(FIRMWARE_DIR), f"BAUD={baud}", "all"], "the firmware", FirmwareBuildError,
              "see make -C firmware")
    return firmware_elf(baud)


def build_harness() -> Path:
    """Build the simavr harness when missing or stale and return its path."""
    if not SIMAVR_HEADER.exists():
        raise HarnessError("simavr headers not found: apt-get install simavr libsimavr-dev")
    _run_make(["-C", str(HARNESS_DIR)], "the simavr harness", HarnessError, "see make -C bench/simavr")
    return HARNESS_BIN


def build_optiboot() -> Path:
    """Build the Nano's bootloader (optiboot 4.4 from Debian's arduino-core-avr source) when
    missing or stale and return its Intel HEX, OPTIBOOT_HEX."""
    if not (DEBIAN_OPTIBOOT_DIR / "optiboot.c").is_file():
        raise HarnessError(f"optiboot's source is not in {DEBIAN_OPTIBOOT_DIR}: apt-get install arduino-core-avr")
    _run_make(["-C", str(HARNESS_DIR), "optiboot"], "optiboot", HarnessError, "see make -C bench/simavr optiboot")
    return OPTIBOOT_HEX


def _output_hold_option(output_hold: tuple[int, float]) -> str:
    """Checks output_hold (bytes, ms) and returns the harness's --output-hold value."""
    try:
        count, ms = output_hold
    except (TypeError, ValueError):
        raise ValueError(
            f"output_hold must be (bytes, ms), such as {FT232R_OUTPUT_HOLD}, not {output_hold!r}") from None
    if not isinstance(count, int) or isinstance(count, bool) or not 1 <= count <= HOLD_MAX_BYTES:
        raise ValueError(f"output_hold bytes must be a whole number from 1 to {HOLD_MAX_BYTES}, not {count!r}")
    if isinstance(ms, bool) or not isinstance(ms, (int, float)) or not 0 < ms <= HOLD_MAX_MS:
        raise ValueError(f"output_hold ms must be above 0 and at most {HOLD_MAX_MS:.0f}, not {ms!r}")
    return f"{count},{float(ms):g}"


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the bench dies, so no harness outlives it."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    pr_set_pdeathsig = 1
    libc.prctl(pr_set_pdeathsig, signal.SIGTERM)


class SimHarness:
    """One simavr instance running one ELF (or a bootloader and what is flashed through it), with
    its own pty, stats file and optional EEPROM file."""

    def __init__(self, elf: Path | None, *, eeprom: Path | None = None, free_run: bool = False,
                 step_log: bool = False, exact_stack: bool = False, spin_s: float = 0.0,
                 imu: tuple[int, int, int, int, int, int] | None = None,
                 imu_reset_us: int | None = None, imu_reset_chip: str = "both",
                 imu_swap_bytes: bool = False, sensors: SensorChannel | None = None,
                 i2c_faults: Sequence[I2CFault] = (), reset_on_open: bool = False,
                 bootloader: Path | None = None, output_hold: tuple[int, float] | None = None,
                 usb_sysfs: Path | None = None, extra_args: tuple[str, ...] = ()):
        """exact_stack: one instruction per simavr call, so the stats' min_sp is the true
        stack high-water (about 1.4x slower; without it min_sp is None). spin_s: in lockstep,
        poll for the next sample this long before blocking (faster replies, a busy core).
        imu: raw counts (ax, ay, az, gx, gy, gz) that an emulated ITG3200 + ADXL345 on the
        AVR's I2C bus read forever (--imu); None leaves the bus empty (the IMU is absent).
        imu_reset_us: at this AVR time the emulated chips ("both", "gyro" or "accel") lose
        their configuration, as after a supply dip (--imu-reset; needs imu). imu_swap_bytes: the
        chips' data registers in the other byte order, a driver defect to catch (needs imu). sensors: a
        SensorChannel whose bench end then answers each data read of the emulated chips and
        hears every change of the motor outputs (--sensor-fd; needs imu). i2c_faults: I2CFaults
        of the emulated chips, each an --i2c-fault (at most 8 with imu_reset_us; needs imu).
        reset_on_open: each open of the pty resets the AVR, as a Nano's DTR auto-reset does, and
        a close waits for the next open instead of ending the harness (--reset-on-open).
        bootloader: an Intel HEX bootloader (OPTIBOOT_HEX: a Nano's) in the flash, started at every
        reset (--bootloader): `avrdude -c arduino` can then flash the pty; elf is then the
        application already flashed, or None for an erased one. output_hold: (bytes, ms), the
        AVR's output held as an FTDI bridge holds it (FT232R_OUTPUT_HOLD) until that many bytes
        or ms of wall time (--output-hold). usb_sysfs: a folder where the harness emulates the
        ftdi_sio driver's latency_timer file, which sets the hold's ms (--usb-sysfs; needs
        output_hold; see latency_timer_path)."""
        if imu_reset_chip not in ("both", "gyro", "accel"):
            raise ValueError(f"imu_reset_chip must be 'both', 'gyro' or 'accel', not {imu_reset_chip!r}")
        if not all(isinstance(fault, I2CFault) for fault in i2c_faults):
            raise ValueError(f"i2c_faults must be I2CFault values, not {list(i2c_faults)!r}")
        if i2c_faults and imu is None:
            raise ValueError("i2c_faults needs imu: there are no emulated chips on the bus to fault")
        if elf is None and bootloader is None:
            raise ValueError("SimHarness needs an elf to run, or a bootloader (a chip with only its bootloader)")
        if usb_sysfs is not None and output_hold is None:
            raise ValueError("usb_sysfs needs output_hold: the latency_timer it emulates sets the hold's ms")
        self.output_hold = None if output_hold is None else _output_hold_option(output_hold)
        self.elf = None if elf is None else Path(elf)
        self.bootloader = None if bootloader is None else Path(bootloader)
        self.usb_sysfs = None if usb_sysfs is None else Path(usb_sysfs)
        self.exact_stack = exact_stack
        self.spin_s = spin_s
        self.eeprom = Path(eeprom) if eeprom else None
        self.free_run = free_run
        self.step_log = step_log
        self.imu = None if imu is None else tuple(int(v) for v in imu)
        self.imu_reset = None if imu_reset_us is None else (
            f"{int(imu_reset_us)}" + ("" if imu_reset_chip == "both" else f",{imu_reset_chip}"))
        self.imu_swap_bytes = imu_swap_bytes
        self.i2c_faults = tuple(i2c_faults)
        self.sensors = sensors
        self.reset_on_open = reset_on_open
        self.extra_args = extra_args
        self.proc: subprocess.Popen | None = None
        self.pty_path: Path | None = None
        self._workdir: tempfile.TemporaryDirectory | None = None
        self.final_stats: dict | None = None

    @property
    def stats_path(self) -> Path:
        return Path(self._workdir.name) / "stats.json"

    @property
    def step_log_path(self) -> Path:
        """The per-step log (with step_log=True); it lives in a temporary folder: read it before stop()."""
        return Path(self._workdir.name) / "steps.log"

    @property
    def latency_timer_path(self) -> Path:
        """With usb_sysfs, once started: the emulated ftdi_sio attribute; write "1" for 1 ms."""
        if self.usb_sysfs is None or self.pty_path is None:
            raise HarnessError("latency_timer_path needs usb_sysfs and a started harness")
        return self.usb_sysfs / "bus" / "usb-serial" / "devices" / self.pty_path.name / "latency_timer"

    def _command(self) -> list[str]:
        cmd = [str(HARNESS_BIN), "--stats", str(self.stats_path)]
        if self.elf is not None:
            cmd += ["--firmware", str(self.elf)]
        if self.bootloader is not None:
            cmd += ["--bootloader", str(self.bootloader)]
        if self.output_hold is not None:
            cmd += ["--output-hold", self.output_hold]
        if self.usb_sysfs is not None:
            cmd += ["--usb-sysfs", str(self.usb_sysfs)]
        if self.eeprom:
            cmd += ["--eeprom", str(self.eeprom)]
        if self.free_run:
            cmd.append("--free-run")
        if self.step_log:
            cmd += ["--step-log", str(self.step_log_path)]
        if self.exact_stack:
            cmd.append("--exact-stack")
        if self.spin_s > 0:
            cmd += ["--spin-us", str(min(100_000, round(self.spin_s * 1e6)))]
        if self.imu is not None:
            cmd += ["--imu", ",".join(str(v) for v in self.imu)]
        if self.imu_reset is not None:
            cmd += ["--imu-reset", self.imu_reset]
        if self.imu_swap_bytes:
            cmd.append("--imu-swap-bytes")
        for fault in self.i2c_faults:
            cmd += ["--i2c-fault", fault.option()]
        if self.sensors is not None:
            cmd += ["--sensor-fd", str(self.sensors.harness_fd)]
        if self.reset_on_open:
            cmd.append("--reset-on-open")
        return cmd + list(self.extra_args)

    def start(self) -> SimHarness:
        """Start the harness and wait until it reports its pty."""
        if self.elf is not None and not self.elf.is_file():
            raise FirmwareBuildError(f"firmware ELF {self.elf} not found: build it with make -C firmware")
        if self.bootloader == OPTIBOOT_HEX:
            build_optiboot()
        elif self.bootloader is not None and not self.bootloader.is_file():
            raise HarnessError(f"bootloader {self.bootloader} not found (OPTIBOOT_HEX is a Nano's)")
        build_harness()
        self._workdir = tempfile.TemporaryDirectory(prefix="balancebot-sim-")
        inherited = () if self.sensors is None else (self.sensors.harness_fd,)
        # stderr into a file, not a pipe: a pipe nobody reads during the run would fill up with
        # simavr's warnings and stop the harness in the middle of a write
        with open(self.stderr_path, "wb") as stderr:
            self.proc = subprocess.Popen(self._command(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                         stderr=stderr, preexec_fn=_die_with_parent, pass_fds=inherited)
        if self.sensors is not None:
            self.sensors.handed_over()
        try:
            self.pty_path = Path(self._read_pty_line())
        except HarnessError:
            self.stop()
            raise
        return self

    def _read_pty_line(self) -> str:
        deadline = time.monotonic() + START_TIMEOUT_S
        line = b""
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            if ready:
                chunk = os.read(self.proc.stdout.fileno(), 256)
                if not chunk:
                    break
                line += chunk
                if b"\n" in line:
                    first = line.split(b"\n", 1)[0].decode(errors="replace")
                    if first.startswith("pty "):
                        return first[4:].strip()
                    raise HarnessError(f"simavr harness said {first!r} instead of its pty")
            if self.proc.poll() is not None:
                break
        err = self._stderr_tail()
        raise HarnessError(
            f"simavr harness did not start for {self.elf or self.bootloader}: "
            f"{err or f'no pty within {START_TIMEOUT_S:.0f} s'}"
        )

    def _stderr_tail(self) -> str:
        """The harness's last words, once it has exited (its stdout closes a moment before)."""
        if self.proc is None:
            return ""
        try:
            self.proc.wait(EXIT_WAIT_S)
        except subprocess.TimeoutExpired:
            return ""
        return " | ".join(self.stderr_text().strip().splitlines()[-3:])

    @property
    def stderr_path(self) -> Path:
        """Where the harness's stderr goes (in its temporary folder: read it before stop())."""
        return Path(self._workdir.name) / "stderr.log"

    def stderr_text(self) -> str:
        """What the harness has written to its stderr so far."""
        try:
            return self.stderr_path.read_bytes().decode(errors="replace")
        except (OSError, AttributeError):
            return ""

    def running(self) -> bool:
        """True while the harness process is alive."""
        return self.proc is not None and self.proc.poll() is None

    def stats(self) -> dict:
        """Current counters (cycles, steps, max_step_cycles, min_sp, ...): asks the harness for a fresh dump."""
        if not self.running():
            return self.final_stats or {}
        before = self._stats_version()
        self.proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and self._stats_version() == before:
            time.sleep(0.0002)   # a dump takes some 100 us: the caller gets the cycle count of now
        return self._read_stats()

    def _stats_version(self) -> tuple[int, int] | None:
        """Which dump the stats file holds: each one is a new file renamed into place (a new inode;
        the mtime alone repeats within the kernel's timestamp tick)."""
        try:
            st = self.stats_path.stat()
        except FileNotFoundError:
            return None
        return st.st_ino, st.st_mtime_ns

    def cpu_seconds(self) -> float:
        """CPU time the harness process has used so far (user + system), from /proc."""
        fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def _read_stats(self) -> dict:
        try:
            return json.loads(self.stats_path.read_text())
        except (OSError, ValueError):
            return {}

    def reset(self) -> None:
        """Reset the AVR (as the reset pin would); the pty stays open."""
        if self.running():
            self.proc.send_signal(signal.SIGUSR2)

    def stop(self) -> dict:
        """End the harness (SIGTERM, then SIGKILL) and return its final stats."""
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
            self.proc.stdout.close()
            self.final_stats = self._read_stats() if self._workdir else {}
            self.proc = None
        if self._workdir is not None:
            self._workdir.cleanup()
            self._workdir = None
        return self.final_stats or {}
