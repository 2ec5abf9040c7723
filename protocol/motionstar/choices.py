"""Every choice the MotionStar spec leaves open ("Ambiguities"), made once, here.

Both sides of the project (the codec used by the tracker client and by the simulated chassis)
read these names, so changing one line here changes the behaviour of both consistently.
"""

from __future__ import annotations

#: Divisor of the signed 16-bit words (three drivers use 32768, two use 32767; 0.003 %).
WORD_DIVISOR = 32768.0

#: FBB device bytes of the system status: byte `FBB_DEVICE_BYTE_OFFSET + k` is address k+1.
FBB_DEVICE_BYTE_OFFSET = 16

#: The header's `milliseconds` field is the millisecond part of the timestamp (not an interval).
MILLISECONDS_IS_TIMESTAMP_PART = True

#: Matrix and quaternion on the wire describe the rotation from the transmitter (reference)
#: frame INTO the sensor frame, as Ascension's matrix built from (A, E, R) does
#: (M12 = cos E sin A, M13 = -sin E, M23 = sin R cos E). The project reports the opposite
#: rotation (sensor -> room), so the decoder transposes the matrix / conjugates the quaternion.
WIRE_ROTATION_IS_REFERENCE_TO_SENSOR = True

#: Some servers answer MSG_SHUT_DOWN with RSP_SHUT_DOWN, some never do: the client waits at most
#: this long for it and goes on either way; the simulator answers unless told not to.
SHUTDOWN_RESPONSE_WAIT_S = 0.25
SIMULATOR_ANSWERS_SHUTDOWN = True

#: Measurement rate clamp of the drivers, Hz.
MIN_RATE_HZ = 20.0
MAX_RATE_HZ = 144.0

#: A body longer than this is an impossible header (120 sensors x 28 bytes is 3360).
MAX_BODY_BYTES = 4096

#: Single shot is answered by a DATA_PACKET_MULTI (type 210); the client accepts 212 too.
SINGLE_SHOT_ANSWER_IS_MULTI = True

#: The two button bytes of a record are read as one big-endian unsigned 16-bit value.
BUTTONS_BIG_ENDIAN_U16 = True

#: Feed-through records (format 14, wireless): buttons are the high byte of the first word,
#: read unsigned, with bit 0x80 masked off.
FEEDTHROUGH_BUTTON_MASK = 0x7F

#: Position unit codes (high nibble of a bird's `scaling`) and metres per unit. Only inches are
#: documented; an unknown code is treated as inches and counted by the client.
POSITION_UNIT_METRES = {0: 0.0254}
DEFAULT_FULL_SCALE_INCHES = 144
