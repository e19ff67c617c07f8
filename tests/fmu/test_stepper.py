"""quadfmu.stepper.Stepper: the FMU stepped by its caller (the live viewer's driver)."""

from __future__ import annotations

import gc

import numpy as np
import pytest

import quadfmu
from quadfmu.fmu.stepper import Stepper
from quadfmu.model.paper import CASES


def test_stepper_flies_as_simulate_does_bit_for_bit(fmu_path):
    run = quadfmu.simulate(CASES[2], stop_time=1.0, step=0.01, fmu=fmu_path)
    with Stepper(step=0.01, rpm=CASES[2], fmu=fmu_path) as s:
        rows = [s.outputs()] + [s.do_step(CASES[2]) for _ in range(100)]
        assert s.time == 1.0 and s.k == 100  # k·h, not a sum of steps
    for name in ("X", "Y", "phi", "qw", "U2"):
        # The same FMU through the same doStep calls: equal, not close.
        np.testing.assert_array_equal([r[name] for r in rows], run[name])


def test_stepper_resets_to_its_start_and_checks_its_rotor_speeds(fmu_path):
    with Stepper(step=0.01, rpm=CASES[4], parameter_set="paper", fmu=fmu_path) as s:
        first = s.outputs()
        for _ in range(10):
            s.do_step(CASES[4])
        assert s.outputs()["psi"] != first["psi"]
        # A simulate in between: fmpy's one log proxy must not leave the Stepper calling a
        # freed logger (that crashed the process before _Instance kept it alive).
        quadfmu.simulate(CASES[1], stop_time=0.1, fmu=fmu_path)
        gc.collect()
        s.reset()
        assert s.time == 0.0 and s.outputs() == first
        with pytest.raises(quadfmu.RpmError, match="n3 = -5 rpm at t = 0 s"):
            s.do_step((3760, 3760, -5, 3760))
        with pytest.raises(quadfmu.OptionError, match="four rotor speeds"):
            s.do_step((3760, 3760))
    with pytest.raises(quadfmu.OptionError, match=r"^step = 0.0 must be a finite number > 0 \(s\)"):
        Stepper(step=0.0, fmu=fmu_path)


def test_stepper_drives_throttles_of_the_motors_and_checks_them(fmu_path):
    with Stepper(step=0.01, throttle=(0.4,) * 4, parameter_set="f450", fmu=fmu_path) as s:
        assert s.input_names == ("throttle1", "throttle2", "throttle3", "throttle4")
        assert s.parameters["input_mode"] == 2
        n_before = s.outputs()["n1_actual"]
        s.do_step((0.6, 0.6, 0.6, 0.6))
        assert s.outputs()["n1_actual"] > n_before  # the motor sped up
        with pytest.raises(quadfmu.OptionError, match="throttle3 = 2.0 must be a throttle"):
            s.do_step((0.5, 0.5, 2.0, 0.5))
        with pytest.raises(quadfmu.OptionError, match="four throttles"):
            s.do_step((0.5,))
