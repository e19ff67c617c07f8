"""How long a 1000-flight Monte Carlo sweep takes, embedded and on a two-worker Dask cluster.

    python benchmarks/sweep_bench.py                 # both rows, 1000 flights
    python benchmarks/sweep_bench.py --flights 200   # a smaller sweep

benchmarks/run.py calls `time_sweep` for its table. A flight is 10 s at a 10 ms
communication step (1 ms RK4 sub-steps, 10,000 per flight), Table 1 case 2 with the mass
drawn within ±5 % and Ixx in [0.014, 0.017]; the summary is written to Parquet in a
temporary directory exactly as `quadfmu sweep` writes it.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from quadfmu.sweep import SweepSpec, run_sweep  # noqa: E402


def bench_spec(n_flights: int) -> SweepSpec:
    return SweepSpec(vary=["m=5%", "Ixx=0.014:0.017"], samples=n_flights, cases=[2],
                     stop_time=10.0, step=0.01, box=1.0, seed=0)


def _warm_worker() -> None:
    """Imports the sweep module and loads the batch library in a worker process."""
    import quadfmu.sweep  # noqa: F401 - what a chunk task imports first
    from quadfmu.batch import run_batch

    run_batch(rpm=[3760.0] * 4, stop_time=0.01, step=0.01)


def _timed(spec: SweepSpec, scheduler: str | None) -> float:
    with tempfile.TemporaryDirectory(prefix="quadfmu-sweep-bench-") as tmp:
        started = time.perf_counter()
        run_sweep(spec, Path(tmp) / "out", scheduler=scheduler, progress=False)
        return time.perf_counter() - started


def time_sweep(n_flights: int = 1000, scheduler: str | None = None) -> float:
    """Wall seconds of one `run_sweep` of n_flights flights, files written included.

    scheduler: None flies the chunks here, on every core (the embedded default); "local"
        starts a LocalCluster of two single-threaded worker processes on 127.0.0.1 and stops
        it afterwards; any other value is the address of a running scheduler.
    Cluster start-up and each process's first import of quadfmu are not timed (a warm-up
    sweep here, one call per worker there): the row compares running sweeps, not start-up.
    """
    spec = bench_spec(n_flights)
    warm = bench_spec(4).replace(stop_time=0.1)
    if scheduler is None:
        _timed(warm, None)
        return _timed(spec, None)
    if scheduler != "local":
        _warm(scheduler)
        return _timed(spec, scheduler)
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        _warm(cluster.scheduler_address)
        return _timed(spec, cluster.scheduler_address)


def _warm(address: str) -> None:
    from distributed import Client

    with Client(address, timeout=30, set_as_default=False) as client:
        client.wait_for_workers(1, timeout=60)
        client.run(_warm_worker)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    parser.add_argument("--flights", type=int, default=1000, help="flights per sweep (1000)")
    parser.add_argument("--scheduler", help="time only this running scheduler's cluster")
    args = parser.parse_args(argv)
    if args.scheduler:
        rows = [(f"Dask at {args.scheduler}", time_sweep(args.flights, args.scheduler))]
    else:
        rows = [("embedded (batch path, every core)", time_sweep(args.flights)),
                ("local Dask cluster, 2 workers x 1 thread", time_sweep(args.flights, "local"))]
    steps = args.flights * 10_000
    for what, seconds in rows:
        print(f"{args.flights} flights of 10 s at 10 ms, {what}: {seconds:.2f} s "
              f"({steps / seconds / 1e6:.1f} M RK4 steps/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
