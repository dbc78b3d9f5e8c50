"""Write the fuzz target's seed corpus: byte streams for the firmware's UART.

Valid frames of each message the firmware receives (packed by pymavlink with the balancebot
dialect, as the bench sends them), short HIL runs (HIL mode and samples, parameters,
storage and reboot), and damaged streams (wrong CRC, cut frames, MAVLink v1, oversized or
unknown frames, signed frames, garbage). Deterministic: the same files on every run.

    PYTHONPATH=. .venv/bin/python firmware/fuzz/gen_corpus.py firmware/fuzz/corpus
"""
from __future__ import annotations

import argparse
import math
import random
import re
import struct
import sys
from pathlib import Path

import protocol

BENCH_SYSTEM_ID = 255
BENCH_COMPONENT_ID = 190
FIRMWARE_ID = 1
STX_V2 = 0xFD
PERIOD_US = 10_000
PARAMS_C = Path(__file__).resolve().parent.parent / "core" / "params.c"
ROW = re.compile(r'ROW\("(\w+)",\s*"[^"]*",\s*\w+,\s*[\w.]+,\s*\w+,\s*([-\d.e]+)f,\s*([-\d.e]+)f\)')


def param_ranges() -> list[tuple[str, float, float]]:
    """(name, min, max) of every parameter, read from the firmware's own table."""
    rows = [(name, float(lo), float(hi)) for name, lo, hi in ROW.findall(PARAMS_C.read_text())]
    if not rows:
        raise SystemExit(f"gen_corpus: no parameter rows found in {PARAMS_C}")
    return rows


class Bench:
    """Frames as the bench sends them: its ids, consecutive sequence numbers, MAVLink v2."""

    def __init__(self) -> None:
        self.d = protocol.dialect()
        self.mav = self.d.MAVLink(None, srcSystem=BENCH_SYSTEM_ID, srcComponent=BENCH_COMPONENT_ID)

    def frame(self, msg, v1: bool = False) -> bytes:
        """msg packed (v1 when asked), the sequence number advanced."""
        data = msg.pack(self.mav, force_mavlink1=v1)
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes(data)

    def command(self, command: int, *params: float, target: int = FIRMWARE_ID, v1: bool = False) -> bytes:
        """COMMAND_LONG with up to seven parameters (the rest 0)."""
        values = [float(p) for p in params] + [0.0] * (7 - len(params))
        return self.frame(self.d.MAVLink_command_long_message(target, FIRMWARE_ID, command, 0, *values), v1)

    def hil(self, enabled: bool = True) -> bytes:
        """MAV_CMD_DO_SET_MODE entering (or leaving) HIL mode."""
        return self.command(self.d.MAV_CMD_DO_SET_MODE, self.d.MAV_MODE_FLAG_HIL_ENABLED if enabled else 0)

    def sample(self, time_us: int, accel=(0, 0, 256), gyro=(0, 0, 0)) -> bytes:
        """BALANCE_HIL_IMU with raw ADXL345 and ITG3200 counts."""
        return self.frame(self.d.MAVLink_balance_hil_imu_message(time_us, *accel, *gyro))

    def samples(self, count: int, start_us: int = 0, accel=(0, 0, 256), gyro=(0, 0, 0)) -> bytes:
        """count samples one period apart."""
        return b"".join(self.sample(start_us + i * PERIOD_US, accel, gyro) for i in range(count))

    def param_set(self, name: bytes, value: float, target: int = FIRMWARE_ID, v1: bool = False) -> bytes:
        """PARAM_SET of a REAL32 value, as Mav.set_param sends it."""
        msg = self.d.MAVLink_param_set_message(target, FIRMWARE_ID, name, value, self.d.MAV_PARAM_TYPE_REAL32)
        return self.frame(msg, v1)

    def param_read(self, name: bytes, index: int = -1) -> bytes:
        """PARAM_REQUEST_READ by name (index -1) or by index."""
        return self.frame(self.d.MAVLink_param_request_read_message(FIRMWARE_ID, FIRMWARE_ID, name, index))

    def param_list(self, target: int = FIRMWARE_ID) -> bytes:
        """PARAM_REQUEST_LIST."""
        return self.frame(self.d.MAVLink_param_request_list_message(target, FIRMWARE_ID))

    def heartbeat(self, v1: bool = False) -> bytes:
        """A ground station's HEARTBEAT: valid, but not a message the firmware receives."""
        d = self.d
        return self.frame(d.MAVLink_heartbeat_message(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), v1)

    def raw(self, msgid: int, payload: bytes, incompat: int = 0, crc_extra: int | None = None) -> bytes:
        """A v2 frame built by hand (any length, any flags), with a correct checksum."""
        if crc_extra is None:
            crc_extra = self.d.mavlink_map[msgid].crc_extra
        header = struct.pack("<BBBBBB", len(payload), incompat, 0, self.mav.seq, BENCH_SYSTEM_ID,
                             BENCH_COMPONENT_ID) + struct.pack("<I", msgid)[:3]
        crc = self.d.x25crc(header + payload)
        crc.accumulate(bytes([crc_extra]))
        self.mav.seq = (self.mav.seq + 1) % 256
        return bytes([STX_V2]) + header + payload + struct.pack("<H", crc.crc)

    def signed(self, make) -> bytes:
        """The frames make() packs, signed (the firmware skips the 13 signature bytes)."""
        self.mav.signing.secret_key = bytes(range(32))
        self.mav.signing.link_id = 1
        self.mav.signing.timestamp = 1_000_000
        self.mav.signing.sign_outgoing = True
        try:
            return make()
        finally:
            self.mav.signing.sign_outgoing = False


def bad_crc(frame: bytes) -> bytes:
    """frame with its last checksum byte flipped."""
    return frame[:-1] + bytes([frame[-1] ^ 0xFF])


def garbage(seed: int, count: int) -> bytes:
    """count deterministic pseudo-random bytes."""
    return random.Random(seed).randbytes(count)


def ftp_request(opcode: int, data: bytes) -> bytes:
    """The 251-byte payload of a MAVLink FTP request: seq 1, session 0, the opcode, the data."""
    header = (1).to_bytes(2, "little") + bytes([0, opcode, len(data), 0, 0, 0]) + bytes(4)
    return (header + data).ljust(251, b"\0")


def single_frames(b: Bench) -> dict[str, bytes]:
    """One valid frame of each received message, and its variants."""
    d = b.d
    return {
        "hil_imu_normal_mode": b.sample(0, (10, -20, 250), (5, 100, -5)),
        "param_request_list": b.param_list(),
        "param_request_list_other_system": b.param_list(target=2),
        "param_request_read_name": b.param_read(b"PID_P"),
        "param_request_read_index": b.param_read(b"", 8),
        "param_request_read_bad_index": b.param_read(b"", 200),
        "param_request_read_unknown": b.param_read(b"NO_SUCH_PARAM"),
        "param_request_read_16_chars": b.param_read(b"ABCDEFGHIJKLMNOP"),
        "param_set_valid": b.param_set(b"PID_P", 1000.0),
        "param_set_nan": b.param_set(b"PID_D", math.nan),
        "param_set_inf": b.param_set(b"Q_ANGLE", math.inf),
        "param_set_minus_inf": b.param_set(b"PID_K", -math.inf),
        "param_set_out_of_range": b.param_set(b"LOOP_MS", 1000.0),
        "param_set_not_integer": b.param_set(b"FILTER", 1.5),
        "param_set_conflict": b.param_set(b"TILT_LIMIT", 5.0),
        "param_set_unknown": b.param_set(b"NO_SUCH_PARAM", 1.0),
        "param_set_16_chars": b.param_set(b"TILT_RESUMEXXXXX", 1.0),
        "param_set_other_system": b.param_set(b"PID_P", 1.0, target=2),
        "command_hil_on": b.hil(True),
        "command_hil_on_off": b.hil(True) + b.hil(False),
        "command_storage_load": b.command(d.MAV_CMD_PREFLIGHT_STORAGE, 0),
        "command_storage_save": b.command(d.MAV_CMD_PREFLIGHT_STORAGE, 1),
        "command_storage_defaults": b.command(d.MAV_CMD_PREFLIGHT_STORAGE, 2),
        "command_storage_bad_action": b.command(d.MAV_CMD_PREFLIGHT_STORAGE, 3),
        "command_reboot_refused": b.command(d.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0),
        "command_unsupported": b.command(d.MAV_CMD_COMPONENT_ARM_DISARM, 1),
        "command_other_system": b.command(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_HIL_ENABLED, target=2),
        "command_set_mode_nan": b.command(d.MAV_CMD_DO_SET_MODE, math.nan),
        "command_set_mode_negative": b.command(d.MAV_CMD_DO_SET_MODE, -1.0),
        "command_set_mode_huge": b.command(d.MAV_CMD_DO_SET_MODE, 1e20),
        "command_request_autopilot_version": b.command(d.MAV_CMD_REQUEST_MESSAGE, 148),
        "command_request_protocol_version": b.command(d.MAV_CMD_REQUEST_MESSAGE, 300),
        "command_request_other_message": b.command(d.MAV_CMD_REQUEST_MESSAGE, 31),
        "command_request_capabilities": b.command(d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1),
        "command_request_capabilities_bad": b.command(d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 0),
        "ftp_open_param_file": b.frame(d.MAVLink_file_transfer_protocol_message(
            0, FIRMWARE_ID, FIRMWARE_ID, list(ftp_request(4, b"@PARAM/param.pck?withdefaults=1")))),
        "ftp_other_system": b.frame(d.MAVLink_file_transfer_protocol_message(
            0, 2, FIRMWARE_ID, list(ftp_request(3, b"/")))),
        "mission_request_list": b.frame(d.MAVLink_mission_request_list_message(FIRMWARE_ID, FIRMWARE_ID, 0)),
        "mission_request_list_rally": b.frame(d.MAVLink_mission_request_list_message(FIRMWARE_ID, FIRMWARE_ID, 2)),
        "command_get_interval": b.command(d.MAV_CMD_GET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_BALANCE_STATE),
        "command_get_interval_other": b.command(d.MAV_CMD_GET_MESSAGE_INTERVAL, 31),
        "command_set_interval": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_RAW_IMU, 40000),
        "command_set_interval_off": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, -1),
        "command_set_interval_default": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, 0),
        "command_set_interval_nan": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, math.nan),
        "command_set_interval_tiny": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_BALANCE_STATE, 1e-30),
        "command_set_interval_heartbeat": b.command(d.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 500000),
        "param_set_rate_tiny": b.param_set(b"TELEM_HZ", 1e-30),
        "request_data_stream_all": b.frame(d.MAVLink_request_data_stream_message(FIRMWARE_ID, FIRMWARE_ID, 0, 4, 1)),
        "request_data_stream_stop": b.frame(d.MAVLink_request_data_stream_message(FIRMWARE_ID, FIRMWARE_ID, 10, 4, 0)),
        "request_data_stream_huge": b.frame(d.MAVLink_request_data_stream_message(FIRMWARE_ID, FIRMWARE_ID, 255,
                                                                                  65535, 1)),
    }


def hil_runs(b: Bench) -> dict[str, bytes]:
    """HIL mode with samples: the paths of a control step."""
    lean = ((-60, 0, 250), (0, 30, 0))
    return {
        "hil_run": b.hil() + b.samples(20, 0, *lean),
        "hil_repeated_time": b.hil() + b.sample(0) + b.sample(0) + b.sample(PERIOD_US),
        "hil_out_of_order": b.hil() + b.sample(50_000) + b.sample(40_000) + b.sample(60_000),
        "hil_big_dt": b.hil() + b.sample(0) + b.sample(2_000_000) + b.sample(2**33) + b.sample(2**33 + PERIOD_US),
        "hil_time_wraps": b.hil() + b.sample(2**64 - PERIOD_US) + b.sample(0),
        "hil_extreme_counts": b.hil() + b.sample(0, (32767, -32768, 32767), (-32768, 32767, -32768))
        + b.sample(PERIOD_US, (-32768, -32768, -32768), (32767, 32767, 32767)),
        "hil_zero_sample_trimmed": b.hil() + b.sample(0, (0, 0, 0), (0, 0, 0))
        + b.sample(PERIOD_US, (0, 0, 0), (0, 0, 0)),
        "hil_filter_none": b.param_set(b"FILTER", 0) + b.hil() + b.samples(5, 0, *lean),
        "hil_filter_enkf": b.param_set(b"FILTER", 2) + b.param_set(b"ENKF_N", 32) + b.hil() + b.samples(5, 0, *lean),
        "hil_filter_textbook": b.param_set(b"FILTER", 3) + b.hil() + b.samples(5, 0, *lean),
        "hil_filter_switch": b.hil() + b.samples(3) + b.param_set(b"FILTER", 2) + b.samples(3, 30_000)
        + b.param_set(b"ENKF_SEED", 7) + b.samples(3, 60_000),
        "hil_gains_max": b"".join(b.param_set(n.encode(), v) for n, v in
                                  (("PID_P", 1e5), ("PID_I", 1e5), ("PID_D", 1e5), ("PID_K", 100), ("PID_GUARD", 1000)))
        + b.hil() + b.samples(10, 0, (-200, 0, 100), (0, 2000, 0)),
        "hil_tilt_failsafe": b.hil() + b.samples(30, 0, (-256, 0, 10), (0, -500, 0)) + b.samples(30, 300_000),
        "hil_timeout": b.param_set(b"HIL_TIMEOUT", 20) + b.hil() + b.samples(2) + garbage(1, 300)
        + b.samples(2, 20_000),
        "hil_flood": b.hil() + b.samples(10) + b.param_list() + b.samples(30, 100_000),
        "hil_leave_and_sample": b.hil() + b.samples(2) + b.hil(False) + b.samples(2, 20_000),
        "hil_storage_reboot": b.param_set(b"PID_P", 500) + b.command(b.d.MAV_CMD_PREFLIGHT_STORAGE, 1)
        + b.command(b.d.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1) + b.command(b.d.MAV_CMD_PREFLIGHT_STORAGE, 0)
        + b.hil() + b.samples(3),
        "reboot_then_list": b.hil() + b.samples(2) + b.command(b.d.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1)
        + b.param_list() + b.samples(2, 20_000),
    }


def param_sweeps(b: Bench) -> dict[str, bytes]:
    """Every parameter set to its minimum, to its maximum, and just outside both."""
    rows = param_ranges()
    return {
        "params_all_min": b"".join(b.param_set(n.encode(), lo) for n, lo, _ in rows) + b.hil() + b.samples(3),
        "params_all_max": b"".join(b.param_set(n.encode(), hi) for n, _, hi in rows) + b.hil() + b.samples(3),
        "params_all_outside": b"".join(b.param_set(n.encode(), lo - 1) + b.param_set(n.encode(), hi * 2)
                                       for n, lo, hi in rows),
        "params_read_all": b"".join(b.param_read(n.encode()) for n, _, _ in rows),
    }


def damaged(b: Bench) -> dict[str, bytes]:
    """Streams the framer must reject or resynchronise after."""
    d = b.d
    hil_imu = d.MAVLINK_MSG_ID_BALANCE_HIL_IMU
    sample = b.sample(0, (1, 2, 3), (4, 5, 6))
    return {
        "bad_crc_sample": b.hil() + bad_crc(sample) + b.sample(PERIOD_US),
        "bad_crc_command": bad_crc(b.hil()) + b.samples(2),
        "truncated_sample": b.hil() + sample[:15] + b.sample(PERIOD_US) + b.sample(2 * PERIOD_US),
        "truncated_at_end": b.hil() + b.sample(0) + sample[:-1],
        "mavlink_v1": b.heartbeat(v1=True) + b.command(d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_HIL_ENABLED, v1=True)
        + b.param_set(b"PID_P", 1.0, v1=True) + b.samples(2),
        "oversized_65": b.hil() + b.raw(hil_imu, bytes(65)),   # one byte over the 64-byte limit
        "oversized_255": b.raw(d.MAVLINK_MSG_ID_PARAM_SET, bytes(range(255))),
        "longer_than_message": b.hil() + b.raw(hil_imu, struct.pack("<Q6h", 0, 1, 2, 3, 4, 5, 6) + bytes(20))
        + b.raw(d.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, bytes([1, 1]) + bytes(8)),
        "zero_length": b.hil() + b.raw(hil_imu, b"") + b.raw(d.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, b""),
        "unknown_ids": b.heartbeat() + b.frame(d.MAVLink_balance_actuator_message(0, 0, 255, 255, 0))
        + b.raw(0xFFFFFF, bytes(4), crc_extra=0) + b.raw(hil_imu + 1, bytes(20), crc_extra=0),
        "wrong_crc_extra": b.hil() + b.raw(hil_imu, bytes(20), crc_extra=0),
        "bad_incompat_flags": b.hil() + b.raw(hil_imu, bytes(20), incompat=0x02) + b.sample(PERIOD_US),
        "signed_frames": b.signed(lambda: b.hil() + b.samples(3)) + b.sample(100_000),
        "garbage": garbage(2, 512),
        "garbage_between_frames": b.hil() + garbage(3, 40) + b.sample(0) + garbage(4, 40) + b.sample(PERIOD_US),
        "stx_run": bytes([STX_V2]) * 64 + b.hil() + b.sample(0),
        "all_byte_values": bytes(range(256)),
    }


def corpus(b: Bench) -> dict[str, bytes]:
    """Every seed, by file name (without .bin)."""
    seeds: dict[str, bytes] = {}
    for part in (single_frames, hil_runs, param_sweeps, damaged):
        seeds.update(part(b))
    return seeds


def main(argv: list[str] | None = None) -> int:
    """Write the corpus into the directory given (its old .bin files are removed first)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    args = parser.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for old in args.out_dir.glob("*.bin"):
        old.unlink()
    seeds = corpus(Bench())
    for name, data in seeds.items():
        (args.out_dir / f"{name}.bin").write_bytes(data)
    total = sum(len(data) for data in seeds.values())
    print(f"gen_corpus: {len(seeds)} files, {total} bytes in {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
