"""The full-size memory check of `quadfmu sweep --record`: 100,000 flights of 10 s at 10 ms,
six outputs recorded, written to Parquet chunk by chunk; the peak resident size of the sweep
process must stay under 1 GB. tests/batch/test_sweep_record.py holds a small version.

    python benchmarks/sweep_memory.py [--flights N] [--out DIR] [--keep]

It runs `quadfmu sweep` under /usr/bin/time -v when that exists (and reads "Maximum resident
set size"), else in a subprocess whose resource.getrusage it reads; it prints the peak, the
time, the load average and the Parquet bytes written, then deletes DIR unless --keep.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIMIT = 1 << 30  # bytes


def sweep_command(flights: int, out: Path) -> list[str]:
    return [sys.executable, "-m", "quadfmu.sweep", "--vary", "m=5%", "--samples", str(flights),
            "--stop-time", "10", "--step", "0.01", "--record", "X,Y,Z,phi,theta,psi",
            "--no-progress", "--out", str(out)]


def peak_rss(command: list[str]) -> tuple[int, float]:
    """(peak resident bytes, wall seconds) of command."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    start = time.perf_counter()
    if Path("/usr/bin/time").exists():
        done = subprocess.run(["/usr/bin/time", "-v", *command], capture_output=True, text=True,
                              env=env, cwd=ROOT)
        seconds = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(done.stderr[-3000:])
        kib = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr)[1])
        return kib * 1024, seconds
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], check=True); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    done = subprocess.run([sys.executable, "-c", code, *command], capture_output=True,
                          text=True, env=env, cwd=ROOT, check=True)
    return int(done.stdout.split()[-1]) * 1024, time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--flights", type=int, default=100_000)
    parser.add_argument("--out", type=Path, help="the sweep's directory (default: a temporary one)")
    parser.add_argument("--keep", action="store_true", help="keep the sweep's directory")
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="quadfmu-sweep-memory-")) / "sweep"
    try:
        load = os.getloadavg()[0]
        peak, seconds = peak_rss(sweep_command(args.flights, out))
        written = sum(p.stat().st_size for p in out.rglob("*.parquet"))
        print(f"{args.flights} flights x 10 s at 10 ms, 6 outputs recorded: peak resident "
              f"{peak / 1e6:.0f} MB ({'under' if peak < LIMIT else 'OVER'} 1 GB), "
              f"{seconds:.0f} s, {written / 1e9:.2f} GB of Parquet written; load average "
              f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end")
        return 0 if peak < LIMIT else 1
    finally:
        if not args.keep:
            shutil.rmtree(out if args.out else out.parent, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
