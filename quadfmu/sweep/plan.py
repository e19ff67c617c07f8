"""Planning the runs of a spec: the draws, made once by the caller, the inputs of any chunk
of runs, and where the chunks are cut."""

from __future__ import annotations

import zlib

import numpy as np
import pandas as pd

from quadfmu.batch import OUTPUT_NAMES, PARAMETER_NAMES, parameter_defaults
from quadfmu.errors import ParameterValueError
from quadfmu.model import parameters as parameter_sets
from quadfmu.sweep.chunk import ChunkTask, recorded_outputs
from quadfmu.sweep.rules import INITIAL_INPUTS
from quadfmu.sweep.spec import SweepSpec

# Bumped whenever a metric's definition or the file layout changes: it is part of the spec
# hash, so an old directory is refused rather than resumed with rows computed differently.
FORMAT_VERSION = 1

# A chunk holds every record of its runs in memory (every one of OUTPUT_NAMES at every
# communication point) while its metrics are reduced; the default chunk size keeps that
# under this many bytes.
_CHUNK_MEMORY = 64 * 2**20


def _stream(seed: int, name: str) -> np.random.Generator:
    """The random stream of one input: the seed and the input's name, nothing else."""
    sequence = np.random.SeedSequence(seed, spawn_key=(zlib.crc32(name.encode()),))
    return np.random.Generator(np.random.PCG64(sequence))


class _Plan:
    """A spec resolved against its parameter set: the draws and the base values, and from
    them the inputs of any chunk of runs."""

    def __init__(self, spec: SweepSpec):
        self.spec = spec
        base_set = parameter_defaults(spec.param_set)
        self.base = {name: float(base_set[name]) for name in PARAMETER_NAMES}
        self.base.update({k: v for k, v in spec.fixed.items() if k in PARAMETER_NAMES})
        self.base.update({name: float(spec.fixed.get(name, 0.0)) for name in INITIAL_INPUTS})
        self.sets = spec.rpm_sets
        self.rpm = np.array([r for _, r in self.sets], dtype=float)
        self.draws = self._draw()
        self._check_draws()
        self.n_runs = spec.n_runs

    def _draw(self) -> dict[str, np.ndarray]:
        spec = self.spec
        if spec.samples is not None:
            return {v.name: v.draw(_stream(spec.seed, v.name), spec.samples, self.base[v.name])
                    for v in spec.vary}
        if not spec.vary:
            return {}
        axes = [v.grid(spec.grid or 0, self.base[v.name]) for v in spec.vary]
        mesh = np.meshgrid(*axes, indexing="ij")
        return {v.name: m.ravel() for v, m in zip(spec.vary, mesh, strict=True)}

    def _check_draws(self) -> None:
        for v in self.spec.vary:
            values = self.draws[v.name]
            bad = ~np.isfinite(values)
            if v.name in PARAMETER_NAMES and not bad.any():
                for i in (int(np.argmin(values)), int(np.argmax(values))):
                    try:
                        parameter_sets.check_parameter_value(v.name, values[i])
                    except ParameterValueError as exc:
                        raise ParameterValueError(f"vary {str(v)!r}: draw {i}: {exc}") from None
            if bad.any():
                i = int(np.argmax(bad))
                raise ParameterValueError(f"vary {str(v)!r}: draw {i} gives {v.name} = "
                                          f"{values[i]!r}, not a finite number")

    def identity(self) -> dict:
        """Everything the results depend on, as plain data: its hash guards a resume."""
        return {"format": FORMAT_VERSION, "spec": self.spec.to_dict(),
                "base": {name: self.base[name] for name in PARAMETER_NAMES}}

    def ids(self, first: int, stop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        runs = np.arange(first, stop, dtype=np.int64)
        return runs, runs // len(self.sets), runs % len(self.sets)

    def column(self, name: str, draw: np.ndarray) -> np.ndarray:
        if name in self.draws:
            return self.draws[name][draw]
        return np.full(len(draw), self.base[name])

    def task(self, first: int, stop: int, *, threads: int = 1) -> ChunkTask:
        _, draw, rpm_set = self.ids(first, stop)
        spec = self.spec
        return ChunkTask(
            first=first,
            params=np.column_stack([self.column(n, draw) for n in PARAMETER_NAMES]),
            initial=np.column_stack([self.column(n, draw) for n in INITIAL_INPUTS]),
            rpm=self.rpm[rpm_set],
            stop_time=spec.stop_time, step=spec.step, internal_step=spec.internal_step,
            formulation=spec.formulation, box=spec.box,
            trajectory_every=spec.trajectory_every if spec.trajectories else 0,
            threads=threads, trajectory_outputs=spec.record or OUTPUT_NAMES,
        )

    def inputs(self, first: int, stop: int) -> dict[str, object]:
        """The summary's input columns for runs first .. stop-1."""
        runs, draw, rpm_set = self.ids(first, stop)
        cases = [self.sets[s][0] for s in rpm_set]
        columns: dict[str, object] = {
            "run": runs, "draw": draw, "rpm_set": rpm_set,
            "case": pd.array(cases, dtype="Int64"),
        }
        for j in range(4):
            columns[f"n{j + 1}"] = self.rpm[rpm_set, j]
        for v in self.spec.vary:
            columns[v.name] = self.draws[v.name][draw]
        return columns



def default_chunk_size(spec: SweepSpec) -> int:
    """About 16 chunks per sweep (a progress bar that moves, work for every Dask worker, a
    small loss on interruption), at least 32 runs, at most what fits in 64 MiB of records."""
    recorded = recorded_outputs((spec.record or OUTPUT_NAMES) if spec.trajectories else ())
    per_run = (spec.n_steps + 1) * len(recorded) * 8
    cap = max(1, _CHUNK_MEMORY // per_run)
    target = max(-(-spec.n_runs // 16), min(spec.n_runs, 32))
    return max(1, min(cap, target))


def _todo(done: list[tuple[int, int]], n_runs: int, size: int) -> list[tuple[int, int]]:
    """The missing runs, cut at multiples of `size` so that a rerun with the same size
    finds the same chunk boundaries."""
    gaps, at = [], 0
    for first, stop in done:
        if first > at:
            gaps.append((at, first))
        at = max(at, stop)
    if at < n_runs:
        gaps.append((at, n_runs))
    chunks = []
    for a, b in gaps:
        edges = [a, *range((a // size + 1) * size, b, size), b]
        chunks += list(zip(edges[:-1], edges[1:], strict=True))
    return chunks

