"""The real firmware in simavr against bad input: garbage on the link, bad parameters, bad EEPROM images.

Garbage (seeded): random bytes, truncated frames, wrong CRCs, MAVLink v1 frames, oversized
payloads (a length byte above the firmware's 64-byte limit, CRC right), valid frames of ids
the firmware does not receive, and a flood at full baud. The firmware must keep its rate
and never act on any of it. A frame cut short leaves any MAVLink v2 framer inside a frame
that swallows the start of the next one; `FramerModel`, a copy of link.cpp's rules, says
which samples that costs, and the firmware must lose exactly those (the bench resends
them, by time_usec, as a lockstep bench does). Run with -s for the counts.
"""
from __future__ import annotations

import math
import random
import struct
from collections import Counter

import pytest

from bench.link.serial import F_CPU_HZ
from bench.mavlink.mav import Mav
from bench.sim import SimHarness, SimLink
from bench.testing.core_lib import PARAMS_VERSION

BYTE_CYCLES = 176                 # simavr's byte time at 1,000,000 baud (11 bits of 16 cycles)
MAX_PAYLOAD = 64                  # the firmware's MAVLINK_MAX_PAYLOAD_LEN
STEP_US = 10_000
MAX_FRAMES_PER_STEP = 200        # a step answers with a few frames; this many means a runaway stream
TILTED = ((-13, 0, 256), (0, 40, 0))   # a constant sample: about 3 deg forward, turning: the PWM moves
FLOOD_BYTES = 300_000             # normal mode: 3.3 s of line time at 1,000,000 baud
HIL_FLOOD_BYTES = 9_000           # HIL mode: 0.1 s of line time, well inside HIL_TIMEOUT
HIL_SAMPLES = 240
SEED = 8
KINDS = ("random_bytes", "truncated", "wrong_crc", "mavlink_v1", "oversized", "unknown_id")
UNKNOWN_IDS = ("HEARTBEAT", "SET_MODE", "COMMAND_INT", "MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE",
               "PARAM_VALUE", "BALANCE_ACTUATOR", "BALANCE_STATE")
RECEIVED = ("BALANCE_HIL_IMU", "PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_SET", "COMMAND_LONG",
            "FILE_TRANSFER_PROTOCOL", "MISSION_REQUEST_LIST")


def message_class(d, name: str):
    """The dialect's message class for a message name."""
    return getattr(d, f"MAVLink_{name.lower()}_message")


def v2_frame(d, msgid: int, payload: bytes, crc_extra: int, seq: int = 0, length: int | None = None) -> bytes:
    """A MAVLink v2 frame from system 255, component 190, with its CRC right for crc_extra."""
    size = len(payload) if length is None else length
    body = bytes([size, 0, 0, seq, 255, 190]) + msgid.to_bytes(3, "little") + payload
    crc = d.x25crc(body)
    crc.accumulate(bytes([crc_extra]))
    return bytes([0xFD]) + body + crc.crc.to_bytes(2, "little")


class Garbage:
    """Seeded bad input of every kind, counted by kind and bytes."""

    def __init__(self, mav: Mav, seed: int):
        self.d = mav.dialect
        self.rng = random.Random(seed)
        self.packer = self.d.MAVLink(None, srcSystem=255, srcComponent=190)
        self.counts: Counter = Counter()
        self.bytes = 0

    def _dangerous(self):
        """A message the firmware would act on, were it to get through."""
        d, rng = self.d, self.rng
        return rng.choice([
            d.MAVLink_param_request_list_message(1, 1),
            d.MAVLink_param_request_read_message(1, 1, b"PID_P", -1),
            d.MAVLink_param_set_message(1, 1, b"PID_P", 12345.0, d.MAV_PARAM_TYPE_REAL32),
            d.MAVLink_command_long_message(1, 1, d.MAV_CMD_DO_SET_MODE, 0, rng.choice([0, 32]), 0, 0, 0, 0, 0, 0),
            d.MAVLink_command_long_message(1, 1, d.MAV_CMD_PREFLIGHT_STORAGE, 0, 2, 0, 0, 0, 0, 0, 0),
            d.MAVLink_command_long_message(1, 1, d.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 0, 1, 0, 0, 0, 0, 0, 0),
            d.MAVLink_balance_hil_imu_message(rng.getrandbits(40), 200, 0, 100, 3000, -3000, 0),
        ])

    def _valid(self, v1: bool = False) -> bytes:
        msg = self._dangerous()
        while v1 and msg.id > 255:
            msg = self._dangerous()
        frame = bytes(msg.pack(self.packer, force_mavlink1=v1))
        self.packer.seq = (self.packer.seq + 1) % 256
        return frame

    def random_bytes(self) -> bytes:
        return self.rng.randbytes(self.rng.randint(1, 80))

    def truncated(self) -> bytes:
        frame = self._valid()
        return frame[:self.rng.randint(1, len(frame) - 1)]

    def wrong_crc(self) -> bytes:
        frame = bytearray(self._valid())
        frame[self.rng.randint(1, len(frame) - 1)] ^= 1 << self.rng.randint(0, 7)
        return bytes(frame)

    def mavlink_v1(self) -> bytes:
        return self._valid(v1=True)

    def oversized(self) -> bytes:
        """A received id with a length byte above the limit and the payload and CRC to match it."""
        cls = message_class(self.d, self.rng.choice(RECEIVED))
        size = self.rng.randint(MAX_PAYLOAD + 1, 255)
        return v2_frame(self.d, cls.id, self.rng.randbytes(size), cls.crc_extra)

    def unknown_id(self) -> bytes:
        """A valid frame of a dialect message the firmware does not receive, or of an id nobody defines."""
        if self.rng.random() < 0.3:
            return v2_frame(self.d, self.rng.randint(60_000, 0xFFFFFF), self.rng.randbytes(self.rng.randint(0, 60)),
                            self.rng.randint(0, 255))
        cls = message_class(self.d, self.rng.choice(UNKNOWN_IDS))
        return v2_frame(self.d, cls.id, self.rng.randbytes(cls.unpacker.size), cls.crc_extra)

    def piece(self) -> bytes:
        """One piece of garbage of a random kind."""
        kind = self.rng.choice(KINDS)
        data = getattr(self, kind)()
        self.counts[kind] += 1
        self.bytes += len(data)
        return data

    def flood(self, size: int) -> bytes:
        """size bytes of back-to-back pieces of every kind."""
        out = bytearray()
        while len(out) < size:
            out += self.piece()
        self.counts["flood"] += 1
        return bytes(out)

    def summary(self) -> str:
        return f"{self.bytes:,} bytes: " + ", ".join(f"{k} {n}" for k, n in sorted(self.counts.items()))


class FramerModel:
    """link.cpp's MAVLink v2 framer, byte for byte: which frames it would commit (ring never full)."""

    def __init__(self, d):
        self.d = d
        self.extra = {message_class(d, n).id: message_class(d, n).crc_extra for n in RECEIVED}
        self.buf: bytearray | None = None
        self.skip = 0

    def feed(self, data: bytes) -> list[bytes]:
        """The frames that data (after what came before) completes."""
        done = []
        for byte in data:
            if self.skip:
                self.skip -= 1
            elif self.buf is None:
                self.buf = bytearray([byte]) if byte == 0xFD else None
            else:
                self._byte(byte, done)
        return done

    def _byte(self, byte: int, done: list) -> None:
        buf = self.buf
        buf.append(byte)
        n = len(buf)
        if (n == 2 and byte > MAX_PAYLOAD) or (n == 3 and byte & ~1):
            self.buf = None
        elif n == 10 and int.from_bytes(buf[7:10], "little") not in self.extra:
            self.buf = None
        elif n == 11 + buf[1]:
            if byte != self._crc() & 0xFF:
                self.buf = None
        elif n == 12 + buf[1]:
            if byte == self._crc() >> 8:
                done.append(bytes(buf))
                self.skip = 13 if buf[2] & 1 else 0
            self.buf = None

    def _crc(self) -> int:
        crc = self.d.x25crc(bytes(self.buf[1:10 + self.buf[1]]))
        crc.accumulate(bytes([self.extra[int.from_bytes(self.buf[7:10], "little")]]))
        return crc.crc

    @property
    def idle(self) -> bool:
        return self.buf is None and not self.skip


# ---------------------------------------------------------------- normal mode


def _boot(elf) -> tuple[SimLink, Mav]:
    link = SimLink(SimHarness(elf).start())
    mav = Mav(link)
    mav.wait_heartbeat()
    mav.drain(0.2)
    return link, mav


def _packed(mav: Mav, msg) -> bytes:
    """msg framed as mav sends it, not sent yet."""
    frame = bytes(msg.pack(mav.mav))
    mav.mav.seq = (mav.mav.seq + 1) % 256
    return frame


def _marker(mav: Mav, model: FramerModel, others: list) -> None:
    """Zeros to end any frame in progress, then a PARAM_REQUEST_READ that must be answered."""
    filler = bytes(12 + MAX_PAYLOAD + 13)   # the longest frame the framer follows: header, payload, CRC, signature
    frame = _packed(mav, mav.dialect.MAVLink_param_request_read_message(1, 1, b"LOOP_MS", -1))
    assert model.feed(filler) == [] and model.feed(frame) == [frame], "the filler did not resynchronise the model"
    mav.link.write(filler + frame)
    assert mav.recv_match(["PARAM_VALUE"], 20.0, keep_others=others) is not None, (
        f"no answer to a PARAM_REQUEST_READ after the garbage: {mav.heard()}")


def _send(mav: Mav, model: FramerModel, data: bytes) -> None:
    model.feed(data)
    mav.link.write(data)


def _normal_mode_run(mav: Mav, garbage: Garbage, model: FramerModel, pieces: int) -> tuple[list, dict, dict]:
    """Garbage pieces, then a flood, each followed by a marker; returns what came back and the stats around."""
    harness = mav.link.harness
    others: list = []
    before = harness.stats()
    for _ in range(pieces):
        _send(mav, model, garbage.piece())
    _marker(mav, model, others)
    flood = garbage.flood(FLOOD_BYTES)
    flood_start = harness.stats()
    _send(mav, model, flood)
    _marker(mav, model, others)
    after = harness.stats()
    print(f"\nnormal mode: {garbage.summary()}; flood of {len(flood):,} bytes in "
          f"{(after['cycles'] - flood_start['cycles']) / F_CPU_HZ * 1e3:.0f} ms emulated "
          f"(line time {len(flood) * BYTE_CYCLES / F_CPU_HZ * 1e3:.0f} ms)")
    return others, before, after


def test_garbage_in_normal_mode_moves_nothing_and_keeps_the_heartbeat(sim_firmware):
    link, mav = _boot(sim_firmware)
    with link:
        d = mav.dialect
        others, before, after = _normal_mode_run(mav, Garbage(mav, SEED), FramerModel(d), 3000)
    kinds = Counter(m.get_type() for m in others)
    assert set(kinds) == {"HEARTBEAT"}, f"the firmware answered garbage: {dict(kinds)}"
    emulated_s = (after["cycles"] - before["cycles"]) / F_CPU_HZ
    print(f"normal mode: {kinds['HEARTBEAT']} HEARTBEATs in {emulated_s:.2f} s emulated")
    assert abs(kinds["HEARTBEAT"] - emulated_s) <= 1.0, (
        f"{kinds['HEARTBEAT']} HEARTBEATs in {emulated_s:.2f} s of firmware time: not 1 Hz under garbage")
    for hb in others:
        assert not hb.base_mode & (d.MAV_MODE_FLAG_HIL_ENABLED | d.MAV_MODE_FLAG_SAFETY_ARMED), (
            f"garbage changed the mode: HEARTBEAT base_mode {hb.base_mode:#04x}")
    assert after["resets"] == 0 and after["motor_duty_max"] == 0, f"motors moved or the AVR reset: {after}"


# ------------------------------------------------------------------- HIL mode


def _hil_boot(elf) -> tuple[SimLink, Mav]:
    link, mav = _boot(elf)
    mav.set_hil(True)
    return link, mav


def _sample_frame(mav: Mav, n: int) -> bytes:
    return _packed(mav, mav.dialect.MAVLink_balance_hil_imu_message(n * STEP_US, *TILTED[0], *TILTED[1]))


def _replies(mav: Mav, n: int, timeout_s: float, kept: list) -> list:
    """The BALANCE_ACTUATORs up to sample n's BALANCE_STATE or timeout_s of silence; all frames go to kept."""
    got = []
    for _ in range(MAX_FRAMES_PER_STEP):
        msg = mav.recv(timeout_s)
        if msg is None:
            break
        kept.append(msg)
        if msg.get_type() == "BALANCE_ACTUATOR":
            got.append(msg)
        if msg.get_type() == "BALANCE_STATE" and msg.time_usec == n * STEP_US:
            break
    else:
        raise AssertionError(f"sample {n}: {MAX_FRAMES_PER_STEP} frames and no BALANCE_STATE")
    return got


def _exchange(mav: Mav, model: FramerModel, garbage: bytes, n: int, kept: list) -> int:
    """Garbage then sample n, resent while the framer model says it was swallowed; returns the resends."""
    sample = _sample_frame(mav, n)
    data = garbage + sample
    for resends in range(4):
        frames = model.feed(data)
        assert all(f == sample for f in frames), "the garbage holds a valid frame: pick another seed"
        taken = bool(frames)
        mav.link.write(data)
        got = _replies(mav, n, 2.0 if taken else 0.1, kept)
        assert len(got) == (1 if taken else 0), (
            f"sample {n} (resend {resends}): {len(got)} BALANCE_ACTUATOR where the framer model expects "
            f"{int(taken)}: {[(m.time_usec, m.step) for m in got]}")
        if taken:
            return resends
        data = sample
    raise AssertionError(f"sample {n} never got through after its garbage")


def _hil_run(mav: Mav, garbage: Garbage | None) -> tuple[list, dict]:
    """HIL_SAMPLES constant samples, each after garbage (a flood every 40th); the frames back and the stats."""
    model = FramerModel(mav.dialect)
    kept: list = []
    resends = 0
    steps_before = mav.link.harness.stats()["steps"]
    for n in range(1, HIL_SAMPLES + 1):
        junk = b"" if garbage is None else garbage.flood(HIL_FLOOD_BYTES) if n % 40 == 0 else garbage.piece()
        resends += _exchange(mav, model, junk, n, kept)
    stats = mav.link.harness.stats()
    stats["steps_run"] = stats["steps"] - steps_before
    stats["resends"] = resends
    return kept, stats


def _payloads(frames: list, kind: str) -> list[bytes]:
    return [bytes(m.get_payload()) for m in frames if m.get_type() == kind]


def test_garbage_in_hil_mode_changes_no_step(sim_firmware):
    """Every sample that reaches the firmware gets one reply; garbage none, and the PWM is a clean run's."""
    link, mav = _hil_boot(sim_firmware)
    with link:
        clean, _ = _hil_run(mav, None)
    link, mav = _hil_boot(sim_firmware)
    with link:
        garbage = Garbage(mav, SEED + 1)
        dirty, stats = _hil_run(mav, garbage)
    print(f"\nHIL mode: {HIL_SAMPLES} samples after {garbage.summary()}; "
          f"{stats['resends']} samples swallowed by the garbage before them, as the framer model says")
    actuators = [m for m in dirty if m.get_type() == "BALANCE_ACTUATOR"]
    assert [m.time_usec for m in actuators] == [n * STEP_US for n in range(1, HIL_SAMPLES + 1)], (
        "replies lost, repeated or stamped with a time no sample had")
    assert [m.step for m in actuators] == list(range(actuators[0].step, actuators[0].step + HIL_SAMPLES)), (
        "the firmware's step counter skipped: garbage ran a step")
    assert stats["steps_run"] == HIL_SAMPLES, f"{stats['steps_run']} control steps for {HIL_SAMPLES} samples"
    pwm = [(m.pwm_left, m.pwm_right) for m in actuators]
    assert len(set(pwm)) > 1, "the PWM never changed: the comparison proves nothing"
    for kind in ("BALANCE_ACTUATOR", "BALANCE_STATE"):
        assert _payloads(dirty, kind) == _payloads(clean, kind), (
            f"{kind} under garbage differs from the clean run with the same samples (PWM, flags, filter state)")
    foreign = Counter(m.get_type() for m in dirty) - Counter(m.get_type() for m in clean)
    assert not foreign, f"garbage brought answers a clean run does not: {dict(foreign)}"


# ------------------------------------------------------------------ parameters


def _bad_values(limits: tuple[float, float, bool]) -> list[float]:
    """NaN, the infinities, just outside both ends of the range, and a fraction for an integer."""
    low, high, integer = limits
    values = [math.nan, math.inf, -math.inf, low - max(1.0, abs(low)), high + max(1.0, abs(high))]
    return values + ([low + 0.5] if integer else [])


PARAM_LIMITS = {   # (min, max, integer) of params.c's table
    "Q_ANGLE": (1e-7, 10.0, False), "Q_GYRO": (1e-7, 10.0, False), "R_ANGLE": (1e-6, 10.0, False),
    "PID_P": (0.0, 100000.0, False), "PID_I": (0.0, 100000.0, False), "PID_D": (0.0, 100000.0, False),
    "PID_K": (0.0, 100.0, False), "PID_GUARD": (0.0, 1000.0, False), "LOOP_MS": (1.0, 100.0, True),
    "FILTER": (0.0, 3.0, True), "ENKF_N": (2.0, 32.0, True), "ENKF_SEED": (1.0, 16777215.0, True),
    "ENKF_NOISE": (0.0, 1.0, True),
    "TRIM_RATE": (0.0, 90.0, False), "TRIM_BRAKE": (0.0, 45.0, False), "TRIM_LIMIT": (0.0, 30.0, False),
    "TRIM_TAU": (0.01, 10.0, False), "CAL_GYRO": (-100.0, 100.0, False), "CAL_PITCH": (-30.0, 30.0, False),
    "TILT_LIMIT": (5.0, 90.0, False), "TILT_RESUME": (0.5, 45.0, False), "HIL_TIMEOUT": (20.0, 60000.0, True),
    "TELEM_HZ": (0.0, 100.0, False), "ATT_HZ": (0.0, 50.0, False), "RAW_DIV": (0.0, 255.0, True),
}


def _refusal(mav: Mav, name: str, value: float, old: float) -> str:
    """PARAM_SET name=value; asserts the old value is echoed; returns the STATUSTEXT that says why."""
    others: list = []
    echoed = mav.set_param(name, value, keep_others=others)
    assert echoed == old or (math.isnan(echoed) and math.isnan(old)), (
        f"{name}={value} answered {echoed}, not the unchanged {old}")
    why = [m.text for m in others if m.get_type() == "STATUSTEXT" and m.text.startswith(name + ":")]
    assert why, f"no STATUSTEXT saying why {name}={value} was refused: {[m.get_type() for m in others]}"
    return why[0]


def test_every_parameter_refuses_bad_values_and_echoes_the_old_one(mav: Mav):
    """test_hil_mode covers PID_P; here every parameter in the table, with every kind of bad value."""
    old = mav.read_params()
    assert set(old) == set(PARAM_LIMITS), f"the table changed: update PARAM_LIMITS ({sorted(old)})"
    tried = Counter()
    for name, limits in PARAM_LIMITS.items():
        for value in _bad_values(limits):
            reason = _refusal(mav, name, value, old[name])
            assert "refused" in reason, f"{name}={value}: {reason!r}"
            tried["nan/inf" if not math.isfinite(value) else "range/fraction"] += 1
    conflict = _refusal(mav, "TILT_RESUME", old["TILT_LIMIT"], old["TILT_RESUME"])
    assert "refused" in conflict, f"TILT_RESUME=TILT_LIMIT: {conflict!r}"
    print(f"\nparameters: {sum(tried.values()) + 1} bad PARAM_SETs ({dict(tried)}, 1 conflict), all refused")
    assert mav.read_params() == old, "a refused PARAM_SET changed the parameter list"


@pytest.mark.parametrize("name", ["PID_Q", "pid_p", "PID_P_", "", "ABCDEFGHIJKLMNOP", "Q_ANGLE\x01"])
def test_unknown_parameter_names_are_refused_in_statustext(mav: Mav, name: str):
    """The firmware's convention: no PARAM_VALUE for a name it lacks (nothing to echo), a STATUSTEXT instead."""
    old = mav.read_params()
    d = mav.dialect
    mav.send(d.MAVLink_param_set_message(1, 1, name.encode(), 1.0, d.MAV_PARAM_TYPE_REAL32))
    said = mav.drain(0.3)
    assert not [m for m in said if m.get_type() == "PARAM_VALUE"], f"PARAM_SET {name!r} got a PARAM_VALUE: {said}"
    texts = [m.text for m in said if m.get_type() == "STATUSTEXT"]
    assert any("unknown name" in t and t.startswith(name[:16]) for t in texts), (
        f"no STATUSTEXT naming the unknown {name!r}: {texts}")
    assert mav.read_params() == old, f"PARAM_SET {name!r} changed the parameter list"


# ---------------------------------------------------------------------- EEPROM

EEPROM_BYTES = 1024
IMAGE_BYTES = 4 + 4 * len(PARAM_LIMITS) + 2


def crc16_ccitt_false(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF), as params.c checks its image."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def eeprom_image(values: list[float], version: int = PARAMS_VERSION) -> bytes:
    """params.h's image ('BB', version, count, float32 values, CRC), padded as an erased EEPROM."""
    body = b"BB" + bytes([version, len(values)]) + struct.pack(f"<{len(values)}f", *values)
    return body + crc16_ccitt_false(body).to_bytes(2, "little") + b"\xff" * (EEPROM_BYTES - len(body) - 2)


@pytest.fixture(scope="module")
def defaults(bench_target, firmware) -> dict[str, float]:
    """The firmware's default parameters, in table order (its PARAM_VALUE order), from a blank EEPROM."""
    if not bench_target.is_sim:
        pytest.skip("needs the simavr target (--bench-target sim)")
    link, mav = _boot(firmware)
    with link:
        return mav.read_params()


def _damaged(defaults: dict[str, float], damage: str, rng: random.Random) -> bytes:
    """An image of the defaults with R_ANGLE = 0.5, damaged as named."""
    order = list(defaults)
    values = [0.5 if name == "R_ANGLE" else defaults[name] for name in order]
    if damage == "nan_good_crc":
        values[order.index("Q_GYRO")] = math.nan
        return eeprom_image(values)
    if damage == "tilt_conflict_good_crc":
        values[order.index("TILT_RESUME")] = values[order.index("TILT_LIMIT")]
        return eeprom_image(values)
    if damage == "newer_version_good_crc":
        return eeprom_image(values, version=PARAMS_VERSION + 1)
    image = bytearray(eeprom_image(values))
    where = {"magic": 0, "count": 3, "value_byte": rng.randint(4, IMAGE_BYTES - 3), "crc_byte": IMAGE_BYTES - 1}
    if damage == "zeros":
        image[:] = bytes(EEPROM_BYTES)
    elif damage != "good":
        image[where[damage]] ^= 1 << rng.randint(0, 7)
    return bytes(image)


def _boot_with_image(elf, tmp_path, image: bytes) -> tuple[list[str], dict[str, float]]:
    """Boot the firmware on this EEPROM image; its STATUSTEXTs at boot and its parameters."""
    eeprom = tmp_path / "eeprom.bin"
    eeprom.write_bytes(image)
    link = SimLink(SimHarness(elf, eeprom=eeprom).start())
    with link:
        mav = Mav(link)
        before: list = []
        mav.wait_heartbeat(keep_others=before)
        said = [m.text for m in before + mav.drain(0.3) if m.get_type() == "STATUSTEXT"]
        return said, mav.read_params()


EEPROM_CASES = [("good", None), ("magic", "bad magic"), ("count", "wrong version"), ("value_byte", "bad CRC"),
                ("crc_byte", "bad CRC"), ("zeros", "bad magic"), ("nan_good_crc", "bad value"),
                ("tilt_conflict_good_crc", "bad value"), ("newer_version_good_crc", "wrong version")]


@pytest.mark.parametrize("damage,reason", EEPROM_CASES)
def test_eeprom_image_is_loaded_or_defaults_restored_with_a_reason(sim_firmware, defaults, tmp_path, damage, reason):
    """test_hil_mode damages a saved image (a flipped value byte, the version, all 0xFF); these are the rest."""
    image = _damaged(defaults, damage, random.Random(f"{SEED}{damage}"))
    said, params = _boot_with_image(sim_firmware, tmp_path, image)
    eeprom_said = [t for t in said if "EEPROM" in t]
    if reason is None:
        assert not eeprom_said and params["R_ANGLE"] == pytest.approx(0.5), (
            f"a good image was not loaded (the test's encoder is wrong?): {eeprom_said}, R_ANGLE {params['R_ANGLE']}")
        return
    assert any(reason in t and "defaults" in t for t in eeprom_said), f"{damage}: STATUSTEXT {said} lacks {reason!r}"
    assert params == defaults, f"{damage}: not the defaults: {params}"


def test_an_older_eeprom_image_is_migrated(sim_firmware, defaults, tmp_path):
    """A version 2 image (18 values: before the speed hold's and the calibration's parameters)
    keeps its values; the newer parameters take their defaults; the boot says so."""
    names = list(defaults)[:18]
    values = [0.5 if name == "R_ANGLE" else defaults[name] for name in names]
    said, params = _boot_with_image(sim_firmware, tmp_path, eeprom_image(values, version=2))
    assert "EEPROM older image: migrated" in said, f"STATUSTEXT at boot: {said}"
    assert params["R_ANGLE"] == pytest.approx(0.5), f"the image's R_ANGLE was not kept: {params['R_ANGLE']}"
    newer = {k: v for k, v in params.items() if k not in names}
    assert newer == {k: defaults[k] for k in newer} and "TRIM_RATE" in newer, f"newer parameters: {newer}"
