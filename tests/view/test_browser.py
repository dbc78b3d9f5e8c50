"""The rerun web viewer in a real browser: `bench replay --serve` and `bench ride --serve` opened in
headless Chromium (Debian's, driven by Playwright; WebGL on SwiftShader), until the ride is drawn:
the plots' series and the robot, not the viewer's welcome or loading page."""
from __future__ import annotations

import subprocess
import sys

import pytest

from bench.testing.browser import BrowserError, Served, free_ports, missing_reason, view

REASON = missing_reason()
pytestmark = [pytest.mark.browser, pytest.mark.skipif(REASON is not None, reason=REASON or "")]

BENCH = [sys.executable, "-m", "bench.cli"]
RENDER_TIMEOUT_S = 180.0
URL_TIMEOUT_S = 120.0
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def ride_tlog(tmp_path, sim_firmware):
    """A 6 s ride of the firmware in simavr, recorded."""
    tlog = tmp_path / "ride.tlog"
    proc = subprocess.run([*BENCH, "ride", "--firmware", str(sim_firmware), "--duration", "6", "--record", str(tlog)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"the ride to replay failed: {proc.stderr[-2000:]}"
    return tlog


def ports() -> list[str]:
    web, grpc = free_ports(2)
    return ["--web-port", str(web), "--grpc-port", str(grpc)]


def test_a_replay_served_is_drawn_in_chromium(ride_tlog, tmp_path):
    with Served([*BENCH, "replay", str(ride_tlog), "--serve", "--speed", "0", *ports()]) as served:
        url = served.url(URL_TIMEOUT_S)
        png = view(url, RENDER_TIMEOUT_S, tmp_path / "replay.failed.png")
    assert png.startswith(PNG) and len(png) > 10_000, "the screenshot is not a PNG of a drawn viewer"
    warnings = [line for line in served.stderr if "listen on every network interface" in line]
    assert len(warnings) == 1 and "ssh -L" in warnings[0], f"no warning about the open ports: {served.stderr}"


def test_a_live_ride_served_is_drawn_while_it_runs(sim_firmware, tmp_path):
    command = [*BENCH, "ride", "--firmware", str(sim_firmware), "--duration", "120", "--serve",
               "--record", str(tmp_path / "live.tlog"), *ports()]
    with Served(command) as served:
        url = served.url(URL_TIMEOUT_S, said=r"web viewer at (\S+)")
        png = view(url, RENDER_TIMEOUT_S, tmp_path / "live.failed.png", steady=False)   # the plots still move
        still_riding = served.process.poll() is None and not any("serving the web viewer" in line
                                                                 for line in served.stderr)
    assert png.startswith(PNG), "the screenshot is not a PNG"
    assert still_riding, f"the ride ended before the viewer drew it: {served.stderr[-5:]}"


def test_an_empty_viewer_is_not_taken_for_a_drawn_ride(tmp_path):
    """The check itself: the viewer with no recording shows neither the series nor the robot."""
    web, grpc = free_ports(2)
    empty = f"http://localhost:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
    serve = [sys.executable, "-c", "import rerun as rr, time, sys; rr.serve_web_viewer(web_port=int(sys.argv[1]), "
             "open_browser=False); print('web viewer at x', file=sys.stderr, flush=True); time.sleep(600)", str(web)]
    with Served(serve) as served:
        served.url(URL_TIMEOUT_S)
        with pytest.raises(BrowserError, match="never rendered|did not start"):
            view(empty, 30.0, tmp_path / "empty.failed.png", steady=False)
