"""A screenshot of the rerun web viewer showing a ride, for the README (docs/viewer.png).

    ./dev screenshot [--tlog FILE.tlog | --duration S] [--out PNG] [--timeout S] [--full-ui]

Without --tlog a short ride is recorded first (`bench ride --duration 6`). The tlog is
replayed into the web viewer as fast as it goes (`bench replay --serve --speed 0`: bench
prints the URL only once the whole recording is in the gRPC server, which keeps it for a
viewer that connects later), on free ports. Headless Chromium (Debian's, driven by
Playwright) opens the URL at 1600x900 and the screenshot is taken once the viewer has
drawn the plots' series and the robot and two frames in a row are the same; within
--timeout seconds, else it fails. With the default flags Chromium renders WebGL with
ANGLE on SwiftShader (no GPU needed); the viewer's own panels (blueprint tree,
selection, streams) are put away so that the bench's layout fills the picture, unless
--full-ui. Every process started here is stopped on the way out, also after an error.

The rides and the viewer run through the `bench` command line; the browser part is
bench.testing.browser, which the browser tests use too.
"""
from __future__ import annotations

import argparse
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.testing.browser import (
    DEFAULT_CHROMIUM,
    BrowserError,
    Served,
    free_ports,
    last_line,
    missing_reason,
    start,
    stop,
    view,
)

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / ".venv" / "bin" / "bench"
DEFAULT_OUT = ROOT / "docs" / "viewer.png"
RIDE_DURATION_S = 6.0
RIDE_TIMEOUT_S = 300
URL_TIMEOUT_S = 60


class ScreenshotError(Exception):
    """Something the user has to fix, said in one line."""


def check_tools(chromium: str) -> None:
    """ScreenshotError naming what to install when bench, Chromium or Playwright is missing."""
    if not BENCH.exists():
        raise ScreenshotError(f"no bench at {BENCH}: run scripts/setup")
    reason = missing_reason(chromium)
    if reason is not None:
        raise ScreenshotError(reason)


def record_ride(tlog: Path, duration_s: float) -> None:
    """A short ride of the simulated firmware, recorded to tlog."""
    process = start([str(BENCH), "ride", "--duration", f"{duration_s:g}", "--record", str(tlog)],
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        _, stderr = process.communicate(timeout=RIDE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        stop(process)
        raise ScreenshotError(f"bench ride took more than {RIDE_TIMEOUT_S} s") from None
    except BaseException:
        stop(process)
        raise
    if process.returncode != 0:
        raise ScreenshotError(f"bench ride failed: {last_line(stderr)}")


def replay_command(tlog: Path) -> list[str]:
    """`bench replay TLOG --serve --speed 0` on free ports: bench prints the URL once the whole
    recording is in the gRPC server, which keeps it for a viewer that connects later."""
    web_port, grpc_port = free_ports(2)
    return [str(BENCH), "replay", str(tlog), "--serve", "--speed", "0", "--web-port", str(web_port),
            "--grpc-port", str(grpc_port)]


def optimise(png: Path) -> None:
    """Lossless recompression with optipng when it is installed (some 15 % smaller)."""
    if shutil.which("optipng"):
        subprocess.run(["optipng", "-quiet", "-o2", "-strip", "all", str(png)], check=False)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tlog", type=Path, help="recording to show (default: record a short ride)")
    parser.add_argument("--duration", type=float, default=RIDE_DURATION_S,
                        help=f"simulated seconds of the ride without --tlog (default: {RIDE_DURATION_S:g})")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG to write (default: docs/viewer.png)")
    parser.add_argument("--timeout", type=float, default=120.0,
                        help="seconds the viewer may take to render (default: 120)")
    parser.add_argument("--full-ui", action="store_true",
                        help="keep the viewer's blueprint, selection and time panels open")
    parser.add_argument("--chromium", default=DEFAULT_CHROMIUM, help=f"browser binary (default: {DEFAULT_CHROMIUM})")
    parser.add_argument("--chromium-arg", action="append", default=[], metavar="FLAG",
                        help="extra Chromium flag (repeatable)")
    return parser.parse_args(argv)


def run(args: argparse.Namespace) -> None:
    check_tools(args.chromium)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="viewer-screenshot-") as scratch:
        tlog = args.tlog
        if tlog is None:
            tlog = Path(scratch) / "ride.tlog"
            record_ride(tlog, args.duration)
        elif not tlog.is_file():
            raise ScreenshotError(f"{tlog}: no such file")
        with Served(replay_command(tlog)) as server:
            png = view(server.url(URL_TIMEOUT_S), args.timeout, args.out.with_suffix(".failed.png"),
                       chromium=args.chromium, chromium_args=tuple(args.chromium_arg), full_ui=args.full_ui)
        args.out.write_bytes(png)
    optimise(args.out)


def _stop(signum: int, frame) -> None:
    """SIGTERM unwinds like Ctrl-C, so that the browser and bench are stopped on the way out."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    signal.signal(signal.SIGTERM, _stop)
    started = time.monotonic()
    try:
        run(args)
    except (ScreenshotError, BrowserError) as exc:
        print(f"viewer_screenshot: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("viewer_screenshot: interrupted", file=sys.stderr)
        return 130
    print(f"{args.out}: {args.out.stat().st_size // 1024} KiB in {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
