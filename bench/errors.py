"""Exceptions of the bench. Each message says what went wrong and what to do about it."""


class BenchError(Exception):
    """Base of every error the bench reports to its user (one line, no traceback)."""


class LinkError(BenchError):
    """A transport could not be opened, read or written."""


class HarnessError(BenchError):
    """The simavr harness could not be built, started or stopped."""


class FirmwareBuildError(BenchError):
    """The AVR firmware could not be built or found."""


class HandshakeError(BenchError):
    """The firmware did not answer as expected (no HEARTBEAT, no PARAM_VALUE, no COMMAND_ACK)."""


class BoardError(BenchError):
    """A real (or virtual) board could not be flashed, or runs another firmware than the one under test."""
