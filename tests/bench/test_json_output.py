"""`--json` prints exactly one JSON document on stdout, also on a first run that generates the dialect."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

BENCH = [sys.executable, "-m", "bench.cli"]


@pytest.mark.sim
def test_ride_json_is_one_document_when_the_dialect_is_generated_first(tmp_path, firmware):
    empty_build = tmp_path / "build"
    env = dict(os.environ, BALANCEBOT_BUILD=str(empty_build))
    done = subprocess.run([*BENCH, "ride", "--duration", "0.2", "--json", "--firmware", str(firmware),
                           "--record", str(tmp_path / "ride.tlog")], capture_output=True, text=True, env=env,
                          timeout=120)
    assert done.returncode == 0, f"bench ride --json failed: {done.stderr}"
    assert (empty_build / "protocol" / "python" / "balancebot.py").is_file(), (
        "the ride did not generate the dialect into the empty BALANCEBOT_BUILD: the test tested nothing")
    try:
        summary = json.loads(done.stdout)
    except json.JSONDecodeError as exc:
        raise AssertionError(f"stdout is not one JSON document ({exc}): {done.stdout[:300]!r}") from exc
    assert summary["steps"] == 20, f"a 0.2 s ride at 10 ms should be 20 steps, the JSON says {summary['steps']}"


def test_boot_json_error_goes_to_stderr_only(tmp_path):
    env = dict(os.environ, BALANCEBOT_BUILD=str(tmp_path / "build"))
    done = subprocess.run([*BENCH, "boot", "--json", "--target", str(tmp_path / "no-such-port")],
                          capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 2, f"a missing port should exit 2, got {done.returncode}: {done.stderr}"
    assert done.stdout == "", f"an error printed on stdout: {done.stdout!r}"
    assert done.stderr.startswith("bench: "), f"the error is not the bench's one line: {done.stderr!r}"
