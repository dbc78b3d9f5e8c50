"""Message intervals and data streams, against the real firmware: MAV_CMD_SET/GET_MESSAGE_INTERVAL
and REQUEST_DATA_STREAM set the same parameters as PARAM_SET (RAW_DIV, TELEM_HZ, ATT_HZ), and a
rate the link cannot carry is refused, by either path, with the figures in its STATUSTEXT.

The protocol tests use the `mav` fixture, so they also run on a real Nano (--bench-target); they
put the parameters they change back. The rate and budget tests run the firmware in simavr.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from bench.mavlink.mav import Mav
from bench.sim import SimLink, build_firmware
from bench.testing.sim import boot

RAW_IMU, BALANCE_STATE, ATTITUDE, HEARTBEAT, ATTITUDE_QUATERNION = 27, 53102, 30, 0, 31
STREAM_PARAMS = ("RAW_DIV", "TELEM_HZ", "ATT_HZ", "LOOP_MS")
AT_REST = (0, 0, 256, 0, 0, 0)
STEP_US = 10_000
SHARE = 0.75               # streams.h: the streams' share of the link
BITS_PER_BYTE = 11         # link.h: the firmware plans with simavr's 11 bits a byte


@contextmanager
def restored(mav: Mav) -> Iterator[dict[str, float]]:
    """The stream parameters as they are; put back afterwards (a real board keeps them until reset)."""
    before = {name: value for name, value in mav.read_params().items() if name in STREAM_PARAMS}
    try:
        yield before
    finally:
        for name in ("RAW_DIV", "TELEM_HZ", "ATT_HZ"):   # lower rates first: each set must fit
            mav.set_param(name, 0.0)
        for name, value in before.items():
            mav.set_param(name, value)


def interval(mav: Mav, command: int, message_id: int, *params: float) -> tuple[int, object, list]:
    """Send an interval command; its result, the MESSAGE_INTERVAL that followed (or None), and the rest."""
    others: list = []
    result = mav.command(command, message_id, *params, keep_others=others)
    others += mav.listen(0.3)
    reply = next((m for m in others if m.get_type() == "MESSAGE_INTERVAL" and m.message_id == message_id), None)
    return result, reply, others


def get_interval(mav: Mav, message_id: int) -> int:
    d = mav.dialect
    result, reply, _ = interval(mav, d.MAV_CMD_GET_MESSAGE_INTERVAL, message_id)
    assert result == d.MAV_RESULT_ACCEPTED, f"GET_MESSAGE_INTERVAL {message_id}: result {result}"
    assert reply is not None, f"GET_MESSAGE_INTERVAL {message_id} accepted but no MESSAGE_INTERVAL followed"
    return reply.interval_us


def set_interval(mav: Mav, message_id: int, interval_us: float) -> tuple[int, int | None, list]:
    """SET_MESSAGE_INTERVAL; its result, the interval the MESSAGE_INTERVAL after it reports, the rest."""
    result, reply, others = interval(mav, mav.dialect.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, interval_us)
    return result, None if reply is None else reply.interval_us, others


def texts(messages) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]


def test_get_message_interval_reports_each_stream_from_its_parameter(mav: Mav):
    params = mav.read_params()
    loop_us = params["LOOP_MS"] * 1000
    expected = {RAW_IMU: params["RAW_DIV"] * loop_us if params["RAW_DIV"] else -1,
                BALANCE_STATE: int(1000 / params["TELEM_HZ"]) * 1000 if params["TELEM_HZ"] else -1,
                ATTITUDE: int(1000 / params["ATT_HZ"]) * 1000 if params["ATT_HZ"] else -1,
                HEARTBEAT: 1_000_000}
    got = {message_id: get_interval(mav, message_id) for message_id in expected}
    assert got == expected, f"MESSAGE_INTERVAL {got}, the parameters {params} give {expected}"
    d = mav.dialect
    result, reply, _ = interval(mav, d.MAV_CMD_GET_MESSAGE_INTERVAL, ATTITUDE_QUATERNION)
    assert result == d.MAV_RESULT_DENIED and reply is None, (
        f"GET_MESSAGE_INTERVAL of a message the firmware never sends: result {result}, reply {reply}")


def test_set_message_interval_and_param_set_are_one_setting(mav: Mav):
    d = mav.dialect
    with restored(mav):
        result, now_us, others = set_interval(mav, BALANCE_STATE, 250_000)
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, 250_000), f"BALANCE_STATE at 250 ms: {result}, {now_us}"
        echoed = [m.param_value for m in others if m.get_type() == "PARAM_VALUE" and m.param_id == "TELEM_HZ"]
        assert echoed == [4.0], f"the interval's PARAM_VALUE echo of TELEM_HZ: {echoed} (expected [4.0])"
        assert mav.set_param("TELEM_HZ", 2.5) == 2.5, "PARAM_SET TELEM_HZ 2.5 refused"
        assert get_interval(mav, BALANCE_STATE) == 400_000, "PARAM_SET TELEM_HZ 2.5 is not GET's 400 ms"
        loop_ms = mav.read_params()["LOOP_MS"]
        result, now_us, _ = set_interval(mav, RAW_IMU, 4 * loop_ms * 1000)
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, 4 * loop_ms * 1000), f"RAW_IMU every 4 steps: {now_us}"
        assert mav.read_params()["RAW_DIV"] == 4, "RAW_IMU's interval of 4 steps is not RAW_DIV 4"
        result, now_us, _ = set_interval(mav, RAW_IMU, 1)              # faster than the loop: every step
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, loop_ms * 1000), f"RAW_IMU at 1 us: {now_us}"
        result, now_us, _ = set_interval(mav, ATTITUDE, -1)
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, -1), f"ATTITUDE off: {result}, {now_us}"
        assert mav.read_params()["ATT_HZ"] == 0, "ATTITUDE off is not ATT_HZ 0"
        result, now_us, _ = set_interval(mav, ATTITUDE, 0)             # 0: the default
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, 200_000), f"ATTITUDE at its default: {now_us}"


@pytest.mark.parametrize("message_id,value", [(BALANCE_STATE, -5.0), (BALANCE_STATE, math.nan),
                                              (ATTITUDE_QUATERNION, 100_000.0)],
                         ids=["negative", "nan", "not-a-stream"])
def test_set_message_interval_refuses_what_is_no_interval(mav: Mav, message_id, value):
    d = mav.dialect
    with restored(mav) as before:
        result, _, _ = set_interval(mav, message_id, value)
        assert result == d.MAV_RESULT_DENIED, f"SET_MESSAGE_INTERVAL {message_id} {value}: result {result}"
        after = {name: value for name, value in mav.read_params().items() if name in STREAM_PARAMS}
        assert after == before, f"a refused interval changed the rates: {before} -> {after}"


def test_the_heartbeat_stays_at_one_hertz(mav: Mav):
    d = mav.dialect
    result, now_us, others = set_interval(mav, HEARTBEAT, 500_000)
    assert (result, now_us) == (d.MAV_RESULT_DENIED, 1_000_000), f"HEARTBEAT at 500 ms: {result}, {now_us}"
    assert "HEARTBEAT stays at 1 Hz" in texts(others), f"no reason given: {texts(others)}"
    for value in (0, 1_000_000):
        result, now_us, _ = set_interval(mav, HEARTBEAT, value)
        assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, 1_000_000), f"HEARTBEAT at {value}: {result}"


def test_request_data_stream_sets_the_rates_as_ardupilot_groups_them(mav: Mav):
    """MAV_DATA_STREAM_ALL at 4 Hz (what MAVProxy asks on connecting), then one group off at a time."""
    d = mav.dialect
    with restored(mav) as before:
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_ALL, 4, 1))
        mav.listen(0.3)
        params = mav.read_params()
        steps = round(1000 / (before["LOOP_MS"] * 4))
        assert (params["RAW_DIV"], params["TELEM_HZ"], params["ATT_HZ"]) == (steps, 4, 4), (
            f"ALL at 4 Hz: RAW_DIV {params['RAW_DIV']} (expected {steps}), TELEM_HZ {params['TELEM_HZ']}, "
            f"ATT_HZ {params['ATT_HZ']}")
        for group, name in ((d.MAV_DATA_STREAM_EXTRA1, "ATT_HZ"), (d.MAV_DATA_STREAM_RAW_SENSORS, "RAW_DIV"),
                            (d.MAV_DATA_STREAM_EXTENDED_STATUS, "TELEM_HZ")):
            mav.send(d.MAVLink_request_data_stream_message(1, 1, group, 4, 0))      # stop
            mav.listen(0.3)
            assert mav.read_params()[name] == 0, f"stopping stream group {group} did not turn {name} off"
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_RAW_CONTROLLER, 7, 1))
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_POSITION, 9, 1))  # none of ours
        mav.send(d.MAVLink_request_data_stream_message(2, 1, d.MAV_DATA_STREAM_ALL, 9, 1))      # another system's
        mav.listen(0.3)
        params = mav.read_params()
        assert (params["RAW_DIV"], params["TELEM_HZ"], params["ATT_HZ"]) == (0, 7, 0), (
            f"RAW_CONTROLLER at 7 Hz should set only TELEM_HZ: {params}")


# ------------------------------------------------------------ the link budget (simavr)

FRAME_BYTES = {"RAW_IMU": 29 + 12, "BALANCE_STATE": 55 + 12, "ATTITUDE": 28 + 12, "HEARTBEAT": 9 + 12}


def streams_bytes_per_s(params: dict[str, float]) -> int:
    """What streams.cpp counts: whole frames at each stream's rate."""
    raw_hz = 1000 / (params["LOOP_MS"] * params["RAW_DIV"]) if params["RAW_DIV"] else 0
    return int(raw_hz * FRAME_BYTES["RAW_IMU"] + params["TELEM_HZ"] * FRAME_BYTES["BALANCE_STATE"]
               + params["ATT_HZ"] * FRAME_BYTES["ATTITUDE"]) + FRAME_BYTES["HEARTBEAT"]


def boot_at(baud: int, **harness_options) -> tuple[SimLink, Mav, list]:
    """The firmware built for baud in simavr, after its first HEARTBEAT; also what came before it."""
    return boot(build_firmware(baud), baud=baud, **harness_options)


def test_a_rate_the_link_cannot_carry_is_refused_by_every_path(sim_firmware):
    """At 115200 baud the streams may take 7,854 B/s: BALANCE_STATE at 100 Hz (with RAW_IMU every
    step) is refused by SET_MESSAGE_INTERVAL, PARAM_SET and REQUEST_DATA_STREAM alike, each saying
    what the streams would need; the rate stays as it was. Lowering a rate is always taken."""
    budget = int(115200 // BITS_PER_BYTE * SHARE)
    link, mav, _ = boot_at(115200)
    with link:
        d = mav.dialect
        params = mav.read_params()
        over = streams_bytes_per_s(dict(params, TELEM_HZ=100))
        assert over > budget, f"the test needs a rate over the budget: {over} <= {budget}"
        result, now_us, others = set_interval(mav, BALANCE_STATE, 10_000)
        want = f"TELEM_HZ: refused: streams {over} B/s > {budget}"
        assert result == d.MAV_RESULT_DENIED and want in texts(others), (
            f"SET_MESSAGE_INTERVAL over the link: result {result}, said {texts(others)}, expected {want!r}")
        assert now_us == 1_000_000 // params["TELEM_HZ"], f"MESSAGE_INTERVAL after the refusal: {now_us}"
        others = []
        assert mav.set_param("TELEM_HZ", 100, keep_others=others) == params["TELEM_HZ"], "PARAM_SET taken"
        assert want in texts(others + mav.listen(0.3)), f"PARAM_SET over the link said {texts(others)}"
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_ALL, 100, 1))
        said = texts(mav.listen(0.3))
        assert any(t.startswith("TELEM_HZ: refused: streams") for t in said), f"REQUEST_DATA_STREAM said {said}"
        after = mav.read_params()
        assert after["TELEM_HZ"] == params["TELEM_HZ"], f"a refused rate changed TELEM_HZ to {after['TELEM_HZ']}"
        assert mav.set_param("TELEM_HZ", 1) == 1, "lowering a rate was refused"
    link, mav, _ = boot_at(1_000_000)
    with link:
        assert mav.set_param("TELEM_HZ", 100) == 100, "at 1,000,000 baud the link carries BALANCE_STATE at 100 Hz"


def test_loop_ms_counts_in_the_budget_through_raw_imu(sim_firmware):
    """RAW_IMU goes every RAW_DIV-th step, so a shorter LOOP_MS is a faster stream."""
    link, mav, _ = boot_at(115200)
    with link:
        others: list = []
        assert mav.set_param("LOOP_MS", 2, keep_others=others) == 10, "LOOP_MS 2 (RAW_IMU at 500 Hz) taken"
        assert any(t.startswith("LOOP_MS: refused: streams") for t in texts(others + mav.listen(0.3))), (
            "LOOP_MS 2 at 115200 baud was refused without the link's reason")
        assert mav.set_param("RAW_DIV", 5) == 5 and mav.set_param("LOOP_MS", 2) == 2, (
            "LOOP_MS 2 with RAW_IMU every 5th step (100 Hz) should fit")


# ------------------------------------------------------------ the rates, measured (simavr)

def stamps_of(messages, kind: str) -> list[int]:
    """The firmware-time stamps of one message kind, in us."""
    if kind == "ATTITUDE":
        return [m.time_boot_ms * 1000 for m in messages if m.get_type() == kind]
    return [m.time_usec for m in messages if m.get_type() == kind]


def gaps(stamps: list[int]) -> list[int]:
    return [b - a for a, b in zip(stamps, stamps[1:])]


def collect_sim_seconds(mav: Mav, sim_seconds: float) -> list:
    """Every message until the HEARTBEATs' firmware clock has moved sim_seconds on."""
    messages: list = []
    beats = 0
    for _ in range(int(sim_seconds + 1) * 1000):   # far more than normal mode sends in that time
        msg = mav.recv(3.0)
        assert msg is not None, f"the firmware went quiet ({mav.heard()})"
        messages.append(msg)
        beats += msg.get_type() == "HEARTBEAT"
        if beats > sim_seconds:
            return messages
    raise AssertionError(f"{len(messages)} messages and only {beats} HEARTBEATs: {mav.heard()}")


def test_normal_mode_sends_each_stream_at_the_interval_set(sim_firmware):
    """Normal mode with the emulated IMU: RAW_IMU every 4th step, BALANCE_STATE every
    250 ms and ATTITUDE every 100 ms (each within one step: they go between steps), and a stream
    turned off sends nothing."""
    link, mav, _ = boot_at(1_000_000, imu=AT_REST, free_run=True)
    with link:
        d = mav.dialect
        for message_id, interval_us in ((RAW_IMU, 4 * STEP_US), (BALANCE_STATE, 250_000), (ATTITUDE, 100_000)):
            result, now_us, _ = set_interval(mav, message_id, interval_us)
            assert (result, now_us) == (d.MAV_RESULT_ACCEPTED, interval_us), f"{message_id}: {result}, {now_us}"
        mav.listen(0.3)
        messages = collect_sim_seconds(mav, 3)
        raw = set(gaps(stamps_of(messages, "RAW_IMU")))   # step stamps: micros(), 4 us resolution
        assert raw and all(abs(g - 4 * STEP_US) <= STEP_US // 100 for g in raw), (
            f"RAW_IMU gaps {sorted(raw)} us, expected every 4th 10 ms step (within 1 %) only")
        for kind, interval_us in (("BALANCE_STATE", 250_000), ("ATTITUDE", 100_000)):
            got = gaps(stamps_of(messages, kind))
            assert got and all(interval_us - STEP_US <= g <= interval_us + STEP_US for g in got), (
                f"{kind} gaps {sorted(set(got))} us, expected {interval_us} us within a step")
        assert set_interval(mav, ATTITUDE, -1)[0] == d.MAV_RESULT_ACCEPTED
        mav.send(d.MAVLink_request_data_stream_message(1, 1, d.MAV_DATA_STREAM_RAW_SENSORS, 0, 0))
        mav.listen(0.3)
        quiet = collect_sim_seconds(mav, 1)
        kinds = {m.get_type() for m in quiet}
        assert not kinds & {"ATTITUDE", "RAW_IMU"}, f"streams turned off still sent: {sorted(kinds)}"
        assert "BALANCE_STATE" in kinds, f"BALANCE_STATE stopped with the others: {sorted(kinds)}"


def test_rates_from_an_image_saved_at_a_faster_baud_rate_are_kept_and_reported(sim_firmware, tmp_path):
    """An EEPROM image saved by the 1,000,000 baud build with BALANCE_STATE at 100 Hz, loaded by
    the 115200 build: the rates stay as saved (the streams then slip) and the boot says so."""
    from bench.hil.sensor_ride import save_parameters

    eeprom = tmp_path / "eeprom.bin"
    save_parameters(build_firmware(1_000_000), {"TELEM_HZ": 100}, eeprom)
    link, mav, before = boot_at(115200, eeprom=eeprom)
    with link:
        said = texts(before + mav.listen(0.5))
        params = mav.read_params()
    need = streams_bytes_per_s(params)
    want = f"streams exceed the link: {need} B/s > {int(115200 // BITS_PER_BYTE * SHARE)}"
    assert params["TELEM_HZ"] == 100, f"the saved TELEM_HZ became {params['TELEM_HZ']}"
    assert want in said, f"the boot said {said}, not {want!r}"
