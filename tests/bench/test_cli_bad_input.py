"""Bad input to `bench`: one `bench: ...` line on stderr naming the option or the file and key,
exit status 2, no traceback, and nothing built or started (no firmware build, no simavr)."""
from __future__ import annotations

from pathlib import Path

import pytest

import bench.sim.harness
from bench.cli import main

REPO = Path(__file__).resolve().parents[2]
FAULT = '[[sensor_fault]]\nsensor = "gyro"\nkind = "offset"\nt0_s = 1.0\nt1_s = 2.0\n'
PUSH = "[[push]]\nat_s = 1.0\nforce_n = 5.0\n"


@pytest.fixture(autouse=True)
def nothing_starts(monkeypatch):
    """Bad input is refused before the firmware is built or simavr started."""
    def refuse(*args, **kwargs):
        raise AssertionError("bad input reached the firmware build or simavr")

    monkeypatch.setattr(bench.sim.harness, "build_firmware", refuse)
    monkeypatch.setattr(bench.sim.harness, "SimHarness", refuse)


def _refused(capsys, argv: list[str], names: str) -> str:
    """Run `bench argv` in-process; assert exit 2 and one `bench:` line that contains names."""
    try:
        code = main(argv)
    except SystemExit as exc:      # argparse's usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert code == 2, f"bench {' '.join(argv)} exited {code}: {err!r}"
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bench: "), f"not one error line: {err!r}"
    assert names in lines[0], f"bench {' '.join(argv)}: {lines[0]!r} does not name {names!r}"
    return lines[0]


def _ride(tmp_path: Path, *options: str) -> list[str]:
    return ["ride", *options, "--duration", "0.05", "--record", str(tmp_path / "r.tlog")]


@pytest.mark.parametrize("text,names", [
    (FAULT.replace('"gyro"', '"magnet"'), "sensor 'magnet'"),
    (FAULT.replace('"offset"', '"melted"'), "kind 'melted'"),
    (FAULT.replace("t1_s = 2.0", "t1_s = 1.0"), "t1_s"),
    (FAULT + "offset_counts = [1.7, 0]\n", "offset_counts"),
    (FAULT + "offset_counts = [1.7, 0, 0]\n", "offset_counts"),
    (FAULT + 'offset_counts = ["a", 1, 2]\n', "offset_counts"),
    ("[imu]\nnoise_scale = -1\n", "[imu]: noise_scale"),
    (PUSH + "duration_s = 0\n", "[[push]] #1: duration_s"),
    ("duration_s = 1e305\n", "duration_s"),
    ("initial = 5\n", "initial"),
    ("params = 5\n", "params"),
    ("ground = 5\n", "ground"),
    ("push = 5\n", "push"),
    ("sensor_fault = [5]\n", "sensor_fault"),
    ("link_faults = 5\n", "link_faults"),
])
def test_scenario_values_the_plant_would_refuse(capsys, tmp_path, text, names):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = _refused(capsys, _ride(tmp_path, "--scenario", str(path)), names)
    assert str(path) in line, f"the error does not name the file: {line!r}"


@pytest.mark.parametrize("option", ["--scenario", "--robot"])
def test_a_file_that_is_not_utf8(capsys, tmp_path, option):
    path = tmp_path / "latin1.toml"
    path.write_bytes('description = "pouss\xe9e"\n'.encode("latin-1"))
    line = _refused(capsys, _ride(tmp_path, option, str(path)), "not a UTF-8 TOML file")
    assert str(path) in line, line


@pytest.mark.parametrize("seed", ["-1", "1.5", "x"])
def test_a_bad_seed(capsys, tmp_path, seed):
    _refused(capsys, _ride(tmp_path, "--seed", seed), "--seed")


@pytest.mark.parametrize("spin", ["-1", "nan", "inf", "100001"])
def test_a_bad_spin_time(capsys, tmp_path, spin):
    _refused(capsys, _ride(tmp_path, "--spin-us", spin), "--spin-us")


@pytest.mark.parametrize("where", ["directory", "under_a_file"])
def test_a_record_path_that_cannot_be_a_file(capsys, tmp_path, where):
    (tmp_path / "file").write_text("")
    record = tmp_path if where == "directory" else tmp_path / "file" / "x.tlog"
    _refused(capsys, ["ride", "--duration", "0.05", "--record", str(record)], f"--record {record}")
    assert not (tmp_path / "file").is_dir()


@pytest.mark.parametrize("value", ["1e39", "-1e39"])
def test_a_parameter_outside_float32(capsys, tmp_path, value):
    _refused(capsys, _ride(tmp_path, "--set", f"PID_P={value}"), "--set")
    path = tmp_path / "params.toml"
    path.write_text(f"[params]\nPID_P = {value}\n")
    _refused(capsys, _ride(tmp_path, "--scenario", str(path)), "[params]: PID_P")


@pytest.mark.parametrize("command", ["ride", "view", "perf"])
@pytest.mark.parametrize("duration", ["1e305", "inf", "nan", "-1", "0", "0.004", "soon"])
def test_a_bad_duration(capsys, tmp_path, command, duration):
    _refused(capsys, [command, "--duration", duration, "--record", str(tmp_path / "r.tlog")]
             if command != "perf" else [command, "--duration", duration], "--duration")


@pytest.mark.parametrize("argv,names", [
    (["--serve", "--grpc-port", "70000"], "--grpc-port"),
    (["--serve", "--web-port", "70000"], "--web-port"),
    (["--serve", "--web-port", "0"], "--web-port"),
    (["--rrd", "out.rrd", "--speed", "1e-300"], "--speed"),
    (["--rrd", "out.rrd", "--speed", "inf"], "--speed"),
])
def test_bad_viewer_ports_and_speeds(capsys, tmp_path, argv, names):
    _refused(capsys, ["replay", str(tmp_path / "x.tlog"), *argv], names)


@pytest.mark.parametrize("command", ["ride", "boot", "perf"])
@pytest.mark.parametrize("baud", ["0", "-5", "230400", "9e6", "fast"])
def test_a_baud_the_firmware_cannot_run_at(capsys, command, baud):
    _refused(capsys, [command, "--baud", baud], "--baud")
    assert not (REPO / "build" / "firmware" / f"baud{baud}").exists(), "a firmware folder for a bad baud"


@pytest.mark.parametrize("argv,names", [
    (["--json"], "--json"),
    (["--tolerance", "0.1"], "--tolerance"),
    (["--set", "PID_P=1"], "--set"),
    (["--rrd", "out.rrd", "--json", "--tolerance", "0.1"], "--json, --tolerance"),
    (["--baud", "115200"], "--baud"),
])
def test_into_options_without_into(capsys, tmp_path, argv, names):
    _refused(capsys, ["replay", str(tmp_path / "x.tlog"), *argv], names)


@pytest.mark.parametrize("command", ["boot", "view"])
def test_no_identity_check_where_there_is_none(capsys, command):
    """boot only reports what a board runs and view watches it: neither refuses an image."""
    _refused(capsys, [command, "--target", "/dev/ttyUSB9", "--no-identity-check"], "--no-identity-check")
