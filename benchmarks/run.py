"""One command, one table: how fast quadfmu is, measured side by side in one run.

    python benchmarks/run.py            # the full table (about a minute)
    python benchmarks/run.py --quick    # smaller sizes, for a smoke test
    python benchmarks/run.py --batch    # only the batch core and vector env rows (seconds)

Every row is the best of a few repeats (shared machines are noisy: the minimum is the
least disturbed), and peers are timed in the same process right after, so ratios compare
like with like. The table names the machine it ran on. The rows by concern:

    bench_timing.py  how a row is timed (side by side, ratios, two processes), the targets
    bench_batch.py   the batch core: lanes by instruction set, threads, recording, vector env
    bench_flops.py   the lane loop's floating-point operations, counted, against the peak
    bench_euler.py   the pose record's Euler angles against glibc's vector atan2 (C timer)
    bench_peers.py   quadfmu.simulate, the FMU's share, numpy, scipy, RotorPy, the sweeps
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench_batch import batch_throughput, core_step_ns, lane_rows  # noqa: E402
from bench_peers import (  # noqa: E402
    fmu_share,
    reference_rk4_10s,
    rotorpy_seconds,
    simulate_10s,
    solve_ivp_10s,
    sweep_rows,
)
from bench_timing import TARGETS, machine  # noqa: E402

from quadfmu.fmu import ensure_fmu  # noqa: E402

# ---- the table ---------------------------------------------------------------------------


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    parser.add_argument("--no-sweep", action="store_true", help="skip the sweep rows")
    parser.add_argument("--batch", action="store_true",
                        help="only the batch core rows (lanes against scalar) and the vector env")
    args = parser.parse_args(argv)
    r = 2 if args.quick else 5
    ensure_fmu()

    rows: list[tuple[str, str, str]] = []

    def row(what, value, target=""):
        rows.append((what, value, target))
        print(f"  {what:58s} {value:>16s}  {target}", file=sys.stderr)

    print(f"machine: {machine()}", file=sys.stderr)
    lane_rows(row, args.quick)
    if args.batch:
        return print_table(rows)
    ns = core_step_ns(200_000 if args.quick else 1_000_000, r)
    row("core: one RK4 step (batch library, 1 vehicle)", f"{ns:.0f} ns",
        f"= {1e9 / ns / 1e6:.1f} M steps/s")
    n_veh = 500 if args.quick else 2000
    one = batch_throughput(n_veh, 1.0, 1, r)
    all_cores = batch_throughput(n_veh, 1.0, 0, r)
    ok1 = "met" if one >= TARGETS["core_steps_per_s_1"] else "NOT MET"
    ok2 = "met" if all_cores >= TARGETS["core_steps_per_s_all"] else "NOT MET"
    row(f"batch: {n_veh} vehicles x 1 s at 1 ms, 1 thread", f"{one / 1e6:.2f} M veh-steps/s",
        f"target >= 2.5 M: {ok1}")
    row(f"batch: same, {os.cpu_count()} threads", f"{all_cores / 1e6:.2f} M veh-steps/s",
        f"target >= 5 M: {ok2}")

    sim = simulate_10s(r)
    row("quadfmu.simulate: 10 s at 1 ms (10,000 doSteps)", f"{sim * 1e3:.1f} ms",
        f"target < 100 ms: {'met' if sim < TARGETS['simulate_s'] else 'NOT MET'}")
    inside, floor = fmu_share(r)
    row("  of which inside the FMU's C code (same flight, batch path)",
        f"{inside * 1e3:.2f} ms", f"= {inside / sim * 100:.1f} % of simulate")
    row("  of which the bare fmi2DoStep + fmi2GetReal calls through ctypes",
        f"{floor * 1e3:.1f} ms", f"= {floor / sim * 100:.0f} % of simulate (the floor)")
    ref = reference_rk4_10s(1 if args.quick else 2)
    row("numpy reference model (RK4, same steps)", f"{ref * 1e3:.0f} ms",
        f"simulate is {ref / sim:.0f}x faster")
    ivp = solve_ivp_10s(1 if args.quick else 2)
    row("scipy solve_ivp (DOP853, rtol 1e-10, own steps) on eq. (24)", f"{ivp * 1e3:.0f} ms",
        f"{ivp / sim:.2f}x simulate's time (large steps: constant input)")
    ivp1 = solve_ivp_10s(1, max_step=1e-3, seconds=1.0 if args.quick else 10.0)
    row(f"scipy solve_ivp (DOP853), max_step 1 ms{' (1 s x 10)' if args.quick else ''}",
        f"{ivp1 * 1e3:.0f} ms", f"simulate is {ivp1 / sim:.0f}x faster")
    rp_seconds = 1.0 if args.quick else 10.0
    rp = rotorpy_seconds(rp_seconds, 1)
    if rp is None:
        row("RotorPy Multirotor, 10 s at 1 ms", "not installed", "pip install -e '.[bench]'")
    else:
        rp *= 10.0 / rp_seconds
        ratio = rp / sim
        row(f"RotorPy Multirotor, 10 s at 1 ms{' (1 s x 10)' if args.quick else ''}",
            f"{rp * 1e3:.0f} ms",
            f"simulate {ratio:.0f}x, batch {rp / inside:.0f}x faster; target >= 100x: "
            f"{'met' if ratio >= TARGETS['rotorpy_ratio'] else 'NOT MET'}")
    if not args.no_sweep:
        n_flights = 200 if args.quick else 1000
        embedded, dask = sweep_rows(n_flights)
        if embedded is None:
            row(f"sweep: {n_flights} flights", "not available", "")
        else:
            row(f"sweep: {n_flights} flights of 10 s at 10 ms, embedded", f"{embedded:.2f} s")
            row("sweep: same on a 2-worker local Dask cluster", f"{dask:.2f} s",
                "cluster started and warmed beforehand; scheduling and transfer included")

    return print_table(rows)


def print_table(rows) -> int:
    print()
    print(f"Measured on: {machine()}, load average {os.getloadavg()[0]:.1f} at the end"
          if hasattr(os, "getloadavg") else f"Measured on: {machine()}")
    print()
    print("| benchmark | result | note |")
    print("| --- | --- | --- |")
    for what, value, target in rows:
        print(f"| {what.strip()} | {value} | {target} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
