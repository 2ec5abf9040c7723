"""The protocol's vocabulary as plain data: what a peer written in another language (the browser
client) loads instead of copying it by hand.

`vocabulary()` is JSON-ready: the Session's states and its table of who may send what when, the
message types by direction, and the names a field may carry (roles, eyes, modes, draw modes,
colourings, colour maps as hue ranges, lighting modes, rotation planes). The server publishes it
(`/vocabulary.json` next to the page), so a change here reaches the browser with no second edit.
"""

from __future__ import annotations

from typing import Any

from protocol.display import messages as m
from protocol.display.colormaps import DEFAULT_MAP, HUE_DEGREES
from protocol.display.fields import MAX_CLIENT_MESSAGE_BYTES, MAX_MESSAGE_BYTES
from protocol.display.session import MAY_SEND, STATES


def vocabulary() -> dict[str, Any]:
    """The protocol's tables and names as JSON-ready data (lists sorted where sets)."""
    return {
        "protocol": m.PROTOCOL_VERSION,
        "states": list(STATES),
        "may_send": {side: {state: sorted(kinds) for state, kinds in table.items()}
                     for side, table in MAY_SEND.items()},
        "types": {"client": sorted(m.CLIENT_TYPES), "server": sorted(m.SERVER_TYPES),
                  "all": sorted(m.MESSAGE_TYPES)},
        "fields": {name: sorted(cls.FIELDS) for name, cls in m.MESSAGE_TYPES.items()},
        "roles": list(m.ROLES),
        "eyes": list(m.EYES),
        "modes": list(m.MODES),
        "control_modes": list(m.CONTROL_MODES),
        "draw_modes": list(m.DRAW_MODES),
        "control_draw_modes": list(m.CONTROL_DRAW_MODES),
        "colorings": list(m.COLORINGS),
        "color_maps": {name: list(hues) for name, hues in HUE_DEGREES.items()},
        "default_color_map": DEFAULT_MAP,
        "lighting_modes": list(m.LIGHTING_MODES),
        "rotation6_planes": list(m.ROTATION6_PLANES),
        "switches": list(m.SWITCHES),
        "tracking_states": list(m.TRACKING_STATES),
        "max_message_bytes": MAX_MESSAGE_BYTES,
        "max_client_message_bytes": MAX_CLIENT_MESSAGE_BYTES,
    }
