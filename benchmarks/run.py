"""One command, one table: how fast quadfmu is, measured side by side in one run.

    python benchmarks/run.py            # the full table (about a minute)
    python benchmarks/run.py --quick    # smaller sizes, for a smoke test
    python benchmarks/run.py --batch    # only the batch core and vector env rows (seconds)

Every row is the best of a few repeats (shared machines are noisy: the minimum is the
least disturbed), and peers are timed in the same process right after, so ratios compare
like with like. The table names the machine it ran on.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from quadfmu.batch import OUTPUT_NAMES, run_batch  # noqa: E402
from quadfmu.fmu import PAPER_SET, ensure_fmu  # noqa: E402
from quadfmu.model import paper, reference  # noqa: E402

CASE_2 = paper.CASES[2]
TARGETS = {
    "core_steps_per_s_1": 2.5e6,
    "core_steps_per_s_all": 5e6,
    # The lane-blocked core, on a quiet machine: one thread.
    "lanes_baseline": 30e6,
    "lanes_widest": 45e6,
    "lanes_two_threads_ratio": 1.8,
    "simulate_s": 0.1,
    "rotorpy_ratio": 100.0,
}


def best_of(fn, repeats: int) -> float:
    """Shortest wall time of `repeats` calls of fn()."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = f", load average {os.getloadavg()[0]:.1f} at start" if hasattr(os, "getloadavg") else ""
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}{load}"


# ---- the rows ---------------------------------------------------------------------------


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


def side_by_side(runs: dict[str, object], repeats: int) -> dict[str, list[float]]:
    """Wall times of each run, the runs taking turns within every repeat, so that a change in
    the machine's load falls on all of them alike: name -> one time per repeat. A run that
    returns a number returns its own time (ProcessPair: the time inside its processes)."""
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):
        for name, fn in runs.items():
            t = time.perf_counter()
            took = fn()
            if not isinstance(took, float):
                took = time.perf_counter() - t
            times[name].append(took)
    return times


def shortest(times: dict[str, list[float]]) -> dict[str, float]:
    """The least disturbed (shortest) time of each run."""
    return {name: min(ts) for name, ts in times.items()}


def ratio(times: dict[str, list[float]], slow: str, fast: str) -> float:
    """How many times faster `fast` ran than `slow`: the median over the repeats of the ratio
    within each repeat, where the two ran a fraction of a second apart. A ratio of the shortest
    times would take them from different moments of a shared machine's load."""
    return float(np.median(np.array(times[slow]) / np.array(times[fast])))


def _pair_worker(conn, barrier, kwargs) -> None:
    """One of ProcessPair's processes: on each request, waits for the other at the barrier,
    flies its vehicles on one thread, and sends back how long that took."""
    from quadfmu.batch import run_batch as fly

    fly(**{**kwargs, "stop_time": kwargs["step"]})  # the library loaded before any timing
    conn.send(None)
    while conn.recv():
        barrier.wait()
        t = time.perf_counter()
        fly(**kwargs)
        conn.send(time.perf_counter() - t)


class ProcessPair:
    """Two processes, each flying half of the vehicles on one thread, started together: the
    most two threads could give on this machine. Independent processes share nothing but
    the hardware (two vCPUs may be hyperthreads of one core, and share its vector units)."""

    def __init__(self, halves: list[dict]):
        import multiprocessing

        ctx = multiprocessing.get_context("fork" if hasattr(os, "fork") else "spawn")
        barrier = ctx.Barrier(len(halves))
        self.conns, self.procs = [], []
        for kwargs in halves:
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=_pair_worker, args=(theirs, barrier, kwargs), daemon=True)
            proc.start()
            self.conns.append(ours)
            self.procs.append(proc)
        for conn in self.conns:
            conn.recv()

    def __call__(self) -> float:
        """The wall time of the slower process, from the moment both started."""
        for conn in self.conns:
            conn.send(True)
        return max(conn.recv() for conn in self.conns)

    def close(self) -> None:
        for conn in self.conns:
            conn.send(False)
        for proc in self.procs:
            proc.join(timeout=10)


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
    record_rows(row, quick, widest)
    flop_rows(row, widest, rate[widest])
    vector_env_row(row, quick, widest)


def record_rows(row, quick: bool, widest: str) -> None:
    """4096 vehicles x 500 steps at 1 ms (one RK4 step each) unrecorded, recording the six
    pose outputs every step and recording every output, side by side; the records go into
    buffers made once and reused (run_batch's out=), as a Monte Carlo loop would."""
    n_veh, seconds, repeats = (1024, 0.25, 3) if quick else (4096, 0.5, 7)
    rng = np.random.default_rng(0)
    rpm = 3760 + rng.uniform(-5, 5, size=(n_veh, 4))
    common = dict(rpm=rpm, stop_time=seconds, step=1e-3, isa=widest,
                  initial={"phi": 0.05, "psi": 0.3})
    pose = ["X", "Y", "Z", "phi", "theta", "psi"]
    n_records = round(seconds / 1e-3) + 1
    pose_out = np.empty((n_veh, n_records, len(pose)))
    all_out = np.empty((n_veh, n_records, len(OUTPUT_NAMES)))
    runs = {"unrecorded": lambda: run_batch(**common, record_every=0),
            "pose": lambda: run_batch(**common, record=pose, out=pose_out),
            "all": lambda: run_batch(**common, out=all_out)}
    times = side_by_side(runs, repeats)
    best = shortest(times)
    steps = round(seconds / 1e-3)
    load = f"load {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    row(f"record: {n_veh} vehicles x {steps} steps, {widest}, unrecorded",
        f"{best['unrecorded'] * 1e3:.1f} ms", load)
    for name, label, target in (("pose", "the six pose outputs", 1.5),
                                ("all", f"all {len(OUTPUT_NAMES)} outputs", 3.0)):
        slower = ratio(times, name, "unrecorded")
        row(f"record: same, recording {label} every step", f"{best[name] * 1e3:.1f} ms",
            f"{slower:.2f}x unrecorded (median of {repeats} side-by-side ratios); target <= "
            f"{target:g}x: {'met' if slower <= target else 'NOT MET'}; {load}")


# The packed floating-point arithmetic of a lane loop: one operation per lane each.
_PACKED_FLOP = ("addpd", "subpd", "mulpd", "divpd", "sqrtpd", "minpd", "maxpd")


def counted_rk4_flops(isa: str) -> int:
    """Floating-point operations per vehicle in one RK4 step of the paper's model in the body
    frame, counted in the compiled code: the lane loop (quad_lanes.c's lanes_rk4) compiled as
    the batch library compiles it for `isa`, disassembled, and its packed add, subtract,
    multiply, divide and square-root instructions inside the loop counted (each is one
    operation on every lane of its vector; every one of them is executed every pass)."""
    import re
    import shutil
    import subprocess
    import tempfile

    import quadfmu_build

    flags = [*quadfmu_build.CFLAGS, *quadfmu_build.LANE_CFLAGS, *quadfmu_build.GCC_LANE_CFLAGS]
    march = {"baseline": "x86-64", "avx2": "x86-64-v3", "avx512": "x86-64-v4"}[isa]
    with tempfile.TemporaryDirectory() as tmp:
        for name in [quadfmu_build.LANE_SOURCE, *quadfmu_build.BATCH_HEADERS]:
            shutil.copyfile(quadfmu_build.batch_source(name), Path(tmp) / name)
        quadfmu_build.write_core_headers(Path(tmp), quadfmu_build.load_spec())
        (Path(tmp) / "count.c").write_text(
            '#include "quad_lanes.c"\n'
            "void count_rk4(const QuadLaneInputs *restrict in, double (*restrict x)[QUAD_LANES])"
            "\n{ lanes_rk4(in, QUAD_BODY_FRAME, KIND_paper, 1e-3, x); }\n")
        flags = [f for f in flags if f != "-shared"]
        subprocess.run(["gcc", *flags, f"-march={march}", f"-DQUAD_LANES_ISA={isa}", "-I", tmp,
                        "-c", "count.c", "-o", "count.o"], cwd=tmp, check=True)
        text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", "count.o"], cwd=tmp,
                              check=True, capture_output=True, text=True).stdout
    body = text[text.index("<count_rk4>:"):].split("\n\n")[0].splitlines()
    code = [(int(m[1], 16), m[2]) for line in body
            if (m := re.match(r"\s*([0-9a-f]+):\s+(.*)", line))]
    # The loop over the lanes: from the target of its one backward branch to the branch.
    back = [(at, int(m[1], 16)) for at, ins in code
            if (m := re.match(r"j\w+\s+([0-9a-f]+)", ins)) and int(m[1], 16) < at]
    if len(back) != 1:
        raise RuntimeError(f"expected one loop in the counted RK4 step, found {len(back)}")
    end, start = back[0]
    return sum(1 for at, ins in code if start <= at <= end
               and ins.split()[0].lstrip("v") in _PACKED_FLOP)


def flop_rows(row, widest: str, rate: float) -> None:
    """Floating-point operations per vehicle-step (counted), and the share of the core's
    peak they reach at the lanes' measured rate."""
    try:
        flops = counted_rk4_flops(widest)
    except (OSError, RuntimeError, KeyError, ValueError) as exc:
        row("flops per vehicle-step", "not counted", str(exc)[:80])
        return
    ghz = _cpu_ghz()
    width = {"baseline": 2, "avx2": 4, "avx512": 8}[widest]
    # The usual peak: two vector pipes issuing a cycle, each a fused multiply-add (2 flops a
    # double) where the instruction set has one (x86-64-v3 and v4 include FMA), an add or a
    # multiply on SSE2. The lane loop issues no FMA (-ffp-contract=off keeps every rounding),
    # so on a core whose pipes all fuse, half of this is its own ceiling.
    per_cycle = 2 * width * (1 if widest == "baseline" else 2)
    peak = ghz * 1e9 * per_cycle
    achieved = flops * rate
    row(f"flops per vehicle-step, {widest}, body frame (counted in the compiled lane loop)",
        f"{flops}", f"{achieved / 1e9:.1f} GFLOP/s on 1 thread at the lanes' rate above")
    row("  fraction of one core's peak", f"{achieved / peak:.0%}",
        f"peak = 1 core x {ghz:.2f} GHz x {per_cycle} flops/cycle ({widest}: 2 pipes x "
        f"{width} doubles{' x 2 (FMA)' if widest != 'baseline' else ''}) = "
        f"{peak / 1e9:.1f} GFLOP/s; the machine's {os.cpu_count()} cores: "
        f"{peak * (os.cpu_count() or 1) / 1e9:.1f}; load {os.getloadavg()[0]:.1f}")


def _cpu_ghz() -> float:
    """The clock /proc/cpuinfo reports (the nominal one in a VM)."""
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("cpu MHz"):
            return float(line.split(":")[1]) / 1e3
    raise ValueError("no cpu MHz in /proc/cpuinfo")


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


def simulate_10s(repeats: int) -> float:
    import quadfmu

    return best_of(lambda: quadfmu.simulate(CASE_2, stop_time=10.0, step=1e-3), repeats)


def fmu_share(repeats: int) -> tuple[float, float]:
    """(time inside the FMU's C code, time of the bare foreign calls) for 10 s at 1 ms: the
    first is the batch path's time for the same flight (the same C code), the second
    10,000 x (fmi2DoStep + fmi2GetReal of every output) through ctypes and nothing else,
    the floor that per-call cost sets for any Python driver of the FMU."""
    inside = best_of(lambda: run_batch(rpm=CASE_2, stop_time=10.0, step=1e-3), repeats)

    from quadfmu.fmu import instance as fmu_instance
    from quadfmu.fmu import simulation

    def loop():
        model = fmu_instance._load_model(ensure_fmu())
        names = simulation.output_names()
        with fmu_instance._Instance(model) as instance:
            fmu_instance._initialize(instance, {"n2": 3759.0, "n4": 3761.0}, start_time=0.0,
                                     stop_time=10.0)
            do_step, get_real, _ = fmu_instance._raw_functions(instance.fmu)
            c = instance.fmu.component
            refs = np.array([model.value_references[n] for n in names], dtype=np.uint32)
            out = np.empty((10001, len(names)))
            refs_at, base, stride = refs.ctypes.data, out.ctypes.data, out.strides[0]
            start = time.perf_counter()
            for k in range(10000):
                do_step(c, k * 1e-3, 1e-3, 1)
                get_real(c, refs_at, len(names), base + stride * (k + 1))
            elapsed = time.perf_counter() - start
            instance.fmu.terminate()
        return elapsed

    return inside, min(loop() for _ in range(repeats))


def reference_rk4_10s(repeats: int) -> float:
    params = reference.Parameters.from_toml(PAPER_SET)
    return best_of(lambda: reference.simulate(CASE_2, params, stop_time=10.0, step=1e-3,
                                              method="rk4"), repeats)


def solve_ivp_10s(repeats: int, max_step: float = math.inf) -> float:
    """scipy's solve_ivp on the reference model's eq. (24), one call over 10 s with output
    every 1 ms (the rpm are constant, so no restarts are needed); max_step = 1e-3 holds it
    to the FMU's step."""
    from scipy.integrate import solve_ivp

    params = reference.Parameters.from_toml(PAPER_SET)
    inputs = reference.inputs_from_rpm(np.array(CASE_2), params)
    x0 = reference.initial_state("body")
    grid = np.arange(10001) * 1e-3

    def run():
        solve_ivp(lambda t, x: reference.body_derivative(x, inputs, params), (0.0, 10.0), x0,
                  method="DOP853", t_eval=grid, rtol=1e-10, atol=1e-10, max_step=max_step)

    return best_of(run, repeats)


def rotorpy_seconds(sim_seconds: float, repeats: int) -> float | None:
    """RotorPy's Multirotor (Crazyflie parameters, motor-speed commands, no aero) stepped at
    1 ms, as its own simulate loop does; None if RotorPy is not installed."""
    try:
        from rotorpy.vehicles.crazyflie_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError:
        return None
    vehicle = Multirotor(quad_params, control_abstraction="cmd_motor_speeds", aero=False)
    hover = math.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"]))
    control = {"cmd_motor_speeds": np.full(4, hover)}

    def run():
        state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]),
                 "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
        for _ in range(round(sim_seconds / 1e-3)):
            state = vehicle.step(state, control, 1e-3)

    return best_of(run, repeats)


def sweep_rows(n_flights: int) -> tuple[float | None, float | None]:
    try:
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from sweep_bench import time_sweep
    except ImportError:
        return None, None
    return time_sweep(n_flights=n_flights), time_sweep(n_flights=n_flights, scheduler="local")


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
    ivp1 = solve_ivp_10s(1, max_step=1e-3)
    row("scipy solve_ivp (DOP853), max_step 1 ms", f"{ivp1 * 1e3:.0f} ms",
        f"simulate is {ivp1 / sim:.0f}x faster")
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
