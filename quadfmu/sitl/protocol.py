"""ArduPilot's JSON SITL protocol (libraries/SITL/examples/JSON/readme.md and SIM_JSON.cpp
in the ArduPilot repository), both directions.

ArduPilot sends one binary servo packet per frame, little-endian::

    uint16 magic        18458 (16 channels) or 29569 (32 channels, SERVO_32_ENABLE = 1)
    uint16 frame_rate   frames per second of simulated time (SIM_RATE_HZ)
    uint32 frame_count  +1 per frame; back to 0 when SITL restarts
    uint16 pwm[16|32]   servo outputs, us

and takes back one JSON object per frame. Its reader is not a JSON parser: it finds each
key with strstr and reads a vector with sscanf("[%f, %f, %f]"), and it takes the text
between the last two newlines of what it received. So every reply here is one line between
two newlines, vectors without spaces, numbers in plain decimal.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from quadfmu.errors import MalformedPacketError

MAGIC_16 = 18458
MAGIC_32 = 29569
CHANNELS = {MAGIC_16: 16, MAGIC_32: 32}
_HEADER = struct.Struct("<HHI")
_PWM = {magic: struct.Struct(f"<{n}H") for magic, n in CHANNELS.items()}
PACKET_SIZE = {magic: _HEADER.size + s.size for magic, s in _PWM.items()}


class ServoPacket(NamedTuple):  # a tuple: made 1200 times a simulated second
    magic: int
    frame_rate: int  # Hz
    frame_count: int
    pwm: tuple[int, ...]  # us, 16 or 32 channels


def parse_servo_packet(data: bytes) -> ServoPacket:
    """The servo packet in `data`, or MalformedPacketError naming what is wrong."""
    if len(data) < _HEADER.size:
        raise MalformedPacketError(f"{len(data)} bytes is shorter than the {_HEADER.size}-byte "
                              "header")
    magic, frame_rate, frame_count = _HEADER.unpack_from(data)
    if magic not in CHANNELS:
        raise MalformedPacketError(f"magic {magic} is neither {MAGIC_16} (16 channels) nor "
                              f"{MAGIC_32} (32 channels)")
    if len(data) != PACKET_SIZE[magic]:
        raise MalformedPacketError(f"magic {magic} packets are {PACKET_SIZE[magic]} bytes, "
                              f"got {len(data)}")
    if frame_rate == 0:
        raise MalformedPacketError("frame_rate 0")
    pwm = _PWM[magic].unpack_from(data, _HEADER.size)
    return ServoPacket(magic, frame_rate, frame_count, pwm)


def servo_packet(frame_count: int, pwm, *, frame_rate: int = 1200,
                 magic: int = MAGIC_16) -> bytes:
    """A servo packet as ArduPilot sends it (for tests and replays); pwm is padded with 0."""
    n = CHANNELS[magic]
    values = list(pwm) + [0] * (n - len(pwm))
    return _HEADER.pack(magic, frame_rate, frame_count) + _PWM[magic].pack(*values[:n])


# One reply as one %-format (a frame's formatting is one call). %r of a float is repr: the
# shortest decimal that reads back to the same double; its exponent form (1e-05) is read by
# atof and by sscanf's %f alike.
_STATE = ('\n{"timestamp":%r,"imu":{"gyro":[%r,%r,%r],"accel_body":[%r,%r,%r]},'
          '"position":[%r,%r,%r],"velocity":[%r,%r,%r],"quaternion":[%r,%r,%r,%r]')
_RPM = ',"motor":{"rpm":[%r,%r,%r,%r]}'
_RANGEFINDER = ',"rng_1":%r'


def state_line(*, timestamp: float, gyro, accel_body, position, velocity, quaternion,
               rpm=None, rangefinder: float | None = None) -> bytes:
    """One reply: the state in ArduPilot's frames (NED, body FRD; frames.py converts), as
    Python floats, between two newlines."""
    text = _STATE % (timestamp, *gyro, *accel_body, *position, *velocity, *quaternion)
    if rpm is not None:
        text += _RPM % tuple(rpm)
    if rangefinder is not None:
        text += _RANGEFINDER % rangefinder
    return (text + "}\n").encode()
