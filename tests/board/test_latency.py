"""USB-serial latency on the virtual Nano: an FTDI-like bridge that holds the firmware's bytes
until 62 are buffered or its 16 ms latency timer runs out slows each lockstep step to about
the timer, the bench says the link limits the speed, and lowering the (emulated) sysfs
latency timer, as the bench does where it may, removes it."""
from __future__ import annotations

import json

import pytest

from bench.cli import main
from bench.sim import SimHarness

AT_REST = (0, 0, 256, 0, 0, 0)
HOLD_BYTES, HOLD_MS = 62, 16.0     # the FT232R's defaults
PERIOD_MS = 10.0                    # LOOP_MS: the simulated time of one step


@pytest.fixture
def ftdi_nano(sim_firmware, tmp_path):
    sysfs = tmp_path / "sys"
    harness = SimHarness(sim_firmware, imu=AT_REST, reset_on_open=True, output_hold=(HOLD_BYTES, HOLD_MS),
                         usb_sysfs=sysfs).start()
    yield str(harness.pty_path), sysfs
    harness.stop()


def _ride(device: str, capsys, tmp_path) -> tuple[dict, str]:
    code = main(["ride", "--target", device, "--duration", "1", "--record", str(tmp_path / "ride.tlog"), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, f"the ride through the held link failed: {err}"
    return json.loads(out), err


def test_the_latency_timer_slows_the_loop_and_lowering_it_removes_that(ftdi_nano, capsys, tmp_path, monkeypatch):
    device, sysfs = ftdi_nano
    monkeypatch.setenv("BENCH_USB_SYSFS", str(tmp_path / "elsewhere"))   # the bench cannot find the timer
    held, err = _ride(device, capsys, tmp_path)
    predicted = PERIOD_MS / HOLD_MS      # each step waits for the timer: 0.62x real time at most
    assert 0.5 * predicted < held["realtime_factor"] <= 1.05 * predicted, (
        f"with a {HOLD_MS:g} ms hold the ride ran at {held['realtime_factor']:.2f}x real time, "
        f"predicted just under {predicted:.2f}x")
    assert "the link, not the firmware, limits the speed" in err, f"the bench did not say so: {err!r}"

    monkeypatch.setenv("BENCH_USB_SYSFS", str(sysfs))                    # now it finds the emulated attribute
    fast, err = _ride(device, capsys, tmp_path)
    timer = next(sysfs.glob("bus/usb-serial/devices/*/latency_timer"))
    assert timer.read_text().strip() == "1", f"the bench left the latency timer at {timer.read_text()!r}"
    assert "latency timer 16 -> 1 ms" in err and "limits the speed" not in err, f"the bench said: {err!r}"
    print(f"hold {HOLD_BYTES} bytes / {HOLD_MS:g} ms: round trip {min(held['link']['board']['rtt_ms']):.1f} ms, "
          f"ride {held['realtime_factor']:.2f}x real time; latency timer 1 ms: round trip "
          f"{min(fast['link']['board']['rtt_ms']):.1f} ms, ride {fast['realtime_factor']:.2f}x")
    assert fast["realtime_factor"] > 3 * held["realtime_factor"], (
        f"a 1 ms latency timer gave {fast['realtime_factor']:.2f}x real time, the 16 ms one "
        f"{held['realtime_factor']:.2f}x")
