"""After a ride fails, the frames that explain why still reach the recording."""
from __future__ import annotations

import protocol
from bench.hil.ride import _record_what_is_left
from bench.link import SerialLink
from bench.mavlink.mav import Mav


def test_frames_read_but_not_yet_taken_reach_the_taps():
    d = protocol.dialect()
    firmware = d.MAVLink(None, srcSystem=1, srcComponent=1)
    reboot = d.MAVLink_heartbeat_message(d.MAV_TYPE_GROUND_ROVER, d.MAV_AUTOPILOT_GENERIC, 0, 0, d.MAV_STATE_BOOT, 3)
    why = d.MAVLink_statustext_message(d.MAV_SEVERITY_WARNING, b"watchdog reset")
    with SerialLink("loop://") as link:
        mav = Mav(link)
        seen = []
        mav.taps.append(lambda direction, frame: seen.append(frame))
        link.write(reboot.pack(firmware) + why.pack(firmware))   # one chunk: both are parsed at once
        assert mav.recv(1.0).get_type() == "HEARTBEAT"
        _record_what_is_left(mav)
    kinds = [d.MAVLink(None).decode(bytearray(frame)).get_type() for frame in seen]
    assert kinds == ["HEARTBEAT", "STATUSTEXT"], f"the taps got {kinds}: the firmware's explanation was lost"
