"""How benchmarks/run.py times its rows: best of repeats, peers taking turns within each repeat
(side by side), ratios as the median of the ratios within repeats, two processes started
together; the targets the rows are judged against; the machine the table names."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

import numpy as np

TARGETS = {
    "core_steps_per_s_1": 2.5e6,
    "core_steps_per_s_all": 5e6,
    # The lane-blocked core, on a quiet machine: one thread.
    "lanes_baseline": 30e6,
    "lanes_widest": 45e6,
    "lanes_two_threads_ratio": 1.8,
    "simulate_s": 0.1,
    "rotorpy_ratio": 100.0,
}


def best_of(fn, repeats: int) -> float:
    """Shortest wall time of `repeats` calls of fn()."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = f", load average {os.getloadavg()[0]:.1f} at start" if hasattr(os, "getloadavg") else ""
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}{load}"


def side_by_side(runs: dict[str, object], repeats: int) -> dict[str, list[float]]:
    """Wall times of each run, the runs taking turns within every repeat, so that a change in
    the machine's load falls on all of them alike: name -> one time per repeat. A run that
    returns a number returns its own time (ProcessPair: the time inside its processes)."""
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            t = time.perf_counter()
            took = fn()
            if not isinstance(took, float):
                took = time.perf_counter() - t
            times[name].append(took)
    return times


def shortest(times: dict[str, list[float]]) -> dict[str, float]:
    """The least disturbed (shortest) time of each run."""
    return {name: min(ts) for name, ts in times.items()}


def ratio(times: dict[str, list[float]], slow: str, fast: str) -> float:
    """How many times faster `fast` ran than `slow`: the median over the repeats of the ratio
    within each repeat, where the two ran a fraction of a second apart. A ratio of the shortest
    times would take them from different moments of a shared machine's load."""
    return float(np.median(np.array(times[slow]) / np.array(times[fast])))


def _pair_worker(conn, barrier, kwargs) -> None:
    """One of ProcessPair's processes: on each request, waits for the other at the barrier,
    flies its vehicles on one thread, and sends back how long that took."""
    from quadfmu.batch import run_batch as fly

    fly(**{**kwargs, "stop_time": kwargs["step"]})  # the library loaded before any timing
    conn.send(None)
    while conn.recv():
        barrier.wait()
        t = time.perf_counter()
        fly(**kwargs)
        conn.send(time.perf_counter() - t)


class ProcessPair:
    """Two processes, each flying half of the vehicles on one thread, started together: the
    most two threads could give on this machine. Independent processes share nothing but
    the hardware (two vCPUs may be hyperthreads of one core, and share its vector units)."""

    def __init__(self, halves: list[dict]):
        import multiprocessing

        ctx = multiprocessing.get_context("fork" if hasattr(os, "fork") else "spawn")
        barrier = ctx.Barrier(len(halves))
        self.conns, self.procs = [], []
        for kwargs in halves:
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=_pair_worker, args=(theirs, barrier, kwargs), daemon=True)
            proc.start()
            self.conns.append(ours)
            self.procs.append(proc)
        for conn in self.conns:
            conn.recv()

    def __call__(self) -> float:
        """The wall time of the slower process, from the moment both started."""
        for conn in self.conns:
            conn.send(True)
        return max(conn.recv() for conn in self.conns)

    def close(self) -> None:
        for conn in self.conns:
            conn.send(False)
        for proc in self.procs:
            proc.join(timeout=10)


def load() -> str:
    """The load average now, as the rows note it."""
    return f"load {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
