"""bench replay into rerun: damaged files replay up to the damage and say where; no tlog is an error."""
from __future__ import annotations

from pathlib import Path

import pytest
from rrd_rows import row_counts

from bench.cli import main
from bench.mavlink.tlog import TlogReader


def _records(tlog: Path):
    return list(TlogReader(tlog))


def test_a_truncated_tlog_replays_up_to_the_cut_and_says_where(ride_recording, tmp_path, capsys):
    tlog, steps = ride_recording
    records = _records(tlog)
    cut_record = records[len(records) // 2]
    cut = tmp_path / "cut.tlog"
    cut.write_bytes(tlog.read_bytes()[:cut_record.offset + 12])      # into the record's frame
    rrd = tmp_path / "cut.rrd"
    assert main(["replay", str(cut), "--rrd", str(rrd)]) == 0, "a truncated tlog should replay (exit 0)"
    err = capsys.readouterr().err
    assert f"damage at byte {cut_record.offset}" in err, f"the warning does not say where the file ends: {err!r}"
    truth_before = sum(1 for r in records[:len(records) // 2] if r.msg.get_type() == "PLANT_TRUTH")
    assert row_counts(rrd)["/pitch_deg/truth"] == truth_before, "not every record before the cut was replayed"


def test_a_corrupted_byte_stops_the_replay_at_its_record(ride_recording, tmp_path, capsys):
    tlog, _ = ride_recording
    records = _records(tlog)
    bad = next(r for r in records[len(records) // 3:] if r.msg.get_type() == "BALANCE_STATE")
    data = bytearray(tlog.read_bytes())
    data[bad.offset + 8 + 14] ^= 0xFF                    # a payload byte of the frame: its CRC fails
    corrupted = tmp_path / "corrupted.tlog"
    corrupted.write_bytes(bytes(data))
    rrd = tmp_path / "corrupted.rrd"
    assert main(["replay", str(corrupted), "--rrd", str(rrd)]) == 0, "a corrupted tlog should replay (exit 0)"
    err = capsys.readouterr().err
    assert f"damage at byte {bad.offset}" in err and "CRC" in err, f"the warning does not name the damage: {err!r}"
    states_before = sum(1 for r in records if r.offset < bad.offset and r.msg.get_type() == "BALANCE_STATE")
    assert row_counts(rrd)["/pitch_deg/estimate"] == states_before, "the replay did not stop at the bad record"


def test_a_file_that_is_no_tlog_is_one_error_line(tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("this is not a telemetry log\n")
    assert main(["replay", str(text), "--rrd", str(tmp_path / "out.rrd")]) == 2, "no tlog: exit status 2"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is not a tlog" in err, f"expected one error line: {err!r}"


def test_a_missing_file_is_one_error_line(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "absent.tlog"), "--rrd", str(tmp_path / "out.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err, f"expected one error line: {err!r}"


def test_into_and_a_viewer_option_together_are_refused(ride_recording, capsys):
    tlog, _ = ride_recording
    assert main(["replay", str(tlog), "--into", "sim", "--rrd", "x.rrd"]) == 2
    assert "one or the other" in capsys.readouterr().err


@pytest.mark.parametrize("speed", ["-1", "fast", "nan"])
def test_a_bad_speed_is_a_usage_error(speed, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["replay", "x.tlog", "--speed", speed])
    assert exit_info.value.code == 2, f"--speed {speed} accepted"
