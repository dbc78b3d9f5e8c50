"""Progress of long work on stderr: one bar for every subcommand, drawn only on a terminal.

    bar = progress_bar("steps", enabled=not args.json)     # None on a pipe, a file, or with --json
    run_ride(spec, bar)                                      # called as bar(done, total)
    bar.close()                                              # ends the line (when it drew one)

Nothing is written to a non-terminal, so logs and `| jq` get no control characters.
"""
from __future__ import annotations

import sys
import time

WIDTH = 30
REDRAW_S = 0.1          # at most ten redraws a second: a bar is not worth the ride's time


class ProgressBar:
    """`[#####.....]  50 % 500/1000 steps, NOTE` on one line of a terminal, redrawn in place."""

    def __init__(self, unit: str, stream=None):
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.drawn = False
        self._last_s = 0.0

    def __call__(self, done: int, total: int, note: str = "") -> None:
        """Show done of total (redrawn at most every REDRAW_S, and always at the end)."""
        now = time.monotonic()
        if done < total and now - self._last_s < REDRAW_S:
            return
        self._last_s = now
        share = min(max(done / total, 0.0), 1.0) if total > 0 else 1.0
        filled = round(WIDTH * share)
        text = f"\r[{'#' * filled}{'.' * (WIDTH - filled)}] {100 * share:3.0f} % {done}/{total} {self.unit}"
        self.stream.write(text + (f", {note}" if note else "") + "\033[K")   # erase the rest of a longer line
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        """End the bar's line, if it drew one."""
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


def progress_bar(unit: str, enabled: bool = True, stream=None) -> ProgressBar | None:
    """A ProgressBar when enabled and stderr (or stream) is a terminal, else None."""
    stream = stream if stream is not None else sys.stderr
    if not enabled or not stream.isatty():
        return None
    return ProgressBar(unit, stream)


def close(bar: ProgressBar | None) -> None:
    """bar.close() for a bar that may be None."""
    if bar is not None:
        bar.close()
