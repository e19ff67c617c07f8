"""`Bridge`: the model as ArduPilot's JSON physics backend, one frame in, one state out.

For each servo packet (protocol.py) from ArduPilot:

- a new frame (frame_count above the last): the servo outputs become the model's inputs
  (frames.rotor_commands), the model steps by 1 / frame_rate, and the state at the time
  reached goes back, in ArduPilot's frames (frames.py), to the address the packet came from;
  all of it in one C call (fmu_src/batch/quad_sitl.c), with frames.py's constants and
  conversions (`reference_reply` writes the same in Python, for the tests);
- the same frame again (ArduPilot resends when a reply was lost): the same reply again,
  without stepping;
- a frame count below the last (ArduPilot restarted): the vehicle is reset to its start,
  then the frame is stepped as a new one;
- anything else (wrong magic, wrong length, garbage): dropped and counted.

Nothing waits on the wall clock: ArduPilot's --speedup sets the pace, and the same frames
give the same states, bit for bit, at any pace. `stop()` (or Ctrl-C in `serve`) ends the
loop; the recording is then closed (`recording()`, and the frame log's file).
"""

from __future__ import annotations

import ctypes
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np

from quadfmu.sitl import frames, native, protocol
from quadfmu.sitl.plant import Plant

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9002
# How often the loop looks at its stop flag while no packet comes, s.
POLL = 0.1
# Bytes read of a datagram: the longest servo packet has 72, a longer one is dropped.
PACKET_CAP = 4096
# A frame-log record: the lengths of the packet and of the reply, then both (quad_sitl.c).
_LOG_RECORD = struct.Struct("<HH")


class Counters:
    """What the bridge served: frames stepped, frames answered again without stepping,
    frame counts that went back, malformed packets dropped (the counts quad_sitl.c keeps),
    why the last was dropped, the loop's CPU seconds (`cpu`, by time.thread_time: on a busy
    machine the wall clock would also count the other processes, ArduPilot among them), and
    the wall clock from the first packet to the last."""

    def __init__(self) -> None:
        self.counts = np.zeros(len(native.COUNTS), dtype=np.int64)
        self.last_drop = ""
        self.cpu = 0.0
        self.first_packet: float | None = None  # perf_counter() of the first packet
        self.last_packet: float | None = None  # and of the last

    def __getattr__(self, name: str) -> int:
        if name in native.COUNTS:
            return int(self.counts[native.COUNTS.index(name)])
        raise AttributeError(name)

    @property
    def wall(self) -> float:
        """Wall-clock seconds from the first packet to the last."""
        if self.first_packet is None:
            return 0.0
        return self.last_packet - self.first_packet

    def cpu_per_frame(self) -> float:
        """The loop's CPU seconds per frame stepped (sockets, the frame, the FMU's step)."""
        return self.cpu / self.frames if self.frames else float("nan")


class Bridge:
    """Serves one Plant to ArduPilot over UDP on host:port."""

    def __init__(self, plant: Plant, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 record: tuple[str, ...] | None = None, frame_log: Path | None = None,
                 rpm_field: bool = True, view=None) -> None:
        self.plant = plant
        self.counters = Counters()
        self.view = view
        self.rpm_field = rpm_field
        self._stop = threading.Event()
        self._kept: np.ndarray | None = None  # the recording, once closed
        self.frame_log_failed = False  # a write to the frame log failed (close says)
        names = plant.output_names
        self.recorded = tuple(names if record is None else (n for n in names if n in record))
        # Rows of (time, the four inputs, the recorded outputs), kept by quad_sitl.c.
        self._record_at = np.array([plant.read_names.index(n) for n in self.recorded],
                                   dtype=ctypes.c_long)
        self._servo_of_rotor = np.array(frames.SERVO_OF_ROTOR, dtype=np.intc)
        self._rotor_of_motor = np.array(frames.ROTOR_OF_MOTOR, dtype=np.intc)
        lib, handle = plant.lib, plant.frame
        lib.quad_sitl_serve(
            handle, self.counters.counts.ctypes.data, self._servo_of_rotor.ctypes.data,
            self._rotor_of_motor.ctypes.data, frames.PWM_MIN, frames.PWM_MAX,
            plant.max_rpm or 0.0, int(rpm_field), int(plant.ground),
            self._record_at.ctypes.data, len(self._record_at))
        # One packet buffer, and the reply's, for the life of the bridge.
        self._packet = bytearray(PACKET_CAP)
        self._packet_at = ctypes.addressof(ctypes.c_char.from_buffer(self._packet))
        self._reply = memoryview((ctypes.c_char * 1024).from_address(  # quad_sitl.c's REPLY_CAP
            lib.quad_sitl_reply(handle))).cast("B")
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.socket.bind((host, port))
        except OSError as exc:
            self.socket.close()
            raise OSError(exc.errno, f"cannot listen on UDP {host}:{port}: {exc.strerror}") \
                from None
        self.socket.settimeout(POLL)
        self.address = self.socket.getsockname()
        if frame_log is not None and lib.quad_sitl_log(handle, str(frame_log).encode()) != 0:
            self.socket.close()
            raise OSError(f"cannot write the frame log {frame_log}")
        self._record()

    # ---- one packet ------------------------------------------------------------------

    def handle(self, data: bytes) -> bytes | None:
        """The reply to one datagram, or None for a malformed one (counted)."""
        n = min(len(data), PACKET_CAP)
        self._packet[:n] = data[:n]
        length = self._frame(n, data)
        return None if length == 0 else bytes(self._reply[:length])

    def _frame(self, n: int, data: bytes | None = None, code: int | None = None) -> int:
        """The datagram in the packet buffer (its first n bytes; `data` whole when it was
        longer) through quad_sitl_frame, unless `code` says what that gave already: the
        reply's length, or 0 when it was dropped."""
        plant = self.plant
        if code is None:
            code = plant.lib.quad_sitl_frame(plant.frame, self._packet_at, n)
        if code > 0:
            if self.view is not None:
                self.view.push(plant.time, plant.read_names, plant.values)
            return code
        if code in native.MALFORMED:
            self.counters.counts[native.COUNTS.index("dropped")] += 1
            try:  # protocol.py says what is wrong, in words
                protocol.parse_servo_packet(bytes(self._packet[:n]) if data is None else data)
            except protocol.MalformedPacketError as exc:
                self.counters.last_drop = str(exc)
            return 0
        if code == native.WENT_BACK:  # ArduPilot restarted: the vehicle back at its start
            self.counters.counts[native.COUNTS.index("resets")] += 1
            plant.reset()
            plant.lib.quad_sitl_restart(plant.frame)
            self._record()
            return self._frame(n, data)
        plant.check(code)
        raise AssertionError(f"quad_sitl_frame returned {code}")

    def reference_reply(self) -> bytes:
        """The reply at the time reached as protocol.state_line writes it from frames.py's
        conversions, in Python: what quad_sitl.c writes faster (tests/sitl compare them)."""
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
        self.plant.check(self.plant.lib.quad_sitl_record(self.plant.frame))
        if self.view is not None:
            self.view.push(self.plant.time, self.plant.read_names, self.plant.values)

    # ---- the loop --------------------------------------------------------------------

    def serve(self) -> None:
        """Answers packets until stop() (or KeyboardInterrupt, which ends it cleanly).

        On POSIX systems without the live view the loop is C's (quad_sitl_loop: receive,
        frame, send, with no Python between frames); it comes back here for the rare
        packets (dropped, a reset, a failure) and every POLL seconds without one, to look at
        the stop flag and let Python's signal handlers run. Elsewhere the loop is Python's,
        one C call a frame."""
        cpu_start = time.thread_time()
        try:
            if self.view is not None or not self._serve_in_c():
                self._serve_in_python()
        except KeyboardInterrupt:
            pass
        finally:
            # The idle polls, a few us each tenth of a second, counted in.
            self.counters.cpu = time.thread_time() - cpu_start
            self.close()

    def _serve_in_c(self) -> bool:
        """quad_sitl_loop until stop(); False at once where it is not built."""
        sock, counters, stop = self.socket, self.counters, self._stop
        lib, handle = self.plant.lib, self.plant.frame
        seen = np.zeros(3)  # the first and the last packet's clock, the last's length
        # Blocking, with the kernel's receive timeout: C's recvfrom waits at most POLL.
        sock.settimeout(None)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                        struct.pack("@ll", 0, int(POLL * 1e6)))
        fd, at, seen_at = sock.fileno(), self._packet_at, seen.ctypes.data
        try:
            while not stop.is_set():
                code = lib.quad_sitl_loop(handle, fd, at, PACKET_CAP, seen_at)
                if code == native.NO_LOOP:
                    return False
                if code == native.TIMEOUT:
                    continue
                if code == native.SOCKET:
                    raise OSError("the bridge's UDP socket failed")
                length = self._frame(int(seen[2]), code=code)
                if length > 0 and lib.quad_sitl_send(handle, fd, length) != 0:
                    raise OSError("the bridge's UDP socket failed")
        finally:
            if seen[0]:
                counters.first_packet, counters.last_packet = seen[0], seen[1]
            sock.settimeout(POLL)
        return True

    def _serve_in_python(self) -> None:
        sock, counters, receive = self.socket, self.counters, self.socket.recvfrom_into
        packet, reply, frame, stop = self._packet, self._reply, self._frame, self._stop
        plant_frame = self.plant.lib.quad_sitl_frame if self.view is None else None
        handle, at, clock = self.plant.frame, self._packet_at, time.perf_counter
        last = None
        try:
            while not stop.is_set():
                try:
                    n, source = receive(packet)
                except TimeoutError:
                    continue
                last = clock()
                if counters.first_packet is None:
                    counters.first_packet = last
                length = plant_frame(handle, at, n) if plant_frame is not None else 0
                if length <= 0:
                    length = frame(n)
                if length > 0:
                    sock.sendto(reply[:length], source)
        finally:
            counters.last_packet = last

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        """Closes the socket and the frame log (idempotent); the recording stays, copied
        out of C (the plant's close frees it there)."""
        if self._kept is None:
            self._kept = self._rows()
            # A failed write (a full disk) is kept for the caller to report once the other
            # recordings are written: raised here, in serve's way out, it would lose them.
            self.frame_log_failed = self.plant.lib.quad_sitl_log(self.plant.frame, None) != 0
        self.socket.close()

    # ---- what was recorded -----------------------------------------------------------

    def recording(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Time (s) and the inputs and recorded outputs by name, one row per frame since the
        last reset (the start included)."""
        table = self._rows() if self._kept is None else self._kept
        names = (*self.plant.input_names, *self.recorded)
        return table[:, 0], {n: table[:, 1 + j] for j, n in enumerate(names)}

    def _rows(self) -> np.ndarray:
        width = 5 + len(self.recorded)
        rows = ctypes.c_size_t()
        at = self.plant.lib.quad_sitl_rows(self.plant.frame, ctypes.byref(rows))
        if not rows.value:
            return np.empty((0, width))
        return np.ctypeslib.as_array((ctypes.c_double * (rows.value * width)).from_address(
            at)).reshape(rows.value, width).copy()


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
