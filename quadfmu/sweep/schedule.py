"""Running a sweep: the chunks still to fly, flown here (embedded threads) or on a Dask
cluster, saved as they finish."""

from __future__ import annotations

import contextlib
import signal
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd
import pyarrow as pa

from quadfmu import fmu as fmu_module
from quadfmu.batch import OUTPUT_NAMES, ensure_library
from quadfmu.errors import OptionError
from quadfmu.sweep.chunk import _summary_frame, _trajectory_table, simulate_chunk
from quadfmu.sweep.errors import SchedulerError, SweepInterrupted, WorkerError
from quadfmu.sweep.plan import _Plan, _todo, default_chunk_size
from quadfmu.sweep.spec import SweepSpec, _int_option
from quadfmu.sweep.store import _Directory, read_trajectories


class ChunkDone(NamedTuple):
    """Passed to run_sweep's on_chunk after a chunk's files are written."""

    first: int  # first run of the chunk
    stop: int  # one past its last run
    done: int  # runs done so far, this chunk included
    total: int


@dataclass(frozen=True)
class SweepResult:
    """What run_sweep returns: the summary table and where the files are."""

    spec: SweepSpec
    summary: pd.DataFrame
    out: Path | None
    computed_runs: int  # flown by this call
    reused_runs: int  # found finished in `out`
    seconds: float
    _trajectories: pd.DataFrame | None = None

    def trajectories(self, runs: Iterable[int] | None = None) -> pd.DataFrame:
        """run, time and the recorded outputs (spec.record, or every output), for all runs
        or the given run ids."""
        if not self.spec.trajectories:
            raise OptionError("this sweep recorded no trajectories (trajectories=True)")
        if self.out is not None:
            return read_trajectories(self.out, runs)
        table = self._trajectories
        if runs is not None:
            table = table[table["run"].isin(list(runs))].reset_index(drop=True)
        return table


def run_sweep(
    spec: SweepSpec,
    out: str | Path | None = None,
    *,
    scheduler: str | None = None,
    chunk_size: int | None = None,
    threads: int = 0,
    progress: bool | None = None,
    csv: bool = False,
    overwrite: bool = False,
    on_chunk: Callable[[ChunkDone], object] | None = None,
    scheduler_timeout: float = 10.0,
) -> SweepResult:
    """Flies every run of `spec` and returns the summary table.

    out: a directory for the results (see the module docstring); a rerun into it resumes.
        None keeps everything in memory (no files, no resume).
    scheduler: a Dask scheduler address ("tcp://127.0.0.1:8786"); each chunk then runs on a
        worker, which loads quadfmu.batch itself. None: here, chunk after chunk.
    chunk_size: runs per chunk (default: `default_chunk_size`); changes no result.
    threads: threads per chunk when embedded (0: one per core); Dask chunks use one each,
        the workers' own threads give the parallelism.
    progress: a tqdm bar on stderr (None: only when stderr is a terminal).
    csv: write summary.csv beside summary.parquet.
    overwrite: discard what `out` holds (only the sweep's own files) and start afresh.
    on_chunk: called after each chunk's files are written; an exception raised from it
        stops the sweep (finished chunks stay saved).
    """
    if not isinstance(spec, SweepSpec):
        raise OptionError(f"spec must be a SweepSpec, got {type(spec).__name__}")
    started = time.perf_counter()
    plan = _Plan(spec)
    size = default_chunk_size(spec) if chunk_size is None else _int_option(
        "chunk_size", chunk_size, 1)
    if threads is None or isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise OptionError(f"threads = {threads!r} must be an integer >= 0 (0: every core)")
    directory = _Directory(Path(out), plan, overwrite=overwrite) if out is not None else None
    try:
        done = directory.done() if directory is not None else []
        sink = _Sink(plan, directory, reused=sum(b - a for a, b in done), progress=progress,
                     on_chunk=on_chunk)
        try:
            _fly(plan, _todo(done, plan.n_runs, size), sink, scheduler=scheduler,
                 threads=threads, timeout=scheduler_timeout)
        finally:
            sink.close()
        summary, trajectories = sink.tables(csv=csv)
        return SweepResult(spec=spec, summary=summary, out=sink.out,
                           computed_runs=plan.n_runs - sink.reused, reused_runs=sink.reused,
                           seconds=time.perf_counter() - started, _trajectories=trajectories)
    finally:
        if directory is not None:
            directory.close()


class _Sink:
    """Where finished chunks go: the directory's files, or memory when there is none. It
    counts the runs done, moves the progress bar and calls on_chunk."""

    def __init__(self, plan: _Plan, directory: _Directory | None, *, reused: int,
                 progress: bool | None, on_chunk: Callable[[ChunkDone], object] | None):
        from tqdm import tqdm

        self.plan = plan
        self.directory = directory
        self.out = directory.out if directory is not None else None
        self.reused = self.done = reused
        self.on_chunk = on_chunk
        self.frames: list[pd.DataFrame] = []
        self.trajectories: list[pa.Table] = []
        self.bar = tqdm(total=plan.n_runs, initial=reused, unit="run", desc="sweep",
                        file=sys.stderr, disable=None if progress is None else not progress,
                        dynamic_ncols=True)

    def save(self, first: int, stop: int, metrics: dict[str, np.ndarray]) -> None:
        spec = self.plan.spec
        summary = _summary_frame(self.plan.inputs(first, stop), metrics)
        table = None
        if spec.trajectories:
            table = _trajectory_table(first, metrics["trajectory"], spec.step,
                                      spec.trajectory_every, spec.record or OUTPUT_NAMES)
        if self.directory is not None:
            self.directory.save(first, stop, summary, table)
        else:
            self.frames.append(summary)
            if table is not None:
                self.trajectories.append(table)
        self.done += stop - first
        self.bar.update(stop - first)
        if self.on_chunk is not None:
            self.on_chunk(ChunkDone(first, stop, self.done, self.plan.n_runs))

    def close(self) -> None:
        self.bar.close()

    def tables(self, *, csv: bool) -> tuple[pd.DataFrame, pd.DataFrame | None]:
        """The whole summary (assembled in the directory, with its CSV if asked) and, for a
        sweep kept in memory that records them, the trajectories."""
        if self.directory is not None:
            return self.directory.assemble(csv=csv), None
        summary = pd.concat(self.frames, ignore_index=True).sort_values("run", ignore_index=True)
        if not self.plan.spec.trajectories:
            return summary, None
        trajectories = pa.concat_tables(self.trajectories).sort_by(
            [("run", "ascending"), ("time", "ascending")]).to_pandas()
        return summary, trajectories


def _fly(plan: _Plan, todo: list[tuple[int, int]], sink: _Sink, *, scheduler: str | None,
         threads: int, timeout: float) -> None:
    """Flies the chunks of todo, here one after another or on the Dask scheduler's workers,
    into sink; Ctrl-C or SIGTERM becomes SweepInterrupted, saying what is saved."""
    try:
        if scheduler is None:
            for first, stop in todo:
                sink.save(first, stop, simulate_chunk(plan.task(first, stop, threads=threads)))
        elif todo:
            # Workers on this machine share dist/: build it once here rather than in each of
            # them at the same time. Remote workers build their own.
            with contextlib.suppress(fmu_module.FMUBuildError):
                ensure_library()
            _run_on_dask(scheduler, plan, todo, sink.save, timeout=timeout)
    except KeyboardInterrupt as exc:
        raise SweepInterrupted(getattr(exc, "signum", signal.SIGINT), done=sink.done,
                               total=plan.n_runs, out=sink.out) from None


def _run_on_dask(address: str, plan: _Plan, todo: list[tuple[int, int]],
                 save: Callable[[int, int, dict], None], *, timeout: float) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise OptionError("scheduler given but dask.distributed is not installed: "
                          "pip install 'quadfmu[sweep]'") from None
    if not isinstance(address, str) or "://" not in address:
        raise OptionError(f"scheduler = {address!r} must be an address such as "
                          "tcp://127.0.0.1:8786")
    try:
        client = Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    futures: dict = {}
    try:
        # A bounded window of chunks in flight: memory stays flat on huge sweeps.
        window = max(4, 2 * sum(client.nthreads().values()))
        pending = iter(todo)

        def submit(chunk):
            future = client.submit(simulate_chunk, plan.task(*chunk, threads=1), pure=False)
            futures[future] = chunk
            return future

        queue = as_completed([submit(c) for _, c in zip(range(window), pending, strict=False)],
                             loop=client.loop)
        for future in queue:
            first, stop = futures.pop(future)
            try:
                metrics = future.result()
            except Exception as exc:
                raise WorkerError(f"runs {first}-{stop - 1} failed on a Dask worker: "
                                  f"{type(exc).__name__}: {exc} (every worker needs "
                                  "quadfmu[sweep] installed)") from exc
            following = next(pending, None)
            if following is not None:
                queue.add(submit(following))
            save(first, stop, metrics)
    finally:
        if futures:
            client.cancel(list(futures))
        client.close()

