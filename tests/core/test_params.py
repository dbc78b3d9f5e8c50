"""The parameter table, every refusal path of params_set, and the EEPROM image."""
from __future__ import annotations

import ctypes as C
import math
import struct

import pytest

from bench.hil.paper import PAPER
from bench.testing.core_lib import PARAM_COUNT, PARAMS_VERSION, Params, ParamsInfo

OK, UNKNOWN, NONFINITE, RANGE, NOT_INTEGER, CONFLICT, BUFFER = range(7)
BLANK, MAGIC, VERSION, CRC, INVALID, MIGRATED = range(7, 13)
IMAGE_SIZE = 4 + 4 * PARAM_COUNT + 2
REAL32, UINT8, UINT16, INT32 = 9, 1, 3, 6

SEED_CODE = {**PAPER, "LOOP_MS": 10, "FILTER": 1, "ENKF_N": 16, "TILT_LIMIT": 45, "HIL_TIMEOUT": 250}
MEASURED = {"Q_GYRO", "TRIM_RATE"}     # the defaults that differ from the paper's, by measurement (docs/results.md)
REQUIRED = set(SEED_CODE) | {"ENKF_SEED", "ENKF_NOISE", "TILT_RESUME", "TELEM_HZ", "ATT_HZ", "TRIM_RATE", "TRIM_BRAKE",
                         "TRIM_LIMIT", "TRIM_TAU", "CAL_GYRO", "CAL_PITCH", "RAW_DIV"}


def info(core, i: int) -> ParamsInfo:
    out = ParamsInfo()
    assert core.params_info(i, C.byref(out)) == OK
    return out


def table(core) -> dict[str, ParamsInfo]:
    return {info(core, i).name.decode(): info(core, i) for i in range(core.params_count())}


def get(core, p: Params, name: str) -> float:
    return core.params_get(C.byref(p), core.params_index(name.encode()))


def test_table_has_required_parameters_with_paper_defaults(core):
    t = table(core)
    assert core.params_count() == PARAM_COUNT == len(t)
    assert REQUIRED <= set(t), f"missing parameters: {REQUIRED - set(t)}"
    differ = {name for name, want in SEED_CODE.items() if t[name].default != pytest.approx(want, rel=1e-7)}
    assert differ == MEASURED, (
        f"defaults that differ from the paper's: {sorted(differ)}, expected {sorted(MEASURED)} "
        "(a changed default needs its measurement in docs/results.md)")


def test_table_rows_are_consistent(core):
    for name, row in table(core).items():
        assert 0 < len(name) <= 16, f"{name}: MAVLink param_id is at most 16 chars"
        assert row.min <= row.default <= row.max, f"{name}: default outside [min, max]"
        assert row.type in (REAL32, UINT8, UINT16, INT32), f"{name}: type {row.type}"
        if row.type != REAL32:
            assert row.max < 2 ** 24, f"{name}: integer range must be exact in a float"


def test_integer_parameters_have_integer_types(core):
    t = table(core)
    for name in ("LOOP_MS", "FILTER", "ENKF_N", "ENKF_SEED", "ENKF_NOISE", "HIL_TIMEOUT", "RAW_DIV"):
        assert t[name].type != REAL32, f"{name} should have an integer MAVLink type"
    for name in ("Q_ANGLE", "PID_P", "TILT_LIMIT", "TELEM_HZ", "ATT_HZ"):  # rates: any message interval
        assert t[name].type == REAL32, f"{name} should be REAL32"
    assert (t["ENKF_N"].min, t["ENKF_N"].max) == (2, 32), "ENKF_N range must be 2..32"
    assert (t["ENKF_NOISE"].min, t["ENKF_NOISE"].default, t["ENKF_NOISE"].max) == (0, 0, 1), (
        "ENKF_NOISE: 0 mean-preserving draws (the default) or 1 plain draws")


def test_defaults_fill_the_struct(core, defaults):
    assert defaults.kf.q_angle == pytest.approx(0.001) and defaults.pid.kp == pytest.approx(1790.005)
    assert defaults.filter == 1 and defaults.enkf_n == 16 and defaults.tilt_limit_deg == 45


def test_set_by_name_and_index(core, defaults):
    assert core.params_set(C.byref(defaults), b"PID_P", 1200.0) == OK
    assert defaults.pid.kp == 1200.0
    idx = core.params_index(b"ENKF_N")
    assert core.params_set_index(C.byref(defaults), idx, 24.0) == OK and defaults.enkf_n == 24


def test_name_compare_uses_16_chars_like_mavlink(core):
    padded = b"TILT_RESUME" + b"\0" * 5
    assert core.params_index(padded) == core.params_index(b"TILT_RESUME") >= 0
    assert core.params_index(b"PID") == -1, "a prefix must not match"
    assert core.params_index(b"PID_PX") == -1


@pytest.mark.parametrize("name,value,status", [
    ("NO_SUCH", 1.0, UNKNOWN),
    ("PID_P", math.nan, NONFINITE),
    ("PID_P", math.inf, NONFINITE),
    ("PID_P", -math.inf, NONFINITE),
    ("PID_P", -1.0, RANGE),
    ("ENKF_N", 1.0, RANGE),
    ("ENKF_N", 33.0, RANGE),
    ("FILTER", 4.0, RANGE),
    ("Q_ANGLE", 0.0, RANGE),
    ("ENKF_N", 16.5, NOT_INTEGER),
    ("LOOP_MS", 10.25, NOT_INTEGER),
    ("TILT_RESUME", 45.0, CONFLICT),
    ("TILT_LIMIT", 5.0, CONFLICT),
])
def test_refusals_keep_old_value(core, defaults, name, value, status):
    before = bytes(defaults)
    got = core.params_set(C.byref(defaults), name.encode(), value)
    assert got == status, f"params_set({name}, {value}) returned {got}, expected {status}"
    assert bytes(defaults) == before, f"refused params_set({name}, {value}) changed the parameters"


def test_unknown_index_refused(core, defaults):
    assert core.params_set_index(C.byref(defaults), PARAM_COUNT, 1.0) == UNKNOWN
    assert math.isnan(core.params_get(C.byref(defaults), PARAM_COUNT))
    assert core.params_info(PARAM_COUNT, C.byref(ParamsInfo())) == UNKNOWN


STATUS_COUNT = MIGRATED + 1   # params.h: PARAMS_STATUS_COUNT


def status_text(core, st: int) -> str:
    buf = C.create_string_buffer(50)
    core.params_status_text(st, buf, 50)
    return buf.value.decode()


def test_status_texts_are_distinct_and_fit_statustext(core):
    texts = [status_text(core, st) for st in range(STATUS_COUNT)]
    assert len(set(texts)) == STATUS_COUNT and all(texts), f"status texts not distinct: {texts}"
    assert status_text(core, STATUS_COUNT) == texts[UNKNOWN], "a status out of range must read as unknown"
    assert all(len(t) <= 49 for t in texts), "STATUSTEXT holds 50 chars"
    # a refusal goes out as "NAME: text": it must fit after the longest name
    longest = max(len(name) for name in table(core))
    for st in range(1, 6):
        sent = " " * longest + ": " + texts[st]
        assert len(sent) <= 50, f"{sent.strip()!r} after a {longest}-character name is {len(sent)} > 50 characters"
    short = C.create_string_buffer(8)
    core.params_status_text(RANGE, short, 8)
    assert short.value == texts[RANGE][:7].encode(), "truncation must keep a NUL within len"


def encode(core, p: Params) -> bytearray:
    buf = C.create_string_buffer(IMAGE_SIZE)
    assert core.params_encode(C.byref(p), buf, IMAGE_SIZE) == IMAGE_SIZE
    return bytearray(buf.raw)


def decode(core, image: bytes) -> tuple[int, Params]:
    p = Params()
    st = core.params_decode(C.byref(p), bytes(image), len(image))
    return st, p


def test_image_round_trip(core, defaults):
    core.params_set(C.byref(defaults), b"PID_D", 12.5)
    core.params_set(C.byref(defaults), b"ENKF_SEED", 424242.0)
    st, back = decode(core, encode(core, defaults))
    assert st == OK and bytes(back) == bytes(defaults), "decode(encode(p)) != p"


def test_image_layout(core, defaults):
    img = encode(core, defaults)
    assert img[:4] == bytes([0x42, 0x42, PARAMS_VERSION, PARAM_COUNT]), f"header {img[:4].hex()}"
    assert struct.unpack_from("<f", img, 4)[0] == pytest.approx(0.001), "first value is Q_ANGLE"
    crc = core.params_crc16(bytes(img[:-2]), IMAGE_SIZE - 2)
    assert img[-2:] == crc.to_bytes(2, "little")


def test_crc16_is_ccitt_false(core):
    assert core.params_crc16(b"123456789", 9) == 0x29B1, "CRC-16/CCITT-FALSE check value"


def non_default(core) -> Params:
    p = Params()
    core.params_defaults(C.byref(p))
    core.params_set(C.byref(p), b"PID_P", 1000.0)
    return p


@pytest.mark.parametrize("pos", range(IMAGE_SIZE))
def test_flipped_byte_restores_defaults(core, defaults, pos):
    img = encode(core, non_default(core))
    img[pos] ^= 0x10
    st, p = decode(core, img)
    want = MAGIC if pos < 2 else VERSION if pos < 4 else CRC
    assert st == want, f"byte {pos} flipped: status {st}, expected {want}"
    assert bytes(p) == bytes(defaults), f"byte {pos} flipped: defaults not restored"


def test_wrong_version_restores_defaults(core, defaults):
    img = encode(core, non_default(core))
    img[2] = PARAMS_VERSION - 1   # an older image
    img[-2:] = core.params_crc16(bytes(img[:-2]), IMAGE_SIZE - 2).to_bytes(2, "little")
    st, p = decode(core, img)
    assert st == VERSION and bytes(p) == bytes(defaults)


def test_blank_eeprom_restores_defaults(core, defaults):
    st, p = decode(core, b"\xff" * IMAGE_SIZE)
    assert st == BLANK and bytes(p) == bytes(defaults)


def test_valid_crc_with_bad_value_restores_defaults(core, defaults):
    img = encode(core, non_default(core))
    idx = core.params_index(b"ENKF_N")
    struct.pack_into("<f", img, 4 + 4 * idx, 64.0)
    img[-2:] = core.params_crc16(bytes(img[:-2]), IMAGE_SIZE - 2).to_bytes(2, "little")
    st, p = decode(core, img)
    assert st == INVALID and bytes(p) == bytes(defaults), "out-of-range value behind a good CRC accepted"


def test_short_buffers_refused(core, defaults):
    buf = C.create_string_buffer(IMAGE_SIZE)
    assert core.params_encode(C.byref(defaults), buf, IMAGE_SIZE - 1) == 0
    st, p = decode(core, encode(core, defaults)[:-1])
    assert st == BUFFER and bytes(p) == bytes(defaults)


# Older images: the parameters each version held, in image order (params.h).
V1_NAMES = ["Q_ANGLE", "Q_GYRO", "R_ANGLE", "PID_P", "PID_I", "PID_D", "PID_K", "PID_GUARD", "LOOP_MS", "FILTER",
            "ENKF_N", "ENKF_SEED", "TILT_LIMIT", "TILT_RESUME", "HIL_TIMEOUT", "TELEM_HZ", "ATT_HZ"]
V2_NAMES = V1_NAMES[:12] + ["ENKF_NOISE"] + V1_NAMES[12:]
V3_NAMES = V2_NAMES + ["TRIM_RATE", "TRIM_BRAKE", "TRIM_LIMIT", "TRIM_TAU", "CAL_GYRO", "CAL_PITCH"]


def old_image(core, version: int, names: list[str], values: dict[str, float]) -> bytes:
    """An image of an older version: header, the named values in order, CRC, padded as EEPROM."""
    defaults = Params()
    core.params_defaults(C.byref(defaults))
    floats = [values.get(n, get(core, defaults, n)) for n in names]
    body = bytes([0x42, 0x42, version, len(names)]) + struct.pack(f"<{len(names)}f", *floats)
    crc = core.params_crc16(body, len(body))
    return body + crc.to_bytes(2, "little") + b"\xff" * (IMAGE_SIZE - len(body) - 2)


@pytest.mark.parametrize("version,names", [(1, V1_NAMES), (2, V2_NAMES), (3, V3_NAMES)], ids=["v1", "v2", "v3"])
def test_an_older_image_is_migrated_keeping_its_values(core, defaults, version, names):
    saved = {"PID_P": 1234.5, "TILT_LIMIT": 30.0, "ATT_HZ": 7.0, "ENKF_SEED": 99.0}
    st, p = decode(core, old_image(core, version, names, saved))
    assert st == MIGRATED, f"version {version}: status {st}, expected MIGRATED ({MIGRATED})"
    for name, value in saved.items():
        assert get(core, p, name) == pytest.approx(value), f"version {version}: {name} not kept"
    for name in set(table(core)) - set(names):
        assert get(core, p, name) == get(core, defaults, name), f"version {version}: {name} should be its default"
    text = C.create_string_buffer(40)
    core.params_status_text(MIGRATED, text, 40)
    assert text.value == b"EEPROM older image: migrated", text.value


def test_an_older_image_with_a_bad_crc_restores_the_defaults(core, defaults):
    image = bytearray(old_image(core, 2, V2_NAMES, {"PID_P": 1234.5}))
    image[4 + 4 * len(V2_NAMES)] ^= 0x01
    st, p = decode(core, image)
    assert st == CRC and bytes(p) == bytes(defaults), f"status {st}"
