"""Transports to the firmware: one `Link` interface, `open_link(url)` for devices and pyserial
URLs, and `FaultyLink` (bench.link.faults), a Link that damages what passes."""
from bench.errors import LinkError
from bench.link.serial import DEFAULT_BAUD, Link, SerialLink, baud_problem, open_link

__all__ = ["DEFAULT_BAUD", "Link", "LinkError", "SerialLink", "baud_problem", "open_link"]
