"""`Viewer`: one open rerun output (the native viewer, the web viewer, or an .rrd file) with the
default layout, its logger and its tap; `RideView` puts one around a ride."""
from __future__ import annotations

import os
import shutil
import signal
import socket
import sys
import time
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from bench.errors import BenchError
from bench.view.layout import default_blueprint, log_static
from bench.view.logger import RerunLogger
from bench.view.output import DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, ViewerOutput
from bench.view.tap import RerunTap

APPLICATION_ID = "balancebot"
__all__ = ["DEFAULT_GRPC_PORT", "DEFAULT_WEB_PORT", "RideView", "Viewer", "ViewerError", "ViewerOutput"]


class ViewerError(BenchError):
    """The rerun output could not be opened (no display, a busy port, an unwritable .rrd)."""


def web_viewer_url(web_port: int, grpc_url: str) -> str:
    """The page of the web viewer, connected to the recording's gRPC server."""
    from urllib.parse import quote

    return f"http://localhost:{web_port}/?url={quote(grpc_url, safe='')}"


def serve_warning(web_port: int, grpc_port: int) -> str:
    """What --serve exposes: rerun's web and gRPC servers listen on every interface, unnarrowable."""
    return (f"bench: warning: the web viewer (port {web_port}) and its data (port {grpc_port}) listen on every "
            f"network interface (rerun has no option to narrow it): on a shared network keep the ports to this "
            f"machine with a firewall rule, or reach them from the viewer's machine through SSH, "
            f"ssh -L {web_port}:localhost:{web_port} -L {grpc_port}:localhost:{grpc_port} THIS_HOST")


def _check_port_free(port: int, option: str) -> None:
    """ViewerError naming the option when port is taken (rerun's servers listen on every interface)."""
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # a TIME_WAIT socket is no user
        try:
            probe.bind(("0.0.0.0", port))
        except OSError as exc:
            raise ViewerError(f"port {port} is not free ({exc.strerror}): choose another with {option}") from exc


def _rerun_executable() -> str | None:
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.exists() else shutil.which("rerun")


class Viewer:
    """One open rerun output with the default layout, its logger and its tap."""

    def __init__(self, output: ViewerOutput, name: str):
        self.output = output
        self.recording = rr.RecordingStream(APPLICATION_ID)
        self.url: str | None = None
        self._open(output)
        self.recording.send_recording_name(name)
        log_static(self.recording)
        self.logger = RerunLogger(self.recording)
        self.tap = RerunTap(self.logger)

    def _open(self, output: ViewerOutput) -> None:
        blueprint = default_blueprint()
        try:
            if output.mode == "rrd":
                self.recording.save(output.rrd_path, default_blueprint=blueprint)
            elif output.mode == "serve":
                self._serve(output, blueprint)
            else:
                self._spawn(blueprint)
        except (OSError, RuntimeError, ValueError) as exc:
            raise ViewerError(f"cannot open the rerun {output.mode} output: {exc}") from exc

    def _serve(self, output: ViewerOutput, blueprint: rrb.Blueprint) -> None:
        _check_port_free(output.grpc_port, "--grpc-port")     # rerun would only say so at the first flush
        grpc_url = self.recording.serve_grpc(grpc_port=output.grpc_port, default_blueprint=blueprint)
        rr.serve_web_viewer(web_port=output.web_port, open_browser=False, connect_to=grpc_url)
        self.url = web_viewer_url(output.web_port, grpc_url)
        print(serve_warning(output.web_port, output.grpc_port), file=sys.stderr, flush=True)

    def _spawn(self, blueprint: rrb.Blueprint) -> None:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ViewerError("no display for the native viewer: use --serve (web viewer) or --rrd FILE")
        executable = _rerun_executable()
        if executable is None:
            raise ViewerError("the rerun viewer is not installed: run scripts/setup")
        rr.spawn(recording=self.recording, executable_path=executable, default_blueprint=blueprint)

    def close(self) -> None:
        """Log what the tap holds, then flush (and finish the .rrd file); a vanished viewer is a warning."""
        self.tap.close()
        try:
            self.recording.flush()
            if self.output.mode == "rrd":
                self.recording.disconnect()
        except RuntimeError as exc:
            print(f"bench: warning: rerun output: {exc}", file=sys.stderr)

    def stats(self) -> str:
        """What the viewer got, in words."""
        text = f"{self.logger.frames_logged} frames logged to rerun"
        if self.tap.dropped:
            text += f", {self.tap.dropped} dropped (viewer too slow)"
        if self.tap.failure is not None:
            text += f"; logging stopped: {self.tap.failure}"
        return text

    def serve_until_interrupted(self) -> None:
        """With --serve: keep the web viewer up until Ctrl-C (or SIGTERM)."""
        if self.output.mode != "serve":
            return
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:    # from the line on, Ctrl-C is the way to stop serving, not an interruption
            print(f"bench: serving the web viewer at {self.url} until Ctrl-C", file=sys.stderr, flush=True)
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum: int, frame) -> None:
    """SIGTERM ends serving like Ctrl-C (a background job's SIGINT may be ignored)."""
    raise KeyboardInterrupt


class RideView:
    """`with RideView(output):` around run_ride, passing `view.tap` in RideSpec.taps: every frame of
    the ride (PLANT_TRUTH included) goes to rerun as it happens, through the tap's bounded queue.

    With --serve the caller then keeps the web viewer up: `view.viewer.serve_until_interrupted()`."""

    def __init__(self, output: ViewerOutput, name: str):
        self.viewer = Viewer(output, name=name)
        self.tap = self.viewer.tap
        if self.viewer.url:
            print(f"bench: web viewer at {self.viewer.url}", file=sys.stderr, flush=True)

    def __enter__(self) -> RideView:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.viewer.close()
        print(f"bench: viewer: {self.viewer.stats()}", file=sys.stderr)
