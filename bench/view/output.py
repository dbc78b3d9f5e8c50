"""Where a viewer's telemetry goes, chosen before rerun is imported (it takes most of a second)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

DEFAULT_WEB_PORT = 9090
DEFAULT_GRPC_PORT = 9876


@dataclass(frozen=True)
class ViewerOutput:
    """Where the telemetry goes: mode "view" (native viewer), "serve" (web viewer) or "rrd" (a file)."""

    mode: str
    rrd_path: Path | None = None
    web_port: int = DEFAULT_WEB_PORT
    grpc_port: int = DEFAULT_GRPC_PORT
