"""quadfmu sweep --record: the trajectories keep the outputs named, bit for bit those of a sweep
that keeps every output, embedded and on Dask, in memory bounded by the chunk, not the sweep."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_sweep import ROOT, SMALL, assert_same_table, dask_scheduler  # noqa: F401

from quadfmu.errors import OptionError, UnknownNameError
from quadfmu.sweep import SweepSpec, add_sweep_arguments, run_sweep, spec_from_args

RECORD = ("psi", "X", "U1", "qz")  # out of OUTPUT_NAMES' order, a drive output among them


def test_record_keeps_the_named_outputs_of_the_full_trajectories(tmp_path):
    full = run_sweep(SMALL.replace(trajectories=True, trajectory_every=5), tmp_path / "full",
                     chunk_size=13, progress=False)
    parser = add_sweep_arguments(argparse.ArgumentParser())
    args = parser.parse_args(["--spec", str(_spec_file(tmp_path)), "--record", ",".join(RECORD),
                              "--trajectory-every", "5", "--out", str(tmp_path / "some")])
    spec = spec_from_args(args)
    assert spec.trajectories and spec.record == RECORD
    some = run_sweep(spec, tmp_path / "some", chunk_size=13, progress=False)
    # The summary reads its own outputs whatever the trajectories keep: the same table.
    assert_same_table(some.summary, full.summary)
    kept = some.trajectories()
    assert list(kept.columns) == ["run", "time", *RECORD]
    assert_same_table(kept, full.trajectories()[["run", "time", *RECORD]])
    assert kept["U1"].abs().max() > 0 and kept["psi"].abs().max() > 0  # columns that move


def _spec_file(tmp_path: Path) -> Path:
    import json

    path = tmp_path / "spec.json"
    path.write_text(json.dumps(SMALL.to_dict()))
    return path


def test_record_on_dask_gives_the_embedded_tables(tmp_path, dask_scheduler):  # noqa: F811
    spec = SMALL.replace(trajectories=True, record=RECORD)
    embedded = run_sweep(spec, tmp_path / "embedded", chunk_size=60, progress=False)
    dask = run_sweep(spec, tmp_path / "dask", scheduler=dask_scheduler, chunk_size=7,
                     progress=False)
    assert_same_table(dask.summary, embedded.summary)
    assert_same_table(dask.trajectories(), embedded.trajectories())


@pytest.mark.parametrize("changes, error, words", [
    ({"record": "X,Zed", "trajectories": True}, UnknownNameError,
     "unknown output in record: 'Zed'"),
    ({"record": "X,X", "trajectories": True}, OptionError, "record: X is named twice"),
    ({"record": "X"}, OptionError, "it needs trajectories = true"),
    ({"record": 3, "trajectories": True}, OptionError, "record = 3 must be output names"),
])
def test_bad_record_is_named(changes, error, words):
    with pytest.raises(error) as info:
        SMALL.replace(**changes)
    assert words in str(info.value)


def test_a_spec_without_record_keeps_its_identity():
    # Sweeps started before --record existed resume: their spec's dict has no record key.
    assert "record" not in SMALL.to_dict()
    assert SweepSpec.from_dict(SMALL.replace(trajectories=True, record="X").to_dict()).record \
        == ("X",)


def _peak_rss_of_sweep(tmp_path: Path, samples: int) -> int:
    """The peak resident size (bytes) of a `quadfmu sweep` process recording six outputs of
    `samples` flights of 5 s at 10 ms (one RK4 step each: the memory, not the physics, is
    under test), in chunks of 100."""
    out = tmp_path / f"sweep-{samples}"
    code = ("import resource, sys; from quadfmu.sweep.cli import main; rc = main(sys.argv[1:]); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)")
    done = subprocess.run(
        [sys.executable, "-c", code, "--vary", "m=5%", "--samples", str(samples),
         "--stop-time", "5", "--internal-step", "0.01", "--record", "X,Y,Z,phi,theta,psi",
         "--chunk-size", "100",
         "--threads", "1", "--no-progress", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=600,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])})
    assert done.returncode == 0, done.stderr[-2000:]
    return int(done.stdout.split()[-1]) * 1024  # ru_maxrss is in KiB on Linux


@pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss in KiB is Linux's")
def test_a_sweep_recording_trajectories_is_bounded_by_its_chunk_not_its_size(tmp_path):
    """8 times the flights, the same chunks: the peak grows by far less than the trajectories
    written (1600 x 501 points x 6 outputs x 8 bytes = 38 MB), so they were not held. The
    bound, 20 MB, is half of that: what a process holding them all would exceed with room
    to spare, and some 5 times what a chunk takes (100 runs x 501 points x 9 outputs recorded
    x 8 bytes = 3.6 MB). The full-size check (10^5 flights of 10 s under 1 GB) is
    benchmarks/sweep_memory.py."""
    small = _peak_rss_of_sweep(tmp_path, 200)
    large = _peak_rss_of_sweep(tmp_path, 1600)
    assert large - small < 20e6, (small, large)
