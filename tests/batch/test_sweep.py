"""Sweeps: metrics against hand values, reproducible draws, files written atomically, resume
after an interruption, and the same table from a local Dask cluster as from the embedded run."""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from processes import interrupt, reaped

from quadfmu.batch import run_batch
from quadfmu.batch.library import interrupts_after_the_call
from quadfmu.errors import OptionError, ParameterValueError, RpmError, UnknownNameError
from quadfmu.model import parameters
from quadfmu.model.paper import CASES
from quadfmu.sweep import (
    SweepDirectoryError,
    SweepSpec,
    Vary,
    add_sweep_arguments,
    atomic_write,
    read_summary,
    run_sweep,
    run_sweep_command,
    spec_from_args,
)

ROOT = Path(__file__).resolve().parents[2]


def chunk_files(out: Path) -> list[Path]:
    return sorted((out / "chunks").glob("runs-*.parquet"))


def leftovers(out: Path) -> list[Path]:
    """Temporary files of atomic writes, anywhere under out."""
    return [p for p in out.rglob("*.tmp")]


def assert_same_table(a: pd.DataFrame, b: pd.DataFrame) -> None:
    # Same C code, same inputs per run: equal, not close.
    pd.testing.assert_frame_equal(a, b, check_exact=True)


# A small Monte Carlo used by the file and resume tests: 60 runs in 1 s flights.
SMALL = SweepSpec(vary=["m=5%", "Ixx=0.014:0.017"], samples=30, cases=[1, 2], stop_time=1.0,
                  box=0.05, seed=7)


# --------------------------------------------------------------------------- metrics


def test_hover_run_never_leaves_the_box_and_stays_level():
    s = run_sweep(SweepSpec(cases=[1], stop_time=3.0, box=1.0), progress=False).summary
    assert len(s) == 1
    row = s.iloc[0]
    assert row["t_exit"] == math.inf  # stayed inside to the end: inf, not NaN
    assert pd.isna(row["exit_side"])
    assert not row["failed"] and math.isnan(row["failed_time"])
    # The paper set hovers at 3760 rpm up to the rounding of b = m*g/(4*omega^2): after
    # 300 steps the drift stays far below a micrometre.
    for name in ("X_final", "Y_final", "Z_final"):
        assert abs(row[name]) < 1e-6
    assert row["max_tilt"] == 0.0 and row["max_abs_phi"] == 0.0


def test_case2_leaves_a_1m_box_in_minus_y_when_its_trajectory_does():
    s = run_sweep(SweepSpec(cases=[2], stop_time=4.0, box=1.0), progress=False).summary
    flight = run_batch(rpm=CASES[2], stop_time=4.0, step=0.01)
    k = int(np.argmax(np.abs(flight["Y"][0]) > 1.0))
    assert flight["Y"][0][k] < -1.0
    assert s["t_exit"][0] == flight.time[k]  # the first communication point outside
    assert s["exit_side"][0] == "-Y"

    # By hand: a constant roll acceleration alpha = b*l*(w4^2 - w2^2)/Ixx gives
    # phi = alpha*t^2/2 and, for small angles, Y'' = -g*phi, so Y = -g*alpha*t^4/24 reaches
    # -1 m at t = (24/(g*alpha))**0.25.
    p = parameters.load("paper").values()
    w = math.pi / 30
    alpha = p["b"] * p["l"] * ((3761 * w) ** 2 - (3759 * w) ** 2) / p["Ixx"]
    t_hand = (24 / (p["g"] * alpha)) ** 0.25
    # One communication step (t_exit is the first point past the crossing) plus 0.1 % of t:
    # phi reaches only 0.16 rad, where sin(phi) ~ phi costs < 0.5 % of Y, a quarter of that
    # in t (Y grows as t^4).
    assert t_hand <= s["t_exit"][0] <= t_hand + 0.01 + 1e-3 * t_hand


def test_max_tilt_is_the_angle_between_body_and_earth_z():
    # A tilted start at the hover speed: no torque, no rates, so the attitude holds.
    spec = SweepSpec(cases=[1], fixed={"phi0": 0.1, "theta0": 0.2}, stop_time=1.0)
    row = run_sweep(spec, progress=False).summary.iloc[0]
    tilt = math.acos(math.cos(0.1) * math.cos(0.2))  # R33 = cos(phi)*cos(theta), eq. (7)
    # Euler angles -> quaternion -> tilt rounds at a few ulp of 0.22 rad.
    assert row["max_tilt"] == pytest.approx(tilt, abs=1e-12)
    assert row["max_abs_phi"] == pytest.approx(0.1, abs=1e-12)
    assert row["max_abs_theta"] == pytest.approx(0.2, abs=1e-12)


def test_failed_run_is_flagged_and_has_no_exit_time():
    # A legal but absurd mass: the thrust acceleration overflows a double in the first step.
    spec = SweepSpec(vary=["m=1,1e-306"], rpm=[(1e5,) * 4], stop_time=3.0, step=1.0,
                     internal_step=1.0, box=1.0)
    s = run_sweep(spec, progress=False).summary
    ok, bad = s.iloc[0], s.iloc[1]
    assert not ok["failed"] and ok["exit_side"] == "+Z" and ok["t_exit"] == 1.0
    assert bad["failed"] and bad["failed_time"] == 0.0
    assert math.isnan(bad["t_exit"]) and pd.isna(bad["exit_side"])  # NaN: unknown, not inf
    assert pd.isna(s["case"]).all() and (s["n1"] == 1e5).all()


# --------------------------------------------------------------------------- draws


def draws(**changes) -> pd.DataFrame:
    base = dict(vary=["m=5%"], samples=40, stop_time=0.01, step=0.01)
    return run_sweep(SweepSpec(**{**base, **changes}), progress=False).summary


def test_same_seed_gives_the_same_draws_and_another_seed_does_not():
    a, b, c = draws(seed=3), draws(seed=3), draws(seed=4)
    np.testing.assert_array_equal(a["m"], b["m"])
    assert not np.any(a["m"].to_numpy() == c["m"].to_numpy())


def test_draws_of_one_input_do_not_depend_on_the_others():
    alone = draws(vary=["m=5%"], seed=1)
    together = draws(vary=["Ixx=0.014:0.017", "m=5%", "Z0=0:1"], seed=1)
    np.testing.assert_array_equal(alone["m"], together["m"])


def test_uniform_draws_stay_in_range_and_normal_draws_have_their_moments():
    s = draws(vary=["m=5%", "Ixx=0.014:0.017", "Z0=1~0.1", "d=~10%"], samples=4000)
    assert s["m"].between(0.95, 1.05).all() and s["Ixx"].between(0.014, 0.017).all()
    n = len(s)
    # Sample mean within 4 standard errors, sample sd within 10 % (its standard error is
    # sd/sqrt(2n) ~ 1.1 % here): false alarms are below 1e-4.
    assert abs(s["Z0"].mean() - 1.0) < 4 * 0.1 / math.sqrt(n)
    assert s["Z0"].std() == pytest.approx(0.1, rel=0.1)
    d = parameters.load("paper").values()["d"]
    assert abs(s["d"].mean() - d) < 4 * 0.1 * d / math.sqrt(n)
    assert s["d"].std() == pytest.approx(0.1 * d, rel=0.1)


def test_grid_flies_every_combination_once_for_every_case():
    spec = SweepSpec(vary=["m=5%", "Ixx=0.014:0.017", "Jtp=0,4e-5"], grid=3, cases=[1, 2],
                     stop_time=0.01)
    s = run_sweep(spec, progress=False).summary
    assert spec.n_runs == len(s) == 3 * 3 * 2 * 2
    assert not s.duplicated(["m", "Ixx", "Jtp", "case"]).any()
    np.testing.assert_array_equal(np.unique(s["m"]), np.linspace(0.95, 1.05, 3))
    np.testing.assert_array_equal(np.unique(s["Ixx"]), np.linspace(0.014, 0.017, 3))
    assert set(s["Jtp"]) == {0.0, 4e-5}
    # Draw-major: each grid point is flown for case 1 then case 2, the first input slowest.
    assert list(s["case"][:4]) == [1, 2, 1, 2]
    assert s["m"].is_monotonic_increasing


def test_vary_rules_round_trip_through_their_canonical_text():
    for text in ("m=5%", "m=-2%:5%", "Ixx=0.014:0.017", "m=~2%", "Z0=1~0.1", "Jtp=0,4e-05"):
        assert str(Vary.parse(text)) == text
        assert Vary.parse(str(Vary.parse(text))) == Vary.parse(text)


def test_spec_round_trips_through_its_dict_and_a_toml_file(tmp_path):
    spec = SweepSpec(vary=["m=5%", "phi0=~0.05"], samples=10, seed=2, cases=[2, 3],
                     rpm=[(3760, 3760, 3760, 3761)], fixed={"Jtp": 0.0, "Z0": 2.0},
                     box=(1.0, 1.0, 0.5), trajectories=True)
    assert SweepSpec.from_dict(spec.to_dict()) == spec
    path = tmp_path / "sweep.toml"
    path.write_text('vary = ["m=5%", "phi0=~0.05"]\nsamples = 10\nseed = 2\ncases = [2, 3]\n'
                    'rpm = [[3760, 3760, 3760, 3761]]\nbox = [1.0, 1.0, 0.5]\n'
                    'trajectories = true\n[fixed]\nJtp = 0.0\nZ0 = 2.0\n')
    assert SweepSpec.from_file(path) == spec
    path.write_text("sampels = 3\n")
    with pytest.raises(UnknownNameError, match="did you mean 'samples'"):
        SweepSpec.from_file(path)


@pytest.mark.parametrize("changes, error, match", [
    (dict(vary=["mass=5%"]), UnknownNameError, "unknown sweep input 'mass'"),
    (dict(vary=["Z=0:1"]), UnknownNameError, "did you mean 'Z0'"),
    (dict(vary=["m=abc"]), OptionError, r"vary 'm=abc': 'abc' is not a number"),
    (dict(vary=["m=5%:1"]), OptionError, "both ends"),
    (dict(vary=["m=2:1"]), OptionError, "'m=2:1': the range is empty"),
    (dict(vary=["m=1.2"]), OptionError, "--set m=1.2"),
    (dict(vary=["Z0=5%"]), OptionError, "'Z0=5%': a percentage of a zero base"),
    (dict(vary=["m=~80%"], samples=200), ParameterValueError, r"'m=~80%': draw \d+: .*> 0"),
    (dict(vary=["m=~2%"], samples=None, grid=3), OptionError, "'m=~2%': a normal .* no grid"),
    (dict(vary=["m=5%"], samples=None), OptionError, "needs samples"),
    (dict(cases=[7]), OptionError, "case 7 is not a Table 1 case"),
    (dict(rpm=["3760,3760"]), RpmError, "'3760,3760'.*four rotor speeds"),
    (dict(rpm=["3760,3760,3760,-1"]), RpmError, "-1 must be finite and in"),
    (dict(stop_time=1.005), OptionError, "stop_time = 1.005 s is not a whole number"),
    (dict(fixed={"Ixx": -1.0}), ParameterValueError, "Ixx = -1"),
    (dict(param_set="papr"), UnknownNameError, "did you mean 'paper'"),
])
def test_bad_input_raises_a_typed_error_naming_the_input(changes, error, match):
    with pytest.raises(error, match=match):
        run_sweep(SweepSpec(**{**dict(vary=["m=5%"], samples=5, stop_time=0.1), **changes}),
                  progress=False)


# --------------------------------------------------------------------------- files


def test_chunk_size_does_not_change_any_result():
    a = run_sweep(SMALL, chunk_size=7, progress=False).summary
    b = run_sweep(SMALL, chunk_size=60, threads=1, progress=False).summary
    assert_same_table(a, b)


def test_summary_round_trips_through_parquet_and_csv(tmp_path):
    memory = run_sweep(SMALL, progress=False).summary
    result = run_sweep(SMALL, tmp_path / "out", csv=True, progress=False)
    assert_same_table(read_summary(tmp_path / "out"), memory)
    assert_same_table(result.summary, memory)
    back = pd.read_csv(tmp_path / "out" / "summary.csv")  # pandas 3 reads floats exactly
    for name in ("m", "Ixx", "Y_final", "max_tilt", "t_exit"):
        np.testing.assert_array_equal(back[name], memory[name])  # inf and NaN included
    assert list(back.columns) == list(memory.columns)


def test_trajectories_are_kept_per_run_with_time(tmp_path):
    spec = SMALL.replace(trajectories=True, trajectory_every=10)
    result = run_sweep(spec, tmp_path / "out", progress=False)
    t = result.trajectories(runs=[3, 41])
    assert list(t["run"].unique()) == [3, 41]
    one = t[t["run"] == 41]
    # 1 s at 10 ms, every 10th point: 11 points, t = k*0.1 s.
    np.testing.assert_allclose(one["time"], np.arange(11) * 0.1, rtol=0, atol=1e-15)
    row = result.summary.iloc[41]
    assert one["X"].iloc[-1] == row["X_final"] and one["phi"].iloc[-1] == row["phi_final"]
    memory = run_sweep(spec, progress=False).trajectories()
    assert_same_table(result.trajectories(), memory)


def test_atomic_write_leaves_no_partial_file_when_the_writer_crashes(tmp_path):
    target = tmp_path / "table.parquet"

    def crash(tmp: Path):
        tmp.write_bytes(b"PAR1 half a file")
        raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        atomic_write(target, crash)
    assert not target.exists() and not leftovers(tmp_path)

    atomic_write(target, lambda tmp: tmp.write_bytes(b"old"))
    with pytest.raises(OSError):
        atomic_write(target, crash)
    assert target.read_bytes() == b"old" and not leftovers(tmp_path)


def test_crash_while_writing_a_chunk_keeps_the_finished_ones_and_resumes(tmp_path,
                                                                          monkeypatch):
    import pyarrow.parquet as pq

    write_table = pq.write_table
    calls = []

    def crash_on_third(table, where, *args, **kwargs):
        calls.append(where)
        if len(calls) == 3:
            Path(where).write_bytes(b"PAR1 half a chunk")
            raise OSError("disk full")
        return write_table(table, where, *args, **kwargs)

    out = tmp_path / "out"
    monkeypatch.setattr(pq, "write_table", crash_on_third)
    with pytest.raises(OSError, match="disk full"):
        run_sweep(SMALL, out, chunk_size=10, progress=False)
    monkeypatch.setattr(pq, "write_table", write_table)
    assert len(chunk_files(out)) == 2 and not leftovers(out)
    assert not (out / "summary.parquet").exists()

    result = run_sweep(SMALL, out, chunk_size=10, progress=False)
    assert (result.reused_runs, result.computed_runs) == (20, 40)
    assert_same_table(result.summary, run_sweep(SMALL, progress=False).summary)


def test_interrupted_sweep_resumes_without_flying_finished_chunks_again(tmp_path):
    out = tmp_path / "out"

    def stop_after_two(chunk):
        if chunk.done >= 20:
            raise RuntimeError("stopped by the test")

    with pytest.raises(RuntimeError, match="stopped by the test"):
        run_sweep(SMALL, out, chunk_size=10, on_chunk=stop_after_two, progress=False)
    finished = {p.name: p.stat().st_mtime_ns for p in chunk_files(out)}
    assert len(finished) == 2

    flown = []
    result = run_sweep(SMALL, out, chunk_size=10, on_chunk=lambda c: flown.append(c[:2]),
                       progress=False)
    assert flown == [(20, 30), (30, 40), (40, 50), (50, 60)]
    assert {p: (out / "chunks" / p).stat().st_mtime_ns for p in finished} == finished
    assert (result.reused_runs, result.computed_runs) == (20, 40)
    assert_same_table(result.summary, run_sweep(SMALL, progress=False).summary)

    again = run_sweep(SMALL, out, progress=False, on_chunk=lambda c: flown.append(c))
    assert again.computed_runs == 0 and len(flown) == 4  # finished: nothing flown


def test_resume_with_another_chunk_size_fills_only_the_gaps(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(RuntimeError):
        run_sweep(SMALL, out, chunk_size=25, progress=False,
                  on_chunk=lambda c: (_ for _ in ()).throw(RuntimeError("stop")))
    flown = []
    result = run_sweep(SMALL, out, chunk_size=8, progress=False,
                       on_chunk=lambda c: flown.append(c[:2]))
    assert flown[0] == (25, 32) and flown[-1] == (56, 60)
    assert_same_table(result.summary, run_sweep(SMALL, progress=False).summary)


def test_another_spec_in_the_same_directory_is_refused_naming_the_difference(tmp_path):
    out = tmp_path / "out"
    run_sweep(SMALL, out, progress=False)
    with pytest.raises(SweepDirectoryError, match="seed is 7 there and 8 here"):
        run_sweep(SMALL.replace(seed=8), out, progress=False)
    result = run_sweep(SMALL.replace(seed=8), out, overwrite=True, progress=False)
    assert result.computed_runs == 60

    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(SweepDirectoryError, match="not empty and holds no sweep"):
        run_sweep(SMALL, tmp_path / "other", progress=False)


def test_refusing_another_sweep_names_the_flag_that_overwrites_it(tmp_path):
    out = tmp_path / "out"
    run_sweep(SMALL, out, progress=False)
    named = r"replace it with --overwrite \(overwrite=True\)"
    with pytest.raises(SweepDirectoryError, match=named):
        run_sweep(SMALL.replace(seed=8), out, progress=False)


def test_a_sweep_leaves_no_lock_file_when_it_finishes_or_fails(tmp_path):
    out = tmp_path / "out"
    run_sweep(SMALL, out, progress=False)
    assert not (out / ".lock").exists()
    with pytest.raises(SweepDirectoryError):
        run_sweep(SMALL.replace(seed=8), out, progress=False)
    assert not (out / ".lock").exists()
    assert run_sweep(SMALL, out, progress=False).reused_runs == 60  # and it still resumes


def test_a_directory_in_use_by_another_sweep_is_refused(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    out = tmp_path / "out"
    out.mkdir()
    with open(out / ".lock", "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(SweepDirectoryError, match="in use by another running sweep"):
            run_sweep(SMALL, out, progress=False)


# 300 chunks of one run, some 5 s of work, most of it writing the chunks: the signal lands
# after 2, long before the end even on a busy machine (with 100 chunks of 3, 1.5 s, a run of
# the suite at load 7 once saw the sweep finish first).
SIGNAL_ARGS = ["--vary", "m=5%", "--samples", "300", "--case", "2", "--stop-time", "2",
               "--box", "1", "--chunk-size", "1", "--threads", "1", "--seed", "5"]


def cli_spec(args: list[str], out: Path) -> SweepSpec:
    parser = add_sweep_arguments(argparse.ArgumentParser())
    return spec_from_args(parser.parse_args([*args, "--out", str(out)]))


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_sweep_stopped_by_a_signal_resumes_from_its_chunks(tmp_path, signum):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.Popen([sys.executable, "-m", "quadfmu.sweep", *SIGNAL_ARGS, "--out",
                             str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    with reaped(proc):
        # A bound, not a wait: imports and the first chunks take seconds, more at load 20.
        deadline = time.monotonic() + 120
        while len(chunk_files(out)) < 2 and time.monotonic() < deadline \
                and proc.poll() is None:
            time.sleep(0.005)
        _, stderr = interrupt(proc, timeout=120, sig=signum)
    assert proc.returncode == 128 + signum, stderr
    assert "rerun the same sweep to resume" in stderr
    assert not (out / "summary.parquet").exists() and not leftovers(out)
    finished = {p.name: p.stat().st_mtime_ns for p in chunk_files(out)}
    assert 2 <= len(finished) < 300

    spec = cli_spec(SIGNAL_ARGS, out)
    flown = []
    result = run_sweep(spec, out, chunk_size=1, progress=False,
                       on_chunk=lambda c: flown.append(f"runs-{c.first:08d}-{c.stop:08d}.parquet"))
    assert not set(flown) & set(finished)
    assert len(flown) + len(finished) == 300
    assert {p: (out / "chunks" / p).stat().st_mtime_ns for p in finished} == finished
    assert_same_table(result.summary, run_sweep(spec, progress=False).summary)


# --------------------------------------------------------------------------- CLI


def test_cli_options_build_the_spec_and_write_the_table(tmp_path, capsys):
    spec_file = tmp_path / "sweep.toml"
    spec_file.write_text('vary = ["m=5%"]\nsamples = 6\ncases = [1, 2]\nstop_time = 0.5\n')
    parser = add_sweep_arguments(argparse.ArgumentParser(prog="quadfmu sweep"))
    assert "--vary" in parser.format_help()
    args = parser.parse_args(["--spec", str(spec_file), "--seed", "5", "--box", "1,1,0.5",
                              "--set", "Jtp=0", "--csv", "--no-progress",
                              "--out", str(tmp_path / "out")])
    spec = spec_from_args(args)
    assert (spec.samples, spec.seed, spec.cases, spec.box) == (6, 5, (1, 2), (1.0, 1.0, 0.5))
    assert spec.fixed == {"Jtp": 0.0} and str(spec.vary[0]) == "m=5%"
    assert run_sweep_command(args) == 0
    assert "12 runs (12 flown, 0 reused)" in capsys.readouterr().out
    assert len(pd.read_csv(tmp_path / "out" / "summary.csv")) == 12

    bad = parser.parse_args(["--vary", "m=5%", "--samples", "3", "--set", "Jtp",
                             "--out", str(tmp_path / "bad")])
    with pytest.raises(OptionError, match="--set 'Jtp': expected NAME=VALUE"):
        run_sweep_command(bad)


# --------------------------------------------------------------------------- Dask


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_group(proc: subprocess.Popen) -> None:
    """SIGTERM to the process group (a Dask worker nanny and its workers), bounded waits,
    SIGKILL if it does not go."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:  # the nanny's children too
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture
def dask_scheduler(tmp_path):
    """A real `dask scheduler` and two single-threaded `dask worker` processes on
    127.0.0.1, as a user would start them; yields the scheduler address."""
    distributed = pytest.importorskip("distributed")
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    logs = [open(tmp_path / name, "w") for name in ("scheduler.log", "workers.log")]
    procs = []
    try:
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port",
             str(port), "--no-dashboard", "--idle-timeout", "120s"],
            cwd=ROOT, env=env, stdout=logs[0], stderr=subprocess.STDOUT,
            start_new_session=True))
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", address, "--nworkers", "2",
             "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
             "--death-timeout", "60s"],
            cwd=ROOT, env=env, stdout=logs[1], stderr=subprocess.STDOUT,
            start_new_session=True))
        with distributed.Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for proc in reversed(procs):
            stop_group(proc)
        for log in logs:
            log.close()


def chunks_flown_by_workers(client, run) -> list[str]:
    """Calls run() and returns the workers that ran a simulate_chunk task meanwhile, one
    entry per task, from the scheduler's task stream."""
    from distributed import get_task_stream

    with get_task_stream(client) as stream:
        run()
    workers = set(client.scheduler_info()["workers"])
    flown = [r["worker"] for r in stream.data if "simulate_chunk" in str(r["key"])]
    assert set(flown) <= workers
    return flown


def test_dask_cluster_gives_the_same_tables_as_the_embedded_run(tmp_path, dask_scheduler):
    from distributed import Client

    spec = SMALL.replace(trajectories=True, trajectory_every=5)
    embedded = run_sweep(spec, tmp_path / "embedded", chunk_size=60, progress=False)
    results = []
    with Client(dask_scheduler, timeout=30, set_as_default=False) as client:
        # The cluster's workers fly the chunks, not this process: a sweep that ignored
        # the scheduler would still give equal tables, but no task would run there.
        flown = chunks_flown_by_workers(client, lambda: results.append(run_sweep(
            spec, tmp_path / "dask", scheduler=dask_scheduler, chunk_size=7, progress=False)))
        assert len(flown) == 9
        dask = results[0]
        assert dask.computed_runs == 60 and len(chunk_files(tmp_path / "dask")) == 9
        assert_same_table(dask.summary, embedded.summary)
        assert_same_table(dask.trajectories(), embedded.trajectories())

        # The CLI path, resumed: a finished Dask sweep reruns without flying anything.
        parser = add_sweep_arguments(argparse.ArgumentParser())
        args = parser.parse_args([*SIGNAL_ARGS[:4], "--stop-time", "0.5", "--no-progress",
                                  "--chunk-size", "10", "--scheduler", dask_scheduler,
                                  "--out", str(tmp_path / "cli")])
        flown = chunks_flown_by_workers(client, lambda: results.append(run_sweep_command(args)))
        assert results[-1] == 0 and len(flown) == 30  # 300 runs in chunks of 10
        flown = chunks_flown_by_workers(client, lambda: results.append(run_sweep(
            spec_from_args(args), tmp_path / "cli", scheduler=dask_scheduler, progress=False)))
        assert results[-1].computed_runs == 0 and flown == []


def test_a_signal_in_a_call_into_the_batch_library_reaches_its_handler_after_the_call():
    """In the call, numpy's argument checks run Python, where a handler's exception came out
    as ctypes' ArgumentError ("argument 9: SweepInterrupted"), a traceback instead of a
    stopped sweep: the signal waits for the call and then reaches the handler it was for."""
    got = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        with interrupts_after_the_call():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)  # Python runs handlers between bytecodes: here, were it not held
            assert got == []
        assert got == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)
