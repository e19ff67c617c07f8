"""The batch core's rows of benchmarks/run.py: the scalar path against the lanes of each
instruction set, two threads against two processes, recording against not recording, and
the vector env against the raw core, each set side by side in one run."""

from __future__ import annotations

import os

import numpy as np
from bench_euler import euler_rows
from bench_flops import flop_rows
from bench_timing import TARGETS, ProcessPair, best_of, ratio, shortest, side_by_side

from quadfmu.batch import OUTPUT_NAMES, run_batch


def core_step_ns(n_steps: int, repeats: int) -> float:
    """ns per RK4 step: one vehicle, internal step = communication step, nothing recorded."""
    stop = n_steps * 1e-3
    dt = best_of(lambda: run_batch(rpm=[3759, 3761, 3762, 3758], stop_time=stop, step=1e-3,
                                   internal_step=1e-3, record_every=0), repeats)
    return dt / n_steps * 1e9


def batch_throughput(n_vehicles: int, seconds: float, threads: int, repeats: int,
                     isa: str | None = None) -> float:
    """Vehicle-steps (RK4 steps) per second over n_vehicles x seconds at 1 ms."""
    rng = np.random.default_rng(0)
    rpm = 3760 + rng.uniform(-5, 5, size=(n_vehicles, 4))
    dt = best_of(lambda: run_batch(rpm=rpm, stop_time=seconds, step=1e-3, record_every=0,
                                   threads=threads, isa=isa), repeats)
    return n_vehicles * round(seconds / 1e-3) / dt


def lane_rows(row, quick: bool) -> None:
    """The scalar path, the baseline lanes and the widest lanes on one thread, in the body frame
    (eq. 24, run_batch's default) and the hybrid frame (eq. 27, the issue's prototype), the
    widest on two threads and two processes of one thread each started together (what two
    threads could give here), side by side; then the vector env against the raw core in the
    same run."""
    from quadfmu.batch import available_isas

    isas = [name for name, runs in available_isas() if runs]
    widest = isas[-1].split()[0]
    n_veh, seconds, repeats = (1024, 0.25, 3) if quick else (4096, 0.5, 9)
    rng = np.random.default_rng(0)
    rpm = 3760 + rng.uniform(-5, 5, size=(n_veh, 4))

    def kwargs(isa, formulation=1, part=slice(None)):
        return dict(rpm=rpm[part], stop_time=seconds, step=1e-3, record_every=0, isa=isa,
                    formulation=formulation)

    def fly(isa, threads=1, formulation=1):
        return lambda: run_batch(**kwargs(isa, formulation), threads=threads)

    runs = {"scalar": fly("scalar"), "baseline": fly("baseline"), widest: fly(widest),
            "baseline hybrid": fly("baseline", formulation=2),
            f"{widest} hybrid": fly(widest, formulation=2), "two": fly(widest, threads=2)}
    pair = ProcessPair([kwargs(widest, part=slice(0, n_veh // 2)),
                        kwargs(widest, part=slice(n_veh // 2, None))])
    try:
        runs["processes"] = pair
        times = side_by_side(runs, repeats)
    finally:
        pair.close()
    steps = n_veh * round(seconds / 1e-3)
    rate = {k: steps / v for k, v in shortest(times).items()}
    row(f"batch paths ran: widest here {isas[-1]}", "", f"compiled: {', '.join(isas)}")
    row(f"batch scalar path: {n_veh} vehicles x {seconds:g} s at 1 ms, 1 thread",
        f"{rate['scalar'] / 1e6:.1f} M veh-steps/s", "one vehicle at a time (before lanes)")
    for frame, suffix in (("body frame", ""), ("hybrid frame", " hybrid")):
        base, wide = rate["baseline" + suffix], rate[widest + suffix]
        ok = "met" if base >= TARGETS["lanes_baseline"] else "NOT MET"
        row(f"batch lanes, baseline x86-64 (SSE2), 1 thread, {frame}",
            f"{base / 1e6:.1f} M veh-steps/s",
            f"{base / rate['scalar']:.1f}x scalar; target >= 30 M quiet: {ok}")
        ok = "met" if wide >= TARGETS["lanes_widest"] else "NOT MET"
        row(f"batch lanes, {widest}, 1 thread, {frame}", f"{wide / 1e6:.1f} M veh-steps/s",
            f"{wide / rate['scalar']:.1f}x scalar; target >= 45 M quiet: {ok}")
    ceiling = ratio(times, widest, "processes")
    row(f"two processes of 1 thread, {widest}, started together, each half the vehicles",
        f"{rate['processes'] / 1e6:.1f} M veh-steps/s",
        f"{ceiling:.2f}x one thread (of the best times {rate['processes'] / rate[widest]:.2f}x): "
        "what two threads could give here")
    two = ratio(times, widest, "two")
    ok = "met" if two >= TARGETS["lanes_two_threads_ratio"] else "NOT MET"
    row(f"batch lanes, {widest}, 2 threads, body frame", f"{rate['two'] / 1e6:.1f} M veh-steps/s",
        f"{two:.2f}x one thread (median of {repeats} side-by-side ratios; of the best times "
        f"{rate['two'] / rate[widest]:.2f}x), {two / ceiling:.2f} of two processes'; "
        f"target >= 1.8x quiet: {ok}")
    unrecorded_ns = record_rows(row, quick, widest)
    flop_rows(row, widest, rate[widest])
    euler_rows(row, quick, widest, unrecorded_ns)
    vector_env_row(row, quick, widest)


def record_rows(row, quick: bool, widest: str) -> float:
    """4096 vehicles x 500 steps at 1 ms (one RK4 step each) unrecorded, recording the six
    pose outputs every step (as float64 and as float32) and recording every output, side by
    side; the records go into buffers made once and reused (run_batch's out=), as a Monte
    Carlo loop would. Returns the unrecorded run's ns a vehicle-step."""
    n_veh, seconds, repeats = (1024, 0.25, 3) if quick else (4096, 0.5, 7)
    rng = np.random.default_rng(0)
    rpm = 3760 + rng.uniform(-5, 5, size=(n_veh, 4))
    common = dict(rpm=rpm, stop_time=seconds, step=1e-3, isa=widest,
                  initial={"phi": 0.05, "psi": 0.3})
    pose = ["X", "Y", "Z", "phi", "theta", "psi"]
    n_records = round(seconds / 1e-3) + 1
    pose_out = np.empty((n_veh, n_records, len(pose)))
    pose_single = np.empty((n_veh, n_records, len(pose)), np.float32)
    all_out = np.empty((n_veh, n_records, len(OUTPUT_NAMES)))
    runs = {"unrecorded": lambda: run_batch(**common, record_every=0),
            "pose": lambda: run_batch(**common, record=pose, out=pose_out),
            "pose float32": lambda: run_batch(**common, record=pose, out=pose_single,
                                              dtype="float32"),
            "all": lambda: run_batch(**common, out=all_out),
            # The same bytes written with nothing computed: the floor the memory's store
            # bandwidth sets under recording every output.
            "stores": lambda: all_out.fill(1.0)}
    for fly in runs.values():  # the buffers' pages faulted in once, before any timing
        fly()
    times = side_by_side(runs, repeats)
    best = shortest(times)
    steps = round(seconds / 1e-3)
    load = f"load {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    row(f"record: {n_veh} vehicles x {steps} steps, {widest}, unrecorded",
        f"{best['unrecorded'] * 1e3:.1f} ms", load)
    for name, label, target in (("pose", "the six pose outputs", 1.5),
                                ("pose float32", "the six pose outputs as float32", 1.5),
                                ("all", f"all {len(OUTPUT_NAMES)} outputs", 3.0)):
        slower = ratio(times, name, "unrecorded")
        row(f"record: same, recording {label} every step", f"{best[name] * 1e3:.1f} ms",
            f"{slower:.2f}x unrecorded (median of {repeats} side-by-side ratios); target <= "
            f"{target:g}x: {'met' if slower <= target else 'NOT MET'}; {load}")
    floor = ratio(times, "stores", "unrecorded")
    row(f"record: all {len(OUTPUT_NAMES)} outputs' bytes written alone (numpy fill, "
        f"{all_out.nbytes / 1e6:.0f} MB)", f"{best['stores'] * 1e3:.1f} ms",
        f"{floor:.2f}x unrecorded ({all_out.nbytes / best['stores'] / 1e9:.1f} GB/s): recording "
        f"every output cannot take less than {1 + floor:.2f}x; {load}")
    return best["unrecorded"] / (n_veh * steps) * 1e9


def vector_env_row(row, quick: bool, widest: str) -> None:
    """QuadHover-v0's vector env at 4096 vehicles, 10 physics steps per action, against the raw
    batch core flying the same vehicles for the same time, taking turns."""
    try:
        import gymnasium

        import quadfmu.gym  # noqa: F401
    except ImportError:
        row("vector env (QuadHover-v0)", "not installed", "pip install -e '.[gym]'")
        return
    n, actions = 4096, (20 if quick else 50)
    envs = gymnasium.make_vec("QuadHover-v0", num_envs=n, vectorization_mode="vector_entry_point",
                              isa=widest, episode_seconds=1e3)
    zero = np.zeros((n, 4), np.float32)
    rpm = np.full((n, 4), 3760.0)

    def env_run():
        envs.reset(seed=0)
        for _ in range(actions):
            envs.step(zero)

    def core_run():
        run_batch(rpm=rpm, stop_time=actions * 0.01, step=0.01, record_every=0, isa=widest)

    times = side_by_side({"env": env_run, "core": core_run}, 3 if quick else 5)
    best = shortest(times)
    steps = n * actions * 10
    slower = ratio(times, "env", "core")
    row(f"vector env: {n} vehicles x {actions} actions x 10 physics steps",
        f"{steps / best['env'] / 1e6:.1f} M phys-steps/s",
        f"raw core {steps / best['core'] / 1e6:.1f} M; env takes {slower:.2f}x the core's time, "
        f"target <= 1.3x: {'met' if slower <= 1.3 else 'NOT MET'}; "
        f"load {os.getloadavg()[0]:.1f}")
