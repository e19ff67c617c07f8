"""Flying one chunk of runs and reducing it to the summary metrics (and trajectories): what
a Dask worker runs."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa

from quadfmu.batch import INITIAL_NAMES, OUTPUT_NAMES, PARAMETER_NAMES, run_batch

POSE = ("X", "Y", "Z", "phi", "theta", "psi")
# What summarize reads at every communication point: run_batch records these and the
# trajectories' outputs, no others.
SUMMARY_OUTPUTS = ("X", "Y", "Z", "phi", "theta", "qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class ChunkTask:
    """The inputs of one chunk of runs, complete: a Dask worker needs nothing else (the
    draws were made by the caller)."""

    first: int
    params: np.ndarray  # (n, len(PARAMETER_NAMES)) in PARAMETER_NAMES order
    initial: np.ndarray  # (n, 12) in INITIAL_NAMES order
    rpm: np.ndarray  # (n, 4)
    stop_time: float
    step: float
    internal_step: float
    formulation: int
    box: tuple[float, float, float] | None
    trajectory_every: int  # 0: no trajectories
    threads: int = 1
    trajectory_outputs: tuple[str, ...] = OUTPUT_NAMES  # the trajectories' columns, in order

    @property
    def count(self) -> int:
        return self.params.shape[0]


def simulate_chunk(task: ChunkTask) -> dict[str, np.ndarray]:
    """Flies one chunk through quadfmu.batch and reduces it to metrics (and, when asked,
    trajectories): the function each Dask worker runs. Each run's result depends on that
    run's inputs only, so how runs are grouped into chunks changes nothing."""
    result = run_batch(
        rpm=task.rpm, stop_time=task.stop_time, step=task.step,
        params={name: task.params[:, j] for j, name in enumerate(PARAMETER_NAMES)},
        initial={name: task.initial[:, j] for j, name in enumerate(INITIAL_NAMES)},
        formulation=task.formulation, internal_step=task.internal_step, record_every=1,
        record=recorded_outputs(task.trajectory_outputs if task.trajectory_every else ()),
        threads=task.threads,
    )
    out = summarize(result, start=task.initial[:, :3], box=task.box, step=task.step)
    if task.trajectory_every:
        columns = [result.recorded.index(name) for name in task.trajectory_outputs]
        out["trajectory"] = np.ascontiguousarray(
            result.records[:, ::task.trajectory_every][:, :, columns])
    return out


def recorded_outputs(trajectory_outputs) -> tuple[str, ...]:
    """The outputs a chunk records at every point: the summary's and the trajectories', in
    OUTPUT_NAMES order."""
    wanted = set(SUMMARY_OUTPUTS) | set(trajectory_outputs)
    return tuple(name for name in OUTPUT_NAMES if name in wanted)


def summarize(result, *, start: np.ndarray, box: Sequence[float] | None,
              step: float) -> dict[str, np.ndarray]:
    """The summary metrics of a BatchResult recorded at every communication point (see the
    module docstring for their definitions); `start` is (n, 3), X0 Y0 Z0 of each run."""
    rec = result.records
    col = {name: j for j, name in enumerate(result.recorded)}
    out: dict[str, np.ndarray] = {}
    for name in POSE:
        out[f"{name}_final"] = result.final_value(name).copy()
    out["max_abs_phi"] = np.max(np.abs(rec[:, :, col["phi"]]), axis=1)
    out["max_abs_theta"] = np.max(np.abs(rec[:, :, col["theta"]]), axis=1)
    qw, qx, qy, qz = (rec[:, :, col[n]] for n in ("qw", "qx", "qy", "qz"))
    # tilt = 2·asin(sqrt(s)) with s = (qx² + qy²)/|q|² rises with s, so the largest tilt is
    # that of the largest s; asin per run keeps the value independent of array lengths.
    s = np.max((qx * qx + qy * qy) / (qw * qw + qx * qx + qy * qy + qz * qz), axis=1)
    out["max_tilt"] = np.array([2.0 * math.asin(math.sqrt(min(v, 1.0))) for v in s])
    failed = result.failed_step >= 0
    if box is not None:
        half = np.asarray(box, dtype=float)
        offset = rec[:, :, [col["X"], col["Y"], col["Z"]]] - start[:, None, :]
        outside = np.abs(offset) > half  # (n, records, 3)
        out_any = outside.any(axis=2)
        left = out_any.any(axis=1)
        k = np.argmax(out_any, axis=1)
        rows = np.arange(rec.shape[0])
        # The face crossed: of the axes outside at that point, the one furthest out.
        ratio = np.where(outside[rows, k], np.abs(offset[rows, k]) / half, -np.inf)
        axis = np.argmax(ratio, axis=1)
        sign = np.sign(offset[rows, k, axis])
        never = np.where(failed, np.nan, np.inf)
        out["t_exit"] = np.where(left, result.time[k], never)
        out["exit_side"] = pd.array(
            [("+" if sg > 0 else "-") + "XYZ"[a] if lf else None
             for lf, a, sg in zip(left, axis, sign, strict=True)], dtype="str")
    out["failed"] = failed
    out["failed_time"] = np.where(failed, result.failed_step * step, np.nan)
    return out


def _summary_frame(inputs: Mapping[str, object], metrics: Mapping[str, np.ndarray]
                   ) -> pd.DataFrame:
    columns = dict(inputs)
    columns.update({k: v for k, v in metrics.items() if k != "trajectory"})
    return pd.DataFrame(columns)


def _trajectory_table(first: int, records: np.ndarray, step: float, every: int,
                      names: Sequence[str] = OUTPUT_NAMES) -> pa.Table:
    """records (runs, points, len(names)) as a table: run, time, then the outputs `names`."""
    n, count, _ = records.shape
    flat = records.reshape(n * count, len(names))
    columns = {
        "run": pa.array(np.repeat(np.arange(first, first + n, dtype=np.int64), count)),
        "time": pa.array(np.tile(np.arange(count) * (every * step), n)),
    }
    for j, name in enumerate(names):
        columns[name] = pa.array(np.ascontiguousarray(flat[:, j]))
    return pa.table(columns)

