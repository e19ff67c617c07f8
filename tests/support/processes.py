"""A command a test started and stops: a signal and a bounded wait for its output, and a kill
on the way out if it is still running (a failing test leaves no server behind)."""

from __future__ import annotations

import contextlib
import signal
import subprocess


@contextlib.contextmanager
def reaped(process: subprocess.Popen):
    """The process, killed and waited for on leaving the block if it still runs."""
    try:
        yield process
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


def interrupt(process: subprocess.Popen, timeout: float, sig=signal.SIGINT) -> tuple:
    """Sends `sig` (Ctrl-C by default) and returns the process's (stdout, stderr) once it
    ends; subprocess.TimeoutExpired if it outlives `timeout` seconds."""
    process.send_signal(sig)
    return process.communicate(timeout=timeout)
