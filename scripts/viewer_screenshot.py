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

Only the `bench` command line is used, never its modules.
"""
from __future__ import annotations

import argparse
import base64
import os
import queue
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench.view.fields import SERIES

ROOT = Path(__file__).resolve().parent.parent
BENCH = ROOT / ".venv" / "bin" / "bench"
DEFAULT_OUT = ROOT / "docs" / "viewer.png"
DEFAULT_CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 1600, "height": 900}
RIDE_DURATION_S = 6.0
RIDE_TIMEOUT_S = 300
URL_TIMEOUT_S = 60
POLL_S = 0.5
STOP_TIMEOUT_S = 10

# Software WebGL that works without a GPU and draws the same picture on every machine.
CHROMIUM_ARGS = ("--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist")
# The viewer's panels other than the viewport (WebHandle.override_panel_state).
PANELS_PUT_AWAY = (("blueprint", "hidden"), ("selection", "hidden"), ("time", "collapsed"))

# What a rendered ride looks like, counted over the whole screenshot: pixels within a few
# levels of two of the plots' series colours (filter estimate and bias in orange, accelerometer
# and gyro in blue; a legend alone has a few dozen), and pixels of the robot's blue-grey
# platform, shaded (the viewer's own greys are neutral).
SERIES_MARKERS = {"orange series (filter estimate, bias)": SERIES["pitch_deg/estimate"][1],
                  "blue series (accelerometer angle, gyro rate)": SERIES["pitch_deg/accel"][1]}
SERIES_TOLERANCE = 12
MIN_SERIES_PIXELS = 150
MIN_ROBOT_PIXELS = 500

COUNT_PIXELS_JS = """
async ([png, colours, tolerance]) => {
    const image = new Image();
    image.src = "data:image/png;base64," + png;
    await image.decode();
    const canvas = new OffscreenCanvas(image.width, image.height);
    const context = canvas.getContext("2d");
    context.drawImage(image, 0, 0);
    const data = context.getImageData(0, 0, image.width, image.height).data;
    const series = colours.map(() => 0);
    let robot = 0;
    for (let i = 0; i < data.length; i += 4) {
        const r = data[i], g = data[i + 1], b = data[i + 2];
        colours.forEach(([cr, cg, cb], k) => {
            if (Math.abs(r - cr) <= tolerance && Math.abs(g - cg) <= tolerance && Math.abs(b - cb) <= tolerance)
                series[k] += 1;
        });
        if (r >= 60 && Math.abs(r - g) <= 3 && b - r >= 5 && b - r <= 14) robot += 1;
    }
    return {series, robot};
}
"""


# The viewer's page sets window._handle once its app runs; before that its centre text says it
# is loading, and after a failure what went wrong.
VIEWER_STARTED_JS = """
() => {
    const text = document.querySelector("#center_text.visible");
    return window._handle !== undefined || (text !== null && !text.innerText.includes("Loading"));
}
"""


class ScreenshotError(Exception):
    """Something the user has to fix, said in one line."""


def check_tools(chromium: str) -> None:
    """ScreenshotError naming what to install when bench, Chromium or Playwright is missing."""
    if not BENCH.exists():
        raise ScreenshotError(f"no bench at {BENCH}: run scripts/setup")
    if not Path(chromium).exists():
        raise ScreenshotError(f"no Chromium at {chromium}: apt-get install chromium")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        raise ScreenshotError("Playwright is not installed: pip install playwright "
                              "(in this checkout: .venv/bin/pip install -e '.[docs]')") from None


def free_ports(count: int) -> list[int]:
    """count different TCP ports nobody listens on right now (rerun's servers listen on every interface)."""
    probes = [socket.socket() for _ in range(count)]
    try:
        for probe in probes:
            probe.bind(("0.0.0.0", 0))
        return [probe.getsockname()[1] for probe in probes]
    finally:
        for probe in probes:
            probe.close()


def last_line(text: str) -> str:
    """The last line of a command's output that is not blank, for a one-line error."""
    lines = [line for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "no output"


def start(command: list[str], **popen) -> subprocess.Popen:
    """command in a process group of its own, so that stop() reaches what it starts (simavr)."""
    return subprocess.Popen(command, stdin=subprocess.DEVNULL, text=True, start_new_session=True, **popen)


def stop(process: subprocess.Popen) -> None:
    """SIGTERM to the process's group (bench stops on it as on Ctrl-C), SIGKILL if that does not do."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(STOP_TIMEOUT_S)
            return
        except subprocess.TimeoutExpired:
            pass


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


class ReplayServer:
    """`bench replay TLOG --serve --speed 0` on free ports, stopped on leaving the `with`."""

    def __init__(self, tlog: Path):
        web_port, grpc_port = free_ports(2)
        command = [str(BENCH), "replay", str(tlog), "--serve", "--speed", "0",
                   "--web-port", str(web_port), "--grpc-port", str(grpc_port)]
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.stderr: list[str] = []
        self.process = start(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        threading.Thread(target=self._read_stderr, daemon=True).start()

    def _read_stderr(self) -> None:
        for line in self.process.stderr:      # drained to the end: a full pipe would block bench
            self.stderr.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def url(self, timeout_s: float) -> str:
        """The viewer's URL once bench says it serves the whole recording."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                raise ScreenshotError(f"bench replay stopped before serving: {last_line(''.join(self.stderr))}")
            found = re.search(r"serving the web viewer at (\S+)", line)
            if found:
                return found.group(1)
        raise ScreenshotError(f"bench replay printed no viewer URL within {timeout_s:g} s")

    def __enter__(self) -> ReplayServer:
        return self

    def __exit__(self, *exc) -> None:
        stop(self.process)


def rendered(page, png: bytes) -> tuple[bool, str]:
    """Whether the screenshot shows the plots' series and the robot; else what is missing."""
    colours = list(SERIES_MARKERS.values())
    counts = page.evaluate(COUNT_PIXELS_JS, [base64.b64encode(png).decode(), colours, SERIES_TOLERANCE])
    missing = [name for name, count in zip(SERIES_MARKERS, counts["series"]) if count < MIN_SERIES_PIXELS]
    if counts["robot"] < MIN_ROBOT_PIXELS:
        missing.append("the robot")
    return not missing, ", ".join(missing)


def check_not_crashed(page) -> None:
    """ScreenshotError with the viewer's panic message once it has crashed."""
    if page.evaluate("() => window._handle.has_panicked()"):
        raise ScreenshotError(f"the viewer crashed: {page.evaluate('() => window._handle.panic_message()')}")


def wait_rendered(page, deadline: float, timeout_s: float, failed_png: Path) -> bytes:
    """The first screenshot that shows a rendered ride and equals the one before it, before deadline."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    previous, png, missing = None, None, "a first frame"
    while (left := deadline - time.monotonic()) > 0:
        check_not_crashed(page)
        try:
            png = page.screenshot(timeout=left * 1000)
        except PlaywrightTimeout:
            break
        ok, missing = rendered(page, png)
        if ok and png == previous:
            return png
        previous = png if ok else None
        time.sleep(POLL_S)
    if png is not None:
        failed_png.write_bytes(png)
    raise ScreenshotError(f"the viewer never rendered within {timeout_s:g} s (missing: {missing or 'a steady frame'}; "
                          f"last frame: {failed_png})")


def screenshot(url: str, out: Path, args: argparse.Namespace) -> None:
    """Open url in headless Chromium and write the rendered viewer to out."""
    from playwright.sync_api import Error as PlaywrightError, sync_playwright

    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=args.chromium, headless=True,
                                                 args=[*CHROMIUM_ARGS, *args.chromium_arg])
            try:
                page = browser.new_page(viewport=VIEWPORT, color_scheme="dark")
                page.goto(f"{url}&persist=0&hide_welcome_screen")   # no fetch of the online examples
                png = wait_rendered_with_panels(page, args)
            finally:
                browser.close()
    except PlaywrightError as exc:
        raise ScreenshotError(f"Chromium: {exc.message.splitlines()[0]}") from None
    out.write_bytes(png)


def start_viewer(page, timeout_s: float, failed_png: Path) -> None:
    """Wait until the viewer's app has started; ScreenshotError with its page's message if it cannot."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.wait_for_function(VIEWER_STARTED_JS, timeout=timeout_s * 1000)
    except PlaywrightTimeout:
        page.screenshot(path=failed_png)
        raise ScreenshotError(f"the viewer never started within {timeout_s:g} s (last frame: {failed_png})") from None
    if not page.evaluate("() => window._handle !== undefined"):
        message = " ".join(page.inner_text("#center_text").split()).split(" Reload the page")[0]
        raise ScreenshotError(f"the viewer did not start: {message}")


def wait_rendered_with_panels(page, args: argparse.Namespace) -> bytes:
    """Start the viewer, put its own panels away (unless --full-ui), then wait for a rendered frame."""
    deadline = time.monotonic() + args.timeout
    failed_png = args.out.with_suffix(".failed.png")
    start_viewer(page, args.timeout, failed_png)
    if not args.full_ui:
        for panel, state in PANELS_PUT_AWAY:
            page.evaluate("([panel, state]) => window._handle.override_panel_state(panel, state)", [panel, state])
    return wait_rendered(page, deadline, args.timeout, failed_png)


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
        with ReplayServer(tlog) as server:
            screenshot(server.url(URL_TIMEOUT_S), args.out, args)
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
    except ScreenshotError as exc:
        print(f"viewer_screenshot: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("viewer_screenshot: interrupted", file=sys.stderr)
        return 130
    print(f"{args.out}: {args.out.stat().st_size // 1024} KiB in {time.monotonic() - started:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
