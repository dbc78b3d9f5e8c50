"""A tap on the frame stream, never in the control loop.

`RerunTap` sits on the stream (a Mav tap): it only puts the frame into a bounded queue and
never waits; a background thread drains the queue into the logger. When the queue is full
the frame is dropped and counted, so a slow or vanished viewer costs frames in the viewer,
never time in the ride.
"""
from __future__ import annotations

import queue
import threading

TAP_CAPACITY_FRAMES = 65_536        # about 13 s of a ride's frames at 1000 steps/s of wall time
BATCH_WINDOW_S = 0.05               # the drainer logs at most 20 batches a second
MAX_BATCH_FRAMES = 8192


class RerunTap:
    """A tap on the frame stream: frames go into a bounded queue, a thread logs them; full means dropped."""

    def __init__(self, logger, capacity_frames: int = TAP_CAPACITY_FRAMES, window_s: float = BATCH_WINDOW_S):
        self.logger = logger
        self.window_s = window_s
        self._queue: queue.Queue = queue.Queue(maxsize=capacity_frames)
        self._stop = threading.Event()
        self.offered = 0
        self.dropped_full = 0        # counted by the producer's thread
        self.dropped_failed = 0      # counted by the drainer's thread, after a logging failure
        self.logged = 0
        self.failure: Exception | None = None
        self._thread = threading.Thread(target=self._drain, name="rerun-tap", daemon=True)
        self._thread.start()

    def __call__(self, direction: str, frame: bytes) -> None:
        """The Mav tap signature: (direction, raw frame)."""
        self.offer(frame)

    def offer(self, frame: bytes) -> bool:
        """Queue one frame without waiting; False (and counted) when the queue is full."""
        self.offered += 1
        try:
            self._queue.put_nowait(frame)
            return True
        except queue.Full:
            self.dropped_full += 1
            return False

    def _take_batch(self) -> list[bytes]:
        batch: list[bytes] = []
        while len(batch) < MAX_BATCH_FRAMES:
            try:
                batch.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return batch

    def _drain(self) -> None:
        while not self._stop.wait(self.window_s):
            self._log(self._take_batch())
        while batch := self._take_batch():
            self._log(batch)

    def _log(self, batch: list[bytes]) -> None:
        if not batch:
            return
        if self.failure is not None:
            self.dropped_failed += len(batch)
            return
        try:
            self.logger.log_frames(batch)
            self.logged += len(batch)
        except Exception as exc:   # noqa: BLE001 - whatever the viewer does, the stream must go on
            self.failure = exc
            self.dropped_failed += len(batch)

    @property
    def dropped(self) -> int:
        """Frames that never reached the logger: the queue was full, or logging had failed."""
        return self.dropped_full + self.dropped_failed

    def close(self) -> None:
        """Log what is queued, then stop the thread."""
        self._stop.set()
        self._thread.join()
