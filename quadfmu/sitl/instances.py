"""Several ArduPilot SITLs on one machine: an instance number no one else uses.

ArduPilot's `-I N` moves every port SITL opens by 10·N (its MAVLink serial ports on TCP
5760, 5762, 5763, its RC input on UDP 5501, ...), and, unless `--sim-port-out` is given
after it, the JSON backend's UDP port 9002 too. Two SITLs with the same N clash on those
ports. `claim_instance()` gives an N that

- no other process holding the same claim (a flock on a file in the temporary folder, which
  the kernel drops when the holder dies, so a crash leaves nothing stale) has, and
- whose ports are free right now (a bind on each, for SITLs started without a claim);

and keeps it until `release()` (or the end of a `with`). The bridge needs no claim: it
listens on a port the kernel picks (`quadfmu sitl --port 0`, which prints it), and ArduPilot
is given that port with `--sim-port-out PORT` after `-I N` (an -I after it would move it).
"""

from __future__ import annotations

import errno
import socket
import tempfile
from pathlib import Path

# The ports ArduCopter's SITL binds at instance 0, every address (SITL_cmdline.cpp's defaults,
# as `ss -tulnp` lists them for a running arducopter; each moves by 10 per instance): TCP
# serial 0, 1, 2 and UDP RC in. Its JSON socket sends from a port the kernel picks.
TCP_PORTS = (5760, 5762, 5763)
UDP_PORTS = (5501,)
# Instances tried: 0..LAST. 100 SITLs at once is beyond any machine these tests run on, and
# 5760 + 10·99 stays below the ephemeral range (32768 on Linux).
LAST = 99
_LOCK_NAME = "quadfmu-sitl-instance-{}.lock"


class InstanceClaim:
    """An ArduPilot instance number held by this process: `number`, `ports`, `release()`."""

    def __init__(self, number: int, lock) -> None:
        self.number = number
        self._lock = lock

    @property
    def mavlink_port(self) -> int:
        """SITL's serial 0 (the ground station's TCP port) at this instance."""
        return TCP_PORTS[0] + 10 * self.number

    def release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the file drops its flock
            self._lock = None

    def __enter__(self) -> InstanceClaim:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def claim_instance(folder: Path | str | None = None) -> InstanceClaim:
    """The lowest instance number free of claims and of bound ports (module docstring);
    RuntimeError when all of 0..LAST are taken."""
    import fcntl  # POSIX only, as ArduPilot's SITL is

    folder = Path(folder if folder is not None else tempfile.gettempdir())
    for number in range(LAST + 1):
        lock = open(folder / _LOCK_NAME.format(number), "a")  # noqa: SIM115
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            lock.close()
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                continue
            raise
        if ports_free(number):
            return InstanceClaim(number, lock)
        lock.close()
    raise RuntimeError(f"every ArduPilot instance 0..{LAST} is claimed or has a port in use")


def ports_free(number: int) -> bool:
    """Whether every port SITL opens at instance `number` can be bound now."""
    for kind, ports in ((socket.SOCK_STREAM, TCP_PORTS), (socket.SOCK_DGRAM, UDP_PORTS)):
        for port in ports:
            with socket.socket(socket.AF_INET, kind) as probe:
                if kind == socket.SOCK_STREAM:
                    # as SITL binds its TCP ports (a socket in TIME_WAIT does not stop it)
                    probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    probe.bind(("0.0.0.0", port + 10 * number))
                except OSError:
                    return False
    return True
