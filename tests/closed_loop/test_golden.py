"""Golden recordings: today's firmware and plant must ride each key scenario exactly as recorded.

When a change is meant to alter the behaviour, look at the report, then refresh them with
`.venv/bin/python -m bench.hil.golden update` and commit the new tlogs with the change.
"""
from __future__ import annotations

import pytest

import protocol
from bench.hil.golden import GOLDEN_DIR, compare, manifest, ride_golden


@pytest.mark.sim
@pytest.mark.parametrize("name", sorted(manifest()))
def test_ride_matches_its_golden_recording(firmware, tmp_path, name):
    fresh = tmp_path / f"{name}.tlog"
    ride_golden(name, fresh, firmware)
    divergence = compare(GOLDEN_DIR / f"{name}.tlog", fresh)
    assert divergence is None, f"{name}: {divergence} (new recording kept at {fresh})"


def test_divergence_report_names_the_step_and_the_field(tmp_path):
    """The report itself, on a golden and a copy with one BALANCE_ACTUATOR changed."""
    from bench.mavlink.tlog import TlogReader, TlogWriter

    golden = GOLDEN_DIR / "default.tlog"
    records = list(TlogReader(golden))
    target = next(i for i, r in enumerate(records) if r.msg.get_type() == "BALANCE_ACTUATOR" and r.time_us == 500_000)
    changed = tmp_path / "changed.tlog"
    with TlogWriter(changed) as log:
        for i, r in enumerate(records):
            frame = r.frame
            if i == target:
                msg = r.msg
                msg.pwm_left += 1
                mav = protocol.dialect().MAVLink(None, srcSystem=msg.get_srcSystem(),
                                                 srcComponent=msg.get_srcComponent())
                mav.seq = msg.get_seq()
                frame = msg.pack(mav)
            log.write(r.time_us, frame)
    divergence = compare(golden, changed)
    assert divergence is not None and divergence.record == target, f"report: {divergence}"
    text = str(divergence)
    assert "t = 0.50 s" in text and "BALANCE_ACTUATOR" in text and "pwm_left" in text, f"report: {text}"
