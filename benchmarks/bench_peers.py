"""The rows of benchmarks/run.py beside the batch core: quadfmu.simulate and its share inside
the FMU, the numpy reference model, scipy, RotorPy and the sweeps."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from bench_timing import best_of

from quadfmu.batch import run_batch
from quadfmu.fmu import PAPER_SET, ensure_fmu
from quadfmu.model import paper, reference

ROOT = Path(__file__).resolve().parent.parent
CASE_2 = paper.CASES[2]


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


def solve_ivp_10s(repeats: int, max_step: float = math.inf, seconds: float = 10.0) -> float:
    """scipy's solve_ivp on the reference model's eq. (24), one call over 10 s with output
    every 1 ms (the rpm are constant, so no restarts are needed); max_step = 1e-3 holds it
    to the FMU's step. With `seconds` < 10, that long a flight, its time scaled to 10 s."""
    from scipy.integrate import solve_ivp

    params = reference.Parameters.from_toml(PAPER_SET)
    inputs = reference.inputs_from_rpm(np.array(CASE_2), params)
    x0 = reference.initial_state("body")
    grid = np.arange(round(seconds / 1e-3) + 1) * 1e-3

    def run():
        solve_ivp(lambda t, x: reference.body_derivative(x, inputs, params), (0.0, seconds),
                  x0, method="DOP853", t_eval=grid, rtol=1e-10, atol=1e-10, max_step=max_step)

    return best_of(run, repeats) * 10.0 / seconds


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
