"""A damaged link in the closed loop: the lockstep resynchronises, the firmware never acts on
a damaged frame, the recording keeps what arrived and says where, failures are reported."""
from __future__ import annotations

import pytest

from bench.hil.runner import RideError, boot_hil
from bench.link.faults import FaultyLink, LinkFaults
from bench.mavlink.frames import message_id
from bench.mavlink.mav import Mav
from bench.mavlink.tlog import TlogReader
from bench.target import open_target
from bench.testing.core_lib import PARAM_COUNT

RIDE_S = 1.0


def _steps(log, count=None):
    """What the firmware did, step by step: PWM and estimate (exact floats)."""
    rows = list(zip(log.time_s, log.pwm_left, log.pwm_right, log.estimate_rad, log.variance_rad2))
    return rows[:count] if count else rows


def _replies(record):
    """The recording's BALANCE_ACTUATOR frames as (time_usec, step), in order."""
    return [(r.msg.time_usec, r.msg.step) for r in TlogReader(record) if r.msg.get_type() == "BALANCE_ACTUATOR"]


def _assert_each_sample_stepped_once(record):
    by_time: dict[int, set[int]] = {}
    for time_us, step in _replies(record):
        by_time.setdefault(time_us, set()).add(step)
    twice = {t: s for t, s in by_time.items() if len(s) > 1}
    assert not twice, f"samples answered by more than one control step: {twice}"
    steps = [next(iter(by_time[t])) for t in sorted(by_time)]
    gaps = [(a, b) for a, b in zip(steps, steps[1:]) if b != a + 1]
    assert not gaps, f"control steps not consecutive across samples: {gaps[:5]}"


@pytest.mark.sim
def test_one_percent_damage_both_ways_changes_nothing_but_time(hil):
    clean = hil("stand", duration_s=RIDE_S)
    faults = LinkFaults(flipped=0.006, lost=0.002, doubled=0.002, seed=3)
    faulty = hil("stand", duration_s=RIDE_S, link_faults=faults)
    link = faulty.summary.link
    injected = sum(link["injected"][d].get(k, 0) for d in link["injected"] for k in ("lost", "flipped", "doubled"))
    print(f"\n1 % both ways: {injected} bytes damaged, {link['bad_frames']} bad frames, {link['resends']} resends, "
          f"{faulty.summary.steps} steps")
    assert injected > 0 and link["resends"] > 0 and link["bad_frames"] > 0, f"no damage happened: {link}"
    assert _steps(faulty.runner.log) == _steps(clean.runner.log), (
        "with a damaged link the firmware computed something else: it acted on a damaged or repeated frame")
    _assert_each_sample_stepped_once(faulty.summary.record)
    assert not link["failsafes"], f"the link failsafe tripped: {link['failsafes']}"


@pytest.mark.sim
def test_the_recording_keeps_every_frame_that_arrived_and_marks_the_damage(hil):
    faulty = hil("stand", duration_s=RIDE_S, link_faults=LinkFaults(flipped=0.01, seed=4))
    records = list(TlogReader(faulty.summary.record))
    received = sum(1 for r in records if r.msg.get_srcSystem() == 1)
    assert received == faulty.runner.mav.frames_in, (
        f"the recording has {received} frames from the firmware, {faulty.runner.mav.frames_in} arrived")
    marks = [r.msg.text for r in records if r.msg.get_type() == "STATUSTEXT" and r.msg.text.startswith("link step")]
    resent = sum(int(text.split("resent ")[1].split()[0]) for text in marks)
    assert marks and resent == faulty.summary.link["resends"], (
        f"{len(marks)} damage marks counting {resent} resends, the ride made {faulty.summary.link['resends']}")


@pytest.mark.sim
def test_ten_percent_damage_toward_the_firmware_resynchronises(hil):
    clean = hil("stand", duration_s=0.3)
    faulty = hil("stand", duration_s=0.3, link_faults=LinkFaults(flipped=0.1, direction="to_firmware", seed=5))
    link = faulty.summary.link
    print(f"\n10 % toward the firmware: {link['injected']['to_firmware']}, {link['resends']} resends for "
          f"{faulty.summary.steps} steps")
    assert link["resends"] > faulty.summary.steps, f"10 % damage should cost many resends: {link}"
    assert _steps(faulty.runner.log) == _steps(clean.runner.log), "the firmware acted on a damaged sample"
    _assert_each_sample_stepped_once(faulty.summary.record)


@pytest.mark.sim
def test_ten_percent_damage_both_ways_is_reported_not_hidden(hil, tmp_path):
    with pytest.raises(RideError, match=r"no BALANCE_(ACTUATOR|STATE) for step \d+ .* resends of the sample"):
        hil("stand", duration_s=1.0, link_faults=LinkFaults(flipped=0.1, seed=6), reply_timeout_s=1.5)


@pytest.mark.sim
def test_a_stall_past_the_hil_timeout_trips_the_failsafe_and_is_reported(hil):
    faulty = hil("stand", duration_s=1.0, link_faults=LinkFaults(stall_at_write=40, stall_s=1.2))
    failsafes = faulty.summary.link["failsafes"]
    texts = [m.text for m in faulty.runner.telemetry if m.get_type() == "STATUSTEXT"]
    # the 40th write is sample 39, or earlier by the resends a loaded machine may have sent before it
    earliest = 39 - faulty.summary.link["resends"]
    assert failsafes and earliest <= failsafes[0]["step"] <= 39, (
        f"the stall at the 40th write was not reported at its step: {failsafes}, {earliest} earliest")
    stalled = failsafes[0]["step"]
    assert any("HIL timeout" in t for t in texts), f"the firmware did not say why: {texts}"
    log = faulty.runner.log
    assert log.pwm_left[stalled] == 0 and log.pwm_right[stalled] == 0, "the motors ran in the failsafe step"


@pytest.mark.sim
def test_the_boot_handshake_survives_a_damaged_link(firmware):
    """HEARTBEAT, HIL mode, a parameter set and the whole list through 1 % flipped bytes both
    ways: lost requests and answers are asked for again."""
    with open_target("sim", firmware=firmware) as link:
        faulty = FaultyLink(link, LinkFaults(flipped=0.01, seed=8))
        mav = Mav(faulty)
        sent: list[int] = []
        mav.taps.append(lambda direction, frame: sent.append(message_id(frame)) if direction == "tx" else None)
        params = boot_hil(mav, {"PID_P": 1000.0}, [])
    damaged = sum(count.get("flipped", 0) for count in faulty.summary().values())
    asked_again = sent.count(mav.dialect.MAVLINK_MSG_ID_PARAM_REQUEST_READ)
    print(f"\nboot through 1 % flips: {damaged} bytes flipped, {mav.bad_frames} bad frames, "
          f"{asked_again} parameters asked for again, {len(sent)} frames sent")
    assert damaged > 0 and asked_again > 0, "no parameter was lost: the test does not show the recovery"
    assert len(params) == PARAM_COUNT and params["PID_P"] == 1000.0, f"boot on a damaged link gave {params}"
