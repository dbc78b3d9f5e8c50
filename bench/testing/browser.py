"""The rerun web viewer in a real browser: headless Chromium (Debian's, driven by Playwright) opens
what `bench ... --serve` prints and waits until the viewer has drawn a ride. Used by the browser
tests and by scripts/viewer_screenshot.py.

With the default flags Chromium renders WebGL with ANGLE on SwiftShader, so no GPU is needed
and the picture is the same on every machine. A drawn ride is told from the viewer's welcome or
loading page by its pixels: the plots' series colours and the robot's blue-grey platform.
"""
from __future__ import annotations

import base64
import os
import queue
import re
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

from bench.errors import BenchError
from bench.view.fields import SERIES

DEFAULT_CHROMIUM = "/usr/bin/chromium"
VIEWPORT = {"width": 1600, "height": 900}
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


class BrowserError(BenchError):
    """The browser, the viewer or the bench serving it failed: the message says what to fix."""


def missing_reason(chromium: str = DEFAULT_CHROMIUM) -> str | None:
    """None when Chromium and Playwright are here, else one line saying what to install."""
    if not Path(chromium).exists():
        return f"no Chromium at {chromium}: apt-get install chromium (scripts/setup installs it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "Playwright is not installed: pip install -e '.[test]' (pins playwright)"
    return None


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


class Served:
    """A `bench ... --serve` command, its stderr read as it comes; stopped on leaving the `with`."""

    def __init__(self, command: list[str]):
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.stderr: list[str] = []
        self.process = start(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        threading.Thread(target=self._read_stderr, daemon=True).start()

    def _read_stderr(self) -> None:
        for line in self.process.stderr:      # drained to the end: a full pipe would block bench
            self.stderr.append(line)
            self.lines.put(line)
        self.lines.put(None)

    def url(self, timeout_s: float, said: str = r"(?:serving the web viewer|web viewer) at (\S+)") -> str:
        """The viewer's URL from the first stderr line matching `said` (its group 1)."""
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                break
            if line is None:
                raise BrowserError(f"bench stopped before serving: {last_line(''.join(self.stderr))}")
            found = re.search(said, line)
            if found:
                return found.group(1)
        raise BrowserError(f"bench printed no viewer URL within {timeout_s:g} s")

    def __enter__(self) -> Served:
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
    """BrowserError with the viewer's panic message once it has crashed."""
    if page.evaluate("() => window._handle.has_panicked()"):
        raise BrowserError(f"the viewer crashed: {page.evaluate('() => window._handle.panic_message()')}")


def wait_rendered(page, deadline: float, timeout_s: float, failed_png: Path, steady: bool = True) -> bytes:
    """The first screenshot that shows a rendered ride (and, if steady, equals the one before it)."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    previous, png, missing = None, None, "a first frame"
    while (left := deadline - time.monotonic()) > 0:
        check_not_crashed(page)
        try:
            png = page.screenshot(timeout=left * 1000)
        except PlaywrightTimeout:
            break
        ok, missing = rendered(page, png)
        if ok and (not steady or png == previous):
            return png
        previous = png if ok else None
        time.sleep(POLL_S)
    if png is not None:
        failed_png.write_bytes(png)
    raise BrowserError(f"the viewer never rendered within {timeout_s:g} s (missing: {missing or 'a steady frame'}; "
                       f"last frame: {failed_png})")


def start_viewer(page, timeout_s: float, failed_png: Path) -> None:
    """Wait until the viewer's app has started; BrowserError with its page's message if it cannot."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    try:
        page.wait_for_function(VIEWER_STARTED_JS, timeout=timeout_s * 1000)
    except PlaywrightTimeout:
        page.screenshot(path=failed_png)
        raise BrowserError(f"the viewer never started within {timeout_s:g} s (last frame: {failed_png})") from None
    if not page.evaluate("() => window._handle !== undefined"):
        message = " ".join(page.inner_text("#center_text").split()).split(" Reload the page")[0]
        raise BrowserError(f"the viewer did not start: {message}")


def view(url: str, timeout_s: float, failed_png: Path, *, chromium: str = DEFAULT_CHROMIUM,
         chromium_args: tuple[str, ...] = (), full_ui: bool = False, steady: bool = True) -> bytes:
    """Open url in headless Chromium and return the screenshot of the rendered ride (PNG bytes)."""
    from playwright.sync_api import Error as PlaywrightError, sync_playwright

    deadline = time.monotonic() + timeout_s
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=chromium, headless=True,
                                                 args=[*CHROMIUM_ARGS, *chromium_args])
            try:
                page = browser.new_page(viewport=VIEWPORT, color_scheme="dark")
                page.goto(f"{url}&persist=0&hide_welcome_screen")   # no fetch of the online examples
                start_viewer(page, timeout_s, failed_png)
                if not full_ui:
                    for panel, state in PANELS_PUT_AWAY:
                        page.evaluate("([panel, state]) => window._handle.override_panel_state(panel, state)",
                                      [panel, state])
                return wait_rendered(page, deadline, timeout_s, failed_png, steady)
            finally:
                browser.close()
    except PlaywrightError as exc:
        raise BrowserError(f"Chromium: {exc.message.splitlines()[0]}") from None
