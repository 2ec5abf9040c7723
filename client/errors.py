"""Exception types of the client layer, each with a message an operator can act on."""

from __future__ import annotations


class ClientError(RuntimeError):
    """The renderer cannot do what it was asked; the message says what and why."""


class ConfigError(ClientError):
    """A configuration file (or option) is invalid; the message names file, key and expectation."""


class WallError(ClientError):
    """A wall's corners or an eye position make no usable projection (degenerate, or eye behind)."""


class StereoUnavailable(ClientError):
    """The GL context cannot show the requested stereo mode (e.g. no quad-buffer visual)."""
