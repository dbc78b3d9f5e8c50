"""Mav.listen: every message for a stretch of wall time, for senders that never go quiet."""
from __future__ import annotations

import threading
import time

import protocol
from bench.link import SerialLink
from bench.mavlink.mav import Mav


def test_listen_returns_after_its_time_with_everything_that_came_though_the_sender_never_stops():
    d = protocol.dialect()
    firmware = d.MAVLink(None, srcSystem=1, srcComponent=1)
    beat = d.MAVLink_heartbeat_message(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_GENERIC, 0, 0, 4, 3)
    with SerialLink("loop://") as link:
        mav = Mav(link)
        stop = threading.Event()

        def stream() -> None:   # a message every 10 ms, as normal mode sends RAW_IMU
            while not stop.is_set():
                link.write(beat.pack(firmware))
                time.sleep(0.01)

        sender = threading.Thread(target=stream, daemon=True)
        sender.start()
        started = time.monotonic()
        heard = mav.listen(0.3)
        took = time.monotonic() - started
        stop.set()
        sender.join(1.0)
    assert 0.3 <= took < 1.0, f"listen(0.3) took {took:.2f} s with a sender that never goes quiet"
    assert len(heard) >= 5 and {m.get_type() for m in heard} == {"HEARTBEAT"}, (
        f"listen kept {len(heard)} messages ({[m.get_type() for m in heard][:5]}) of some 30 sent")


def test_listen_on_a_silent_link_returns_nothing_after_its_time():
    with SerialLink("loop://") as link:
        started = time.monotonic()
        assert Mav(link).listen(0.1) == [], "a silent link gave messages"
        assert time.monotonic() - started >= 0.1, "listen returned before its time"
