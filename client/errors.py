"""Exception types of the client layer, each with a message an operator can act on."""

from __future__ import annotations

# One configuration error for both ends (a ValueError, not a ClientError): it is declared with
# the configuration mechanism, and named here for the client's own imports.
from protocol.config import ConfigError as ConfigError


class ClientError(RuntimeError):
    """The renderer cannot do what it was asked; the message says what and why."""


class WallError(ClientError):
    """A wall's corners or an eye position make no usable projection (degenerate, or eye behind)."""


class StereoUnavailable(ClientError):
    """The GL context cannot show the requested stereo mode (e.g. no quad-buffer visual)."""
