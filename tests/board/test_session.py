"""Opening a board: the firmware's harness behind a pty opened as a device path, resetting on
each open like a Nano. The bench waits for the boot HEARTBEAT, checks the image, times the round
trip, and refuses a board that runs another build than the one under test."""
from __future__ import annotations

import json

import pytest

from bench.cli import main
from bench.sim import SimHarness, build_firmware

AT_REST = (0, 0, 256, 0, 0, 0)


@pytest.fixture
def board(sim_firmware):
    """The firmware under test on a virtual board that resets when its port is opened."""
    harness = SimHarness(sim_firmware, imu=AT_REST, reset_on_open=True).start()
    yield str(harness.pty_path)
    harness.stop()


@pytest.fixture(scope="module")
def other_build():
    """Another build of the firmware (its 115200-baud one): a different image than the one under test."""
    return build_firmware(115_200)


def test_boot_reports_what_the_board_runs_and_its_round_trip(board, capsys):
    assert main(["boot", "--target", board, "--json"]) == 0
    out, err = capsys.readouterr()
    found = json.loads(out)["board"]
    assert found["matches"] is True, f"the board runs the build under test, the bench says: {found}"
    assert found["reset_on_open"] is True, f"the open reset the board, its first HEARTBEAT says otherwise: {found}"
    assert len(found["rtt_ms"]) == 5 and not found["link_limited"], f"round trips on a pty: {found}"
    assert max(found["rtt_ms"]) < 100, f"a parameter read took {max(found['rtt_ms'])} ms on a pty: {found}"
    assert "the image under test" in err and "round trip" in err, f"boot said on stderr: {err!r}"


def test_a_board_with_another_image_is_refused_with_the_fix(board, other_build, capsys, tmp_path):
    record = tmp_path / "ride.tlog"
    code = main(["ride", "--target", board, "--firmware", str(other_build), "--duration", "0.5",
                 "--record", str(record)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, f"a ride on a board that runs another image exited {code}"
    assert "not the firmware under test" in err[-1], f"the refusal: {err}"
    assert f"bench flash --target {board} --firmware {other_build}" in err[-1], f"no fix in: {err[-1]}"
    assert not record.exists(), "a refused ride left a recording"


def test_no_identity_check_rides_what_is_on_the_board(board, other_build, capsys, tmp_path):
    record = tmp_path / "ride.tlog"
    code = main(["ride", "--target", board, "--firmware", str(other_build), "--no-identity-check",
                 "--duration", "0.5", "--record", str(record), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, f"--no-identity-check still refused: {err}"
    assert "NOT the image under test" in err, f"the bench did not say the image differs: {err!r}"
    summary = json.loads(out)
    assert summary["steps"] == 50, f"a 0.5 s ride made {summary['steps']} steps"
    assert summary["link"]["bad_frames"] == 0, (
        f"what the board checks read and gave back reached the ride damaged: {summary['link']}")
