"""The FMU in a second co-simulation engine: libcosim (Open Simulation Platform)."""

from __future__ import annotations

import pytest
from fmu_driver import Slave

cosim_execution = pytest.importorskip("libcosimpy.CosimExecution")
from libcosimpy.CosimObserver import CosimObserver  # noqa: E402
from libcosimpy.CosimSlave import CosimLocalSlave  # noqa: E402

NAMES = ["X", "Y", "Z", "phi", "theta", "psi", "U3"]
NS = 1_000_000_000


def test_fmu_runs_in_libcosim_with_the_results_of_fmpy(fmu_path):
    step_ns, stop_ns = 10_000_000, 5 * NS
    execution = cosim_execution.CosimExecution.from_step_size(step_ns)
    slave = CosimLocalSlave(fmu_path=str(fmu_path), instance_name="quad")
    index = execution.add_local_slave(slave)
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    execution.real_initial_value(index, refs["n1"], 3759.0)  # Table 1, case 3
    execution.real_initial_value(index, refs["n3"], 3761.0)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.simulate_until(stop_ns)
    cosim = observer.last_real_values(index, [refs[n] for n in NAMES])

    s = Slave(fmu_path).initialize(n1=3759.0, n3=3761.0)
    for k in range(500):
        s.step(0.01, k * 0.01)
    direct = s.getn(NAMES)
    s.free()
    # libcosim counts time in integer nanoseconds and passes 1e7 ns * 1e-9 as the step,
    # which can differ from 0.01 in the last bit: agreement to rounding, not bit for bit.
    for name, a, b in zip(NAMES, cosim, direct, strict=True):
        assert abs(a - b) <= 1e-12 * max(1.0, abs(b)), (name, a, b)
    assert direct[NAMES.index("theta")] > 0.4  # the case-3 pitch manoeuvre happened
