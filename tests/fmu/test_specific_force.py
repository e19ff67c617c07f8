"""The plant's specific force ax_B ay_B az_B: what an ideal accelerometer at the centre of
gravity reads, f_B = R^T (xi_ddot - g_E), held against quadfmu.reference.specific_force (the
independent oracle) in both formulations, FMI 2.0 and 3.0. The batch path's outputs are the
FMU's bit for bit (tests/batch/test_lanes.py compares every one of OUTPUT_NAMES, these among them).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmu_driver import Slave
from test_fmi3 import Fmi3

from quadfmu.model import parameters as parameter_sets
from quadfmu.model import reference as ref

FORCE = ("ax_B", "ay_B", "az_B")
POSE = ("phi", "theta", "psi", "Xdot", "Ydot", "Zdot", "u", "v", "w", "p", "q", "r")
STEP = 0.01
PAPER_TOML = parameter_sets.PARAMETER_SET_DIR / "paper.toml"


def _paper() -> ref.Parameters:
    return ref.Parameters.from_toml(PAPER_TOML)


def _hover(P: ref.Parameters) -> float:
    return parameter_sets.hover_rpm({"m": P.m, "g": P.g, "b": P.b})


class _Fmi2:
    """Slave with the Fmi3 helper's calls, so that one manoeuvre drives both."""

    def __init__(self, path):
        self.slave = Slave(path)

    def initialize(self, **values):
        self.slave.initialize(**values)
        return self

    def set(self, **values):
        self.slave.set(**values)

    def get(self, names):
        return self.slave.getn(names)

    def step(self, h):
        self.slave.step(h)


def _open(version, fmu_path, fmu3_path):
    return _Fmi2(fmu_path) if version == "2.0" else Fmi3(fmu3_path)


def _reference_state(formulation: str, out: dict) -> np.ndarray:
    velocity = ("Xdot", "Ydot", "Zdot") if formulation == "hybrid" else ("u", "v", "w")
    return ref.pack_state([0.0, 0.0, 0.0], [out["phi"], out["theta"], out["psi"]],
                          [out[n] for n in velocity], [out["p"], out["q"], out["r"]])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("formulation", ["body", "hybrid"])
def test_specific_force_matches_the_reference_over_random_manoeuvres(
        version, formulation, fmu_path, fmu3_path):
    P = _paper()
    hover = _hover(P)
    rng = np.random.default_rng(25)
    start = dict(zip(("phi", "theta", "psi"), rng.uniform(-0.6, 0.6, 3), strict=True))
    start.update(zip(("Xdot", "Ydot", "Zdot", "p", "q", "r"), rng.uniform(-2, 2, 6),
                     strict=True))
    rpm = hover * rng.uniform(0.7, 1.3, (60, 4))
    fmu = _open(version, fmu_path, fmu3_path).initialize(
        formulation=1 if formulation == "body" else 2, **start,
        **dict(zip(("n1", "n2", "n3", "n4"), rpm[0], strict=True)))
    worst = 0.0
    for k in range(len(rpm)):
        fmu.set(**dict(zip(("n1", "n2", "n3", "n4"), rpm[k], strict=True)))
        fmu.step(STEP)
        out = dict(zip(POSE + FORCE, fmu.get(POSE + FORCE), strict=True))
        # The outputs at t_k+1 are those of the rotor speeds of the step just flown.
        expected = ref.specific_force(formulation, _reference_state(formulation, out),
                                      ref.inputs_from_rpm(rpm[k], P), P)
        got = np.array([out[n] for n in FORCE])
        worst = max(worst, float(np.max(np.abs(got - expected))))
        # Away from hover the force is thrust/m along Z_B; the check must see more than that.
        assert abs(got[2]) > 1.0
    # 1e-12 m/s^2 against values of ~10: a few hundred roundings of the Euler angles, R and
    # the derivative's sums (each ~1e-15); a dropped or mis-signed term is >= 1e-3.
    assert worst < 1e-12


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("formulation", [1, 2])
def test_hover_reads_plus_g_and_free_fall_reads_zero(version, formulation, fmu_path,
                                                     fmu3_path):
    P = _paper()
    hover = _hover(P)
    tilted = {"phi": 0.3, "theta": -0.2, "psi": 1.0, "p": 0.5, "q": -0.4, "r": 0.2,
              "Xdot": 1.0, "Ydot": -2.0, "Zdot": 3.0}
    fmu = _open(version, fmu_path, fmu3_path).initialize(
        formulation=formulation, n1=hover, n2=hover, n3=hover, n4=hover)
    fmu.step(STEP)
    # 1e-12: U1/m from the hover speed (b w^2 rounds) minus nothing else.
    np.testing.assert_allclose(fmu.get(FORCE), [0.0, 0.0, P.g], rtol=0, atol=1e-12)
    fmu = _open(version, fmu_path, fmu3_path).initialize(
        formulation=formulation, n1=0.0, n2=0.0, n3=0.0, n4=0.0, **tilted)
    fmu.step(STEP)
    # Falling, tumbling and moving: gravity and the Coriolis terms cancel to rounding
    # (1e-14 against terms of ~10 m/s^2); a sign error in either leaves g or |w x v|.
    np.testing.assert_allclose(fmu.get(FORCE), [0.0, 0.0, 0.0], rtol=0, atol=1e-13)


def test_a_vehicle_at_rest_on_the_ground_reads_the_ground_reaction(fmu_path):
    # Idle rotors on the ground (ground = 1): the legs carry the weight, the vehicle does not
    # accelerate, so the accelerometer reads R^T [0 0 g], not the free fall of the derivative.
    s = Slave(fmu_path).initialize(ground=1, Z=0.0, phi=0.1, n1=0.0, n2=0.0, n3=0.0, n4=0.0)
    s.step(STEP)
    P = _paper()
    expected = [0.0, P.g * np.sin(0.1), P.g * np.cos(0.1)]
    # 1e-12: R from the quaternion of phi = 0.1 against sin/cos of numpy (both ~1e-16).
    np.testing.assert_allclose(s.getn(FORCE), expected, rtol=0, atol=1e-12)
