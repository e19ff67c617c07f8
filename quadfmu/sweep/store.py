"""The output directory of a sweep: its manifest, its lock, its chunk files, each written
atomically; reading a finished directory back."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import time
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import quadfmu
from quadfmu import fmu as fmu_module
from quadfmu.batch import OUTPUT_NAMES, ensure_library
from quadfmu.files import atomic_write
from quadfmu.sweep.errors import SweepDirectoryError
from quadfmu.sweep.plan import _Plan

# The C sources whose change changes results (and the table the batch layout is generated
# from); their hash guards a resume.
_MODEL_SOURCES = ("core/quad_model.c", "core/quad_model.h", "core/quad_physics.h",
                  "batch/quad_batch.c", "batch/quad_scalar.c", "Quadcopter/model.toml")

LOCK_FILE = ".lock"

_CHUNK_FILE = re.compile(r"^runs-(\d{8,})-(\d{8,})\.parquet$")


def _write_parquet(path: Path, table: pa.Table, metadata: Mapping[bytes, bytes] | None = None
                   ) -> Path:
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
    return atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def model_sources_hash() -> str:
    """sha256 over the C sources of the batch library (or the library itself when no
    sources are at hand): the results of a resumed sweep must come from the same code."""
    digest = hashlib.sha256()
    sources = [fmu_module.FMU_SRC / name for name in _MODEL_SOURCES]
    if all(p.is_file() for p in sources):
        for p in sources:
            digest.update(p.name.encode() + b"\0" + p.read_bytes() + b"\0")
    else:  # pragma: no cover - an installation without sources
        digest.update(Path(ensure_library()).read_bytes())
    return digest.hexdigest()


def _hash(data) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _differences(old, new, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            name = f"{prefix}{key}"
            if key not in old or key not in new:
                out.append(f"{name} is {'missing' if key not in old else old[key]!r} there "
                           f"and {'missing' if key not in new else new[key]!r} here")
            elif old[key] != new[key]:
                out.extend(_differences(old[key], new[key], f"{name}."))
        return out
    if old != new:
        return [f"{prefix.rstrip('.')} is {old!r} there and {new!r} here"]
    return []


class _Directory:
    """An output directory: its manifest, its lock, its chunk files."""

    MANIFEST = "manifest.json"

    def __init__(self, out: Path, plan: _Plan, *, overwrite: bool):
        self.out = out
        self.plan = plan
        self.chunks = out / "chunks"
        self.trajectories = out / "trajectories"
        out.mkdir(parents=True, exist_ok=True)
        self._lock = self._acquire()
        try:
            if overwrite:
                self._remove_own_files()
            self._check_or_write_manifest()
            self.chunks.mkdir(exist_ok=True)
            if plan.spec.trajectories:
                self.trajectories.mkdir(exist_ok=True)
            self._remove_stale_temporaries()
        except BaseException:
            self.close()
            raise

    def _acquire(self):
        """The directory's .lock, created and locked; close() removes it again."""
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no lock, documented
            return None
        path = self.out / LOCK_FILE
        while True:
            handle = open(path, "a")  # noqa: SIM115 - held until close()
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                raise SweepDirectoryError(
                    f"{self.out} is in use by another running sweep") from None
            # The sweep that held it may have removed the file between our open and our
            # lock: then this lock is on a file no other sweep will find; take a fresh one.
            try:
                if os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino:
                    return handle
            except FileNotFoundError:
                pass
            handle.close()

    def close(self) -> None:
        """Removes the lock file (while still holding the lock, so that no other sweep has
        it) and releases the lock: a finished sweep leaves no .lock behind."""
        if self._lock is not None:
            with contextlib.suppress(FileNotFoundError):
                (self.out / LOCK_FILE).unlink()
            self._lock.close()
            self._lock = None

    def _own_files(self) -> list[Path]:
        files = [self.out / self.MANIFEST, self.out / "summary.parquet",
                 self.out / "summary.csv"]
        for folder in (self.chunks, self.trajectories):
            if folder.is_dir():
                files += [p for p in folder.iterdir() if _CHUNK_FILE.match(p.name)
                          or p.name.endswith(".tmp")]
        return [p for p in files if p.is_file()]

    def _remove_own_files(self) -> None:
        for p in self._own_files():
            p.unlink()
        for folder in (self.chunks, self.trajectories):
            with contextlib.suppress(OSError):  # missing, or not empty: kept
                folder.rmdir()

    def _remove_stale_temporaries(self) -> None:
        for folder in (self.out, self.chunks, self.trajectories):
            if folder.is_dir():
                for p in folder.glob(".*.tmp"):
                    p.unlink()

    def _check_or_write_manifest(self) -> None:
        path = self.out / self.MANIFEST
        identity = self.plan.identity()
        spec_hash = _hash(identity)
        model = model_sources_hash()
        if path.is_file():
            try:
                manifest = json.loads(path.read_text())
                old_identity, old_hash = manifest["identity"], manifest["spec_hash"]
                old_model = manifest["model_sources"]
            except (ValueError, KeyError, TypeError):
                raise SweepDirectoryError(f"{path} is not a quadfmu sweep manifest; choose "
                                          "another output directory") from None
            if old_hash != spec_hash:
                diff = _differences(old_identity, identity)
                detail = "; ".join(diff[:3]) if diff else "the spec hash differs"
                raise SweepDirectoryError(
                    f"{self.out} holds a different sweep ({detail}); rerun with its spec to "
                    "resume it, choose another output directory, or replace it with "
                    "--overwrite (overwrite=True)")
            if old_model != model:
                raise SweepDirectoryError(
                    f"{self.out} was computed with other model C sources (fmu_src/ changed "
                    "since); its runs would not match new ones: choose another output "
                    "directory or replace it with --overwrite (overwrite=True)")
            return
        others = [p.name for p in self.out.iterdir() if p.name != LOCK_FILE]
        if others:
            raise SweepDirectoryError(
                f"{self.out} is not empty and holds no sweep (no {self.MANIFEST}; found "
                f"{', '.join(sorted(others)[:3])}); choose a new or empty directory")
        manifest = {
            "tool": "quadfmu.sweep",
            "quadfmu_version": quadfmu.__version__,
            "spec_hash": spec_hash,
            "model_sources": model,
            "n_runs": self.plan.n_runs,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "identity": identity,
        }
        atomic_write(path, lambda tmp: tmp.write_text(json.dumps(manifest, indent=2) + "\n"))

    @staticmethod
    def _name(first: int, stop: int) -> str:
        return f"runs-{first:08d}-{stop:08d}.parquet"

    def done(self) -> list[tuple[int, int]]:
        """The run ranges [first, stop) whose chunk files are complete."""
        ranges = []
        for p in sorted(self.chunks.iterdir()):
            match = _CHUNK_FILE.match(p.name)
            if not match:
                continue
            first, stop = int(match[1]), int(match[2])
            try:
                rows = pq.read_metadata(p).num_rows
            except (OSError, pa.ArrowException):
                rows = -1
            wanted = not self.plan.spec.trajectories or (self.trajectories / p.name).is_file()
            if rows != stop - first or not 0 <= first < stop <= self.plan.n_runs or not wanted:
                p.unlink()  # unreadable or orphaned: fly these runs again
                continue
            ranges.append((first, stop))
        if self.trajectories.is_dir():
            finished = {self._name(a, b) for a, b in ranges}
            for p in self.trajectories.iterdir():
                if _CHUNK_FILE.match(p.name) and p.name not in finished:
                    p.unlink()  # its chunk never finished: written again with it
        ranges.sort()
        for (_, a_stop), (b_first, _) in zip(ranges, ranges[1:], strict=False):
            if b_first < a_stop:
                raise SweepDirectoryError(f"{self.chunks} holds overlapping chunk files; "
                                          "it was not written by one sweep")
        return ranges

    def save(self, first: int, stop: int, summary: pd.DataFrame, trajectory: pa.Table | None
             ) -> None:
        name = self._name(first, stop)
        # Trajectories first: a chunk counts as done once its summary file is there.
        if trajectory is not None:
            _write_parquet(self.trajectories / name, trajectory)
        _write_parquet(self.chunks / name, pa.Table.from_pandas(summary, preserve_index=False))

    def assemble(self, *, csv: bool) -> pd.DataFrame:
        files = sorted(p for p in self.chunks.iterdir() if _CHUNK_FILE.match(p.name))
        table = pa.concat_tables([pq.read_table(p) for p in files]).sort_by("run")
        runs = table.column("run").to_numpy()
        if not np.array_equal(runs, np.arange(self.plan.n_runs)):
            raise SweepDirectoryError(f"{self.chunks} does not hold every run exactly once")
        meta = {b"quadfmu.sweep": json.dumps(self.plan.identity()).encode()}
        _write_parquet(self.out / "summary.parquet", table, meta)
        summary = table.to_pandas()
        if csv:
            atomic_write(self.out / "summary.csv", lambda tmp: summary.to_csv(tmp, index=False))
        return summary


def read_summary(out: str | Path) -> pd.DataFrame:
    """The summary table of a finished sweep directory."""
    return pd.read_parquet(Path(out) / "summary.parquet")


def read_trajectories(out: str | Path, runs: Iterable[int] | None = None) -> pd.DataFrame:
    """Trajectories of a sweep directory (all, or the given run ids): columns run, time
    (s, from the start of the run) and every FMU output, ordered by run and time."""
    folder = Path(out) / "trajectories"
    if not folder.is_dir():
        raise SweepDirectoryError(f"{out} holds no trajectories (run the sweep with "
                                  "trajectories=True, --trajectories)")
    wanted = None if runs is None else sorted({int(r) for r in runs})
    tables = []
    for p in sorted(folder.iterdir()):
        match = _CHUNK_FILE.match(p.name)
        if not match:
            continue
        first, stop = int(match[1]), int(match[2])
        if wanted is not None:
            inside = [r for r in wanted if first <= r < stop]
            if not inside:
                continue
            tables.append(pq.read_table(p, filters=[("run", "in", inside)]))
        else:
            tables.append(pq.read_table(p))
    if not tables:
        columns = {"run": pa.array([], pa.int64()), "time": pa.array([], pa.float64())}
        columns.update({n: pa.array([], pa.float64()) for n in OUTPUT_NAMES})
        return pa.table(columns).to_pandas()
    return pa.concat_tables(tables).to_pandas()
