"""Tracker errors, each with a message an operator can act on."""

from __future__ import annotations


class TrackerError(RuntimeError):
    """The chassis cannot be read; the message says what to check."""


class ChassisUnreachable(TrackerError):
    """No TCP connection: refused, no route, unknown host."""


class ChassisTimeout(TrackerError):
    """The chassis did not answer in time."""


class NoSensorsFound(TrackerError):
    """The chassis reports no sensor to configure."""


class ChassisRefused(TrackerError):
    """The chassis answered with an error (not running, illegal setup, ...)."""


class StreamBroken(TrackerError):
    """The byte stream ended or broke mid-session; the client reconnects."""
