"""QGroundControl's connect sequence, step by step, against the real firmware.

The steps, what QGC sends and what it needs back, come from QGC's public source
(src/Vehicle/InitialConnectStateMachine.cc, RequestMessageCoordinator.cc, ParameterManager.cc
and PlanManager.cc): after the first HEARTBEAT from component 1 it asks for AUTOPILOT_VERSION
(MAV_CMD_REQUEST_MESSAGE 148: an ACCEPTED COMMAND_ACK, then the message within 1 s), the
standard modes (435) and the component metadata and information (397, 395), which a vehicle may
refuse, then the parameters (PARAM_REQUEST_LIST to component 0: every index, param_count right,
from component 1), then SYSTEM_TIME, then the mission (MISSION_REQUEST_LIST type 0: a
MISSION_COUNT of that type, then QGC's MISSION_ACK); fence and rally only when the capabilities
say so. QGC releases before 2025-11 also asked for PROTOCOL_VERSION (300) after
AUTOPILOT_VERSION and capped the link at MAVLink 1 when it failed. QGC speaks as system 255,
component 190. Uses the `mav` fixture, so it runs on a real Nano too (--bench-target).
"""
from __future__ import annotations

import time

import pytest

from bench.mavlink.mav import Mav
from bench.testing.core_lib import PARAM_COUNT

QGC_SYSTEM, QGC_COMPONENT = 255, 190          # QGC's default gcsMavlinkSystemID, MAV_COMP_ID_MISSIONPLANNER
ACK_TIMEOUT_S = 1.2                           # QGC's ACK timeout per send of a command
MESSAGE_TIMEOUT_S = 1.0                       # after the ACK, the requested message must come within this
STANDARD_MODES, COMPONENT_METADATA, COMPONENT_INFORMATION = 435, 397, 395


@pytest.fixture
def qgc(mav: Mav) -> Mav:
    """The firmware's link, speaking as QGC does."""
    mav.mav.srcSystem, mav.mav.srcComponent = QGC_SYSTEM, QGC_COMPONENT
    return mav


def _request_message(qgc: Mav, message_id: int, *params: float) -> tuple[object, list]:
    """REQUEST_MESSAGE as QGC sends it; the COMMAND_ACK and what came with and after it."""
    d = qgc.dialect
    values = [float(message_id), *(float(p) for p in params)] + [0.0] * (6 - len(params))
    qgc.send(d.MAVLink_command_long_message(1, 1, d.MAV_CMD_REQUEST_MESSAGE, 0, *values[:7]))
    others: list = []
    ack = qgc.recv_match(["COMMAND_ACK"], ACK_TIMEOUT_S, keep_others=others,
                         condition=lambda m: m.command == d.MAV_CMD_REQUEST_MESSAGE)
    assert ack is not None, f"no COMMAND_ACK for REQUEST_MESSAGE {message_id} within {ACK_TIMEOUT_S} s"
    assert (ack.target_system, ack.target_component) == (QGC_SYSTEM, QGC_COMPONENT), (
        f"the ACK of REQUEST_MESSAGE {message_id} went to {ack.target_system}/{ack.target_component}, not QGC")
    return ack, others


def _expect_message(qgc: Mav, name: str, others: list):
    msg = next((m for m in others if m.get_type() == name), None) or qgc.recv_match([name], MESSAGE_TIMEOUT_S)
    assert msg is not None, f"{name} did not follow its ACCEPTED ACK within {MESSAGE_TIMEOUT_S} s"
    return msg


def test_the_connect_sequence_completes_without_a_timeout(qgc: Mav):
    d = qgc.dialect
    hb = qgc.wait_heartbeat()
    assert hb.get_srcComponent() == 1, "QGC creates a vehicle only for a HEARTBEAT from component 1"
    started = time.monotonic()

    ack, others = _request_message(qgc, 148)                       # 1. AUTOPILOT_VERSION
    assert ack.result == d.MAV_RESULT_ACCEPTED, f"AUTOPILOT_VERSION request: result {ack.result}"
    version = _expect_message(qgc, "AUTOPILOT_VERSION", others)
    assert version.capabilities & d.MAV_PROTOCOL_CAPABILITY_MAVLINK2, "capabilities lack MAVLINK2"
    fence = bool(version.capabilities & d.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
    rally = bool(version.capabilities & d.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)

    ack, others = _request_message(qgc, 300)                       # older QGC: PROTOCOL_VERSION
    assert ack.result == d.MAV_RESULT_ACCEPTED, "a PROTOCOL_VERSION refusal caps older QGC at MAVLink 1"
    assert _expect_message(qgc, "PROTOCOL_VERSION", others).max_version >= 200, "max_version below MAVLink 2"

    for message_id, params in ((STANDARD_MODES, (1,)), (COMPONENT_METADATA, ()), (COMPONENT_INFORMATION, ())):
        ack, _ = _request_message(qgc, message_id, *params)         # 2-3. refusable at once
        assert ack.result in (d.MAV_RESULT_ACCEPTED, d.MAV_RESULT_UNSUPPORTED, d.MAV_RESULT_DENIED), (
            f"REQUEST_MESSAGE {message_id}: result {ack.result}")

    qgc.send(d.MAVLink_param_request_list_message(1, 0))            # 4. parameters, to component 0
    values: dict[int, object] = {}
    deadline = time.monotonic() + 3.0                                 # QGC asks again by index after 3 s
    while len(values) < PARAM_COUNT and time.monotonic() < deadline:
        msg = qgc.recv_match(["PARAM_VALUE"], 0.5)
        if msg is not None:
            values[msg.param_index] = msg
    assert len(values) == PARAM_COUNT, f"{len(values)} of {PARAM_COUNT} parameters within 3 s"
    assert {m.param_count for m in values.values()} == {PARAM_COUNT}, "param_count is not the table's size"
    assert {m.get_srcComponent() for m in values.values()} == {1}, "PARAM_VALUE not from component 1"
    for _ in range(4):
        qgc.send(d.MAVLink_system_time_message(int(time.time() * 1e6), 0))

    for mission_type in [0] + [1] * fence + [2] * rally:               # 5. mission (fence, rally if offered)
        qgc.send(d.MAVLink_mission_request_list_message(1, 1, mission_type))
        count = qgc.recv_match(["MISSION_COUNT"], 1.0)
        assert count is not None and count.mission_type == mission_type, (
            f"no MISSION_COUNT of type {mission_type}: QGC would say the mission transfer failed")
        qgc.send(d.MAVLink_mission_ack_message(1, 1, d.MAV_MISSION_ACCEPTED, mission_type))

    took_s = time.monotonic() - started
    print(f"\nQGC's connect sequence: {took_s:.2f} s of wall time, {PARAM_COUNT} parameters, "
          f"fence {fence}, rally {rally}")
    assert qgc.recv_match(["HEARTBEAT"], 2.0) is not None, "the firmware went quiet after the sequence"
