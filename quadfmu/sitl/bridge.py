"""`Bridge`: the model as ArduPilot's JSON physics backend, one frame in, one state out.

For each servo packet (protocol.py) from ArduPilot:

- a new frame (frame_count above the last): the servo outputs become the model's inputs
  (frames.rotor_commands), the model steps by 1 / frame_rate, and the state at the time
  reached goes back, in ArduPilot's frames (frames.py), to the address the packet came from;
- the same frame again (ArduPilot resends when a reply was lost): the same reply again,
  without stepping;
- a frame count below the last (ArduPilot restarted): the vehicle is reset to its start,
  then the frame is stepped as a new one;
- anything else (wrong magic, wrong length, garbage): dropped and counted.

Nothing waits on the wall clock: ArduPilot's --speedup sets the pace, and the same frames
give the same states, bit for bit, at any pace. `stop()` (or Ctrl-C in `serve`) ends the
loop; the recording is then closed (`result()`, and the frame log's file).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadfmu.sitl import frames, protocol
from quadfmu.sitl.plant import Plant

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9002
# How often the loop looks at its stop flag while no packet comes, s.
POLL = 0.1
# A frame-log record: the lengths of the packet and of the reply, then both.
_LOG_RECORD = struct.Struct("<HH")
# The model's CPU time is measured on one frame in this many (see Counters).
SAMPLE_EVERY = 64
# Rows of the recording allocated at a time: 1.7 s of flight at 1200 frames a second.
RECORD_BLOCK = 2048


@dataclass
class Counters:
    frames: int = 0  # frames stepped
    repeated: int = 0  # frames answered again without stepping
    resets: int = 0  # frame counts that went back
    dropped: int = 0  # malformed packets
    last_drop: str = ""  # why the last one was dropped
    # CPU seconds of the FMU's steps and of the bridge's own work (parsing, converting,
    # formatting, recording, sending), by time.thread_time: on a busy machine the wall
    # clock would also count the other processes (ArduPilot among them: a send wakes it).
    # Reading a clock costs microseconds on some machines (25 us for thread_time on a
    # virtual one here), so the loop's total is read once and the model's is sampled
    # every SAMPLE_EVERY frames and scaled up.
    seconds: dict = field(default_factory=lambda: {"model": 0.0, "bridge": 0.0})
    model_samples: int = 0
    first_packet: float | None = None  # perf_counter() of the first packet
    last_packet: float | None = None  # and of the last (to within SAMPLE_EVERY frames)

    @property
    def wall(self) -> float:
        """Wall-clock seconds from the first packet to the last."""
        if self.first_packet is None:
            return 0.0
        return self.last_packet - self.first_packet


class Bridge:
    """Serves one Plant to ArduPilot over UDP on host:port."""

    def __init__(self, plant: Plant, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 record: tuple[str, ...] | None = None, frame_log: Path | None = None,
                 rpm_field: bool = True, view=None) -> None:
        self.plant = plant
        self.counters = Counters()
        self.rpm_field = rpm_field
        self.view = view
        self._stop = threading.Event()
        self._last_count: int | None = None
        self._last_reply = b""
        names = plant.output_names
        self.recorded = tuple(names if record is None else (n for n in names if n in record))
        self._record_at = np.array([plant.read_names.index(n) for n in self.recorded])
        # Rows (time, the four inputs, the recorded outputs) in blocks of numpy arrays: no
        # Python object per frame for the garbage collector to walk.
        self._blocks: list[np.ndarray] = []
        self._rows = 0
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.socket.bind((host, port))
        except OSError as exc:
            self.socket.close()
            raise OSError(exc.errno, f"cannot listen on UDP {host}:{port}: {exc.strerror}") \
                from None
        self.socket.settimeout(POLL)
        self.address = self.socket.getsockname()
        self._log = open(frame_log, "wb") if frame_log is not None else None  # noqa: SIM115
        self._record()

    # ---- one packet ------------------------------------------------------------------

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram, or None for a malformed one (counted)."""
        c = self.counters
        try:
            packet = protocol.parse_servo_packet(data)
        except protocol.MalformedPacketError as exc:
            c.dropped += 1
            c.last_drop = str(exc)
            return None
        if packet.frame_count == self._last_count:
            c.repeated += 1
            return self._last_reply
        if self._last_count is not None and packet.frame_count < self._last_count:
            c.resets += 1
            self.plant.reset()
            self._blocks, self._rows = [], 0
            self._record()
        self._last_count = packet.frame_count
        commands = frames.rotor_commands(packet.pwm, self.plant.max_rpm)
        if c.frames % SAMPLE_EVERY == 0:
            started = time.thread_time()
            self.plant.step(commands, 1.0 / packet.frame_rate)
            c.seconds["model"] += time.thread_time() - started
            c.model_samples += 1
        else:
            self.plant.step(commands, 1.0 / packet.frame_rate)
        c.frames += 1
        self._record()
        self._last_reply = self.reply()
        if self._log is not None:
            self._log.write(b"".join((_LOG_RECORD.pack(len(data), len(self._last_reply)), data,
                                      self._last_reply)))
        return self._last_reply

    def reply(self) -> bytes:
        """The state at the time reached as ArduPilot reads it (NED, FRD)."""
        plant = self.plant
        (X, Y, Z, Xdot, Ydot, Zdot, _, _, _, p, q, r, qw, qx, qy, qz,
         n1, n2, n3, n4) = plant.values[:20]
        return protocol.state_line(
            timestamp=plant.time,
            gyro=frames.b_to_frd((p, q, r)),
            accel_body=frames.b_to_frd(plant.specific_force_B()),
            position=frames.e_to_ned((X, Y, Z)),
            velocity=frames.e_to_ned((Xdot, Ydot, Zdot)),
            quaternion=frames.quaternion_to_ned((qw, qx, qy, qz)),
            rpm=frames.in_motor_order((n1, n2, n3, n4)) if self.rpm_field else None,
            rangefinder=max(Z, 0.0) if plant.ground else None,
        )

    def _record(self) -> None:
        plant = self.plant
        at = self._rows % RECORD_BLOCK
        if at == 0:
            self._blocks.append(np.empty((RECORD_BLOCK, 5 + len(self.recorded))))
        row = self._blocks[-1][at]
        row[0] = plant.time
        row[1:5] = plant.input_array
        row[5:] = plant.value_array[self._record_at]
        self._rows += 1
        if self.view is not None:
            self.view.push(plant.time, plant.read_names, plant.values)

    # ---- the loop --------------------------------------------------------------------

    def serve(self) -> None:
        """Answers packets until stop() (or KeyboardInterrupt, which ends it cleanly)."""
        sock, counters = self.socket, self.counters
        cpu_start = time.thread_time()
        count = 0
        try:
            while not self._stop.is_set():
                try:
                    data, source = sock.recvfrom(4096)
                except TimeoutError:
                    continue
                if count % SAMPLE_EVERY == 0:
                    counters.last_packet = time.perf_counter()
                    if counters.first_packet is None:
                        counters.first_packet = counters.last_packet
                count += 1
                reply = self.handle(data)
                if reply is not None:
                    sock.sendto(reply, source)
        except KeyboardInterrupt:
            pass
        finally:
            c = counters
            if c.model_samples:
                c.seconds["model"] *= c.frames / c.model_samples
            # The loop's CPU time, the model's share apart (and the idle polls, a few us
            # each tenth of a second, counted in).
            c.seconds["bridge"] = max(time.thread_time() - cpu_start - c.seconds["model"], 0.0)
            self.close()

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        """Closes the socket and the frame log (idempotent); the recording stays."""
        if self._log is not None:
            self._log.close()
            self._log = None
        self.socket.close()

    # ---- what was recorded -----------------------------------------------------------

    def recording(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Time (s) and the inputs and recorded outputs by name, one row per frame since the
        last reset (the start included)."""
        width = 5 + len(self.recorded)
        table = np.concatenate(self._blocks)[:self._rows] if self._blocks else \
            np.empty((0, width))
        names = (*self.plant.input_names, *self.recorded)
        return table[:, 0], {n: table[:, 1 + j] for j, n in enumerate(names)}


def read_frame_log(path: str | Path) -> list[tuple[bytes, bytes]]:
    """The (packet, reply) pairs of a frame log, in order."""
    data = Path(path).read_bytes()
    pairs, at = [], 0
    while at < len(data):
        n_in, n_out = _LOG_RECORD.unpack_from(data, at)
        at += _LOG_RECORD.size
        pairs.append((data[at:at + n_in], data[at + n_in:at + n_in + n_out]))
        at += n_in + n_out
    return pairs
