"""Calibration of the "paper" parameter set against the published curve fits.

The paper prints no numeric parameters, only Table 1 (rotor speeds) and five
polynomial fits of simulated curves (quadfmu.paper.FITS). This module finds a
physically plausible parameter set that reproduces them and explains how:

1. m, g and l are chosen (a 1 kg vehicle with 0.25 m arms and 10-inch rotors).
2. b follows from hover at 3760 rpm (case 1): m·g = 4·b·ω_h², ω_h = 3760·π/30.
3. The cases only ever see ratios of parameters. Roll and pitch (Figs. 8, 11)
   and through them X and Y (Figs. 9, 12) fix k = b·l/Ixx (with Ixx = Iyy);
   yaw (Fig. 14) fixes κ = d/Izz. Both are found by least squares on the
   relative differences between the simulated reference model and all five
   fits, each fit weighted equally.
4. Ixx = Iyy = b·l/k; Izz = Ixx + Iyy (thin planar '+' frame); d = κ·Izz.
5. Jtp is estimated from a 10-inch propeller and a motor bell. It cannot be
   calibrated: in cases 2-4 either p = q = 0 or Ω = 0, so p·Ω and q·Ω vanish.

Run `python -m quadfmu.calibration` to recompute and print the derivation,
`--write` to rewrite quadfmu/parameter_sets/paper.toml.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from quadfmu.files import write_text_atomically
from quadfmu.model import paper
from quadfmu.model import reference as ref

PARAMETER_SET_PATH = Path(__file__).resolve().parents[1] / "parameter_sets" / "paper.toml"

# Simulation settings of the calibration: RK4 at 1 ms inside a 10 ms
# communication step, over the 5 s the figures show.
STOP_TIME = 5.0
COMMUNICATION_STEP = 0.01
INTERNAL_STEP = 1e-3

# The fits are printed with 4 to 5 significant digits, so the calibrated
# values are stored with 4: more digits carry no information from the paper,
# and rounding makes the file independent of the optimiser's last digits.
STORED_DIGITS = 4

# Chosen values, with the reason for each.
CHOSEN = {
    "m": (1.0, "a typical 10-inch quadcopter with battery weighs about 1 kg"),
    "g": (9.81, "standard gravity, rounded as usual in textbooks; the X and Y fits check it"),
    "l": (0.25, "0.25 m arms give 0.5 m motor-to-motor, room for 10-inch (0.254 m) rotors"),
}

# Guess of the rotor inertia Jtp: the propeller as a slender rod of its
# diameter, scaled down because the blades taper towards the tip, plus the
# motor bell as a thin ring.
PROPELLER_MASS = 0.012  # kg, a 10-inch plastic multirotor propeller
PROPELLER_DIAMETER = 0.254  # m
PROPELLER_TAPER = 0.6  # fraction of the slender-rod inertia left by tapered blades
BELL_MASS = 0.025  # kg, the rotating bell and magnets of a 28 mm outrunner
BELL_RADIUS = 0.014  # m


def round_significant(x: float, digits: int = STORED_DIGITS) -> float:
    return float(f"{x:.{digits}g}")


def hover_omega() -> float:
    """ω_h in rad/s of the hover speed of case 1 (computed as the model does)."""
    return float(ref.omega_from_rpm(paper.HOVER_RPM))


def hover_thrust_factor(m: float, g: float) -> float:
    """b such that four rotors at the hover speed carry the weight: b = m·g/(4·ω_h²)."""
    return m * g / (4.0 * hover_omega() ** 2)


def hover_residual(P: ref.Parameters) -> float:
    """U1 − m·g in N at hover, with U1 computed by the model's controls() (eq. 16)."""
    U1, *_ = ref.controls(np.full(4, hover_omega()), P)
    return float(U1 - P.m * P.g)


def rotor_inertia_guess() -> float:
    """Jtp in kg.m2 of one propeller with its motor bell."""
    propeller = PROPELLER_TAPER * PROPELLER_MASS * PROPELLER_DIAMETER**2 / 12.0
    bell = BELL_MASS * BELL_RADIUS**2
    return propeller + bell


def parameters_from_ratios(k: float, kappa: float, Jtp: float) -> ref.Parameters:
    """The full set from the chosen values and k = b·l/Ixx, κ = d/Izz."""
    m, g, l = (CHOSEN[name][0] for name in ("m", "g", "l"))  # noqa: E741
    b = hover_thrust_factor(m, g)
    Ixx = b * l / k
    Izz = 2.0 * Ixx  # perpendicular-axis theorem: Izz = Ixx + Iyy
    return ref.Parameters(m=m, g=g, l=l, Ixx=Ixx, Iyy=Ixx, Izz=Izz, b=b, d=kappa * Izz, Jtp=Jtp)


def small_angle_ratios() -> dict[str, float]:
    """k and κ from the t² coefficient of each angle fit alone (starting guesses).

    For small angles φ = U2/(2·Ixx)·t² with U2 = b·l·(ω4² − ω2²), so the fit's
    t² coefficient a (deg/s²) gives k = 2·a·(π/180)/(ω4² − ω2²); likewise θ with
    ω3² − ω1² and ψ with U4 = d·(−ω1² + ω2² − ω3² + ω4²).
    """

    def squared(case):
        return ref.omega_from_rpm(paper.CASES[case]) ** 2

    w2 = {case: squared(case) for case in (2, 3, 4)}
    lead = {figure: math.radians(paper.FITS[figure].coefficients[0]) for figure in (8, 11, 14)}
    return {
        "k (Fig. 8)": 2 * lead[8] / (w2[2][3] - w2[2][1]),
        "k (Fig. 11)": 2 * lead[11] / (w2[3][2] - w2[3][0]),
        "kappa (Fig. 14)": 2 * lead[14] / (-w2[4][0] + w2[4][1] - w2[4][2] + w2[4][3]),
    }


def simulate_case(case: int, P: ref.Parameters) -> dict[str, np.ndarray]:
    return ref.simulate(
        paper.CASES[case],
        P,
        stop_time=STOP_TIME,
        step=COMMUNICATION_STEP,
        internal_step=INTERNAL_STEP,
    )


def simulate_cases(P: ref.Parameters, figures=tuple(paper.FITS)) -> dict[int, dict]:
    """Runs of the Table 1 cases that the given fits belong to, keyed by case."""
    return {case: simulate_case(case, P) for case in sorted({paper.FITS[f].case for f in figures})}


def fit_residuals(runs: dict[int, dict], figures=tuple(paper.FITS)) -> dict[int, np.ndarray]:
    """Relative differences (simulated − fit)/fit at every communication point in each window."""
    residuals = {}
    for figure in figures:
        fit = paper.FITS[figure]
        run = runs[fit.case]
        inside = paper.in_window(fit, run["time"])
        residuals[figure] = paper.relative_difference(
            fit, run["time"][inside], run[fit.variable][inside]
        )
    return residuals


def objective(residuals: dict[int, np.ndarray]) -> float:
    """Sum over the fits of the mean squared relative difference (each fit weighs the same)."""
    return float(sum(np.mean(r**2) for r in residuals.values()))


@dataclass(frozen=True)
class Calibration:
    guesses: dict[str, float]  # small-angle k and κ from single fits
    k_optimal: float  # least-squares b·l/Ixx
    kappa_optimal: float  # least-squares d/Izz
    evaluations: int  # residual evaluations (each simulates cases 2-4) by the optimiser
    parameters: ref.Parameters  # the stored set (calibrated values rounded)
    runs: dict[int, dict]  # simulations of the cases with the stored set
    implied_g: dict[str, float]  # g that would best match the X and Y fits, m/s2


def implied_gravity(runs: dict[int, dict], g: float) -> dict[str, float]:
    """g best matching the X and Y fits with the attitude curves held as they are.

    With b set by hover (U1/m = g) and k fixed, φ(t) and θ(t) do not depend on
    g while every translational acceleration is proportional to it, so X and Y
    scale exactly with g. The best scale s of the simulated curve in relative
    least squares is Σρ/Σρ², with ρ = simulated/fit.
    """
    implied = {}
    ratios = []
    for figure in (9, 12):
        fit = paper.FITS[figure]
        run = runs[fit.case]
        inside = paper.in_window(fit, run["time"])
        rho = 1.0 + paper.relative_difference(fit, run["time"][inside], run[fit.variable][inside])
        implied[f"Fig. {figure}"] = g * np.sum(rho) / np.sum(rho**2)
        ratios.append(rho)
    rho = np.concatenate(ratios)
    implied["Figs. 9 and 12"] = g * np.sum(rho) / np.sum(rho**2)
    return {name: float(value) for name, value in implied.items()}


def calibrate() -> Calibration:
    """Least squares for (k, κ) over all five fits, then the rounded stored set."""
    guesses = small_angle_ratios()
    k0 = 0.5 * (guesses["k (Fig. 8)"] + guesses["k (Fig. 11)"])
    kappa0 = guesses["kappa (Fig. 14)"]
    Jtp = round_significant(rotor_inertia_guess(), 1)

    evaluations = 0

    def stacked(x):
        nonlocal evaluations
        evaluations += 1
        P = parameters_from_ratios(x[0] * k0, x[1] * kappa0, Jtp)
        residuals = fit_residuals(simulate_cases(P))
        return np.concatenate([r / math.sqrt(r.size) for r in residuals.values()])

    # Unknowns scaled by the guesses so both are of order 1. The model is
    # smooth in them, so a relative difference step of 1e-6 gives accurate
    # derivatives; xtol 1e-10 is far below the STORED_DIGITS rounding.
    solution = least_squares(stacked, x0=[1.0, 1.0], diff_step=1e-6, xtol=1e-10, ftol=1e-12)
    if not solution.success:
        raise RuntimeError(f"calibration did not converge: {solution.message}")
    k, kappa = solution.x[0] * k0, solution.x[1] * kappa0

    optimal = parameters_from_ratios(k, kappa, Jtp)
    Ixx = round_significant(optimal.Ixx)
    Izz = 2.0 * Ixx
    stored = ref.Parameters(
        m=optimal.m,
        g=optimal.g,
        l=optimal.l,
        Ixx=Ixx,
        Iyy=Ixx,
        Izz=Izz,
        b=optimal.b,
        d=round_significant(kappa * Izz),
        Jtp=Jtp,
    )
    runs = simulate_cases(stored)
    return Calibration(
        guesses=guesses,
        k_optimal=float(k),
        kappa_optimal=float(kappa),
        evaluations=evaluations,
        parameters=stored,
        runs=runs,
        implied_g=implied_gravity(runs, stored.g),
    )


# --------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------


def residual_rows(runs: dict[int, dict]):
    """(figure, variable, case, unit, t, simulated, fit, relative difference) at whole seconds."""
    rows = []
    for figure, fit in paper.FITS.items():
        run = runs[fit.case]
        start, end = fit.window
        for t in range(math.ceil(start), math.floor(end) + 1):
            k = round(t / COMMUNICATION_STEP)
            assert math.isclose(run["time"][k], t), "row k must be the point t = k·step"
            simulated = float(paper.to_fit_unit(fit, run[fit.variable][k]))
            expected = float(paper.evaluate(fit, t))
            rows.append(
                (
                    figure,
                    fit.variable,
                    fit.case,
                    fit.unit,
                    t,
                    simulated,
                    expected,
                    (simulated - expected) / expected,
                )
            )
    return rows


def parameter_notes(cal: Calibration) -> dict[str, tuple[str, str]]:
    """origin and note for each parameter of the stored set."""
    P = cal.parameters
    k, kappa = P.b * P.l / P.Ixx, P.d / P.Izz
    fraction = 2.0 * P.Ixx / (P.m * P.l**2)
    return {
        "m": ("chosen", CHOSEN["m"][1]),
        "g": ("chosen", CHOSEN["g"][1]),
        "l": ("chosen", CHOSEN["l"][1]),
        "Ixx": (
            "calibrated",
            f"b*l/Ixx = {k:.5g} from least squares on the Fig. 8, 9, 11, 12 fits; as if"
            f" {fraction:.0%} of m sat on the rotor axes",
        ),
        "Iyy": ("calibrated", "equal to Ixx (symmetry of eq. 9): one value for roll and pitch"),
        "Izz": ("derived", "Ixx + Iyy, the perpendicular-axis theorem for a thin planar '+' frame"),
        "b": (
            "derived",
            f"m*g/(4*omega^2) with omega = {paper.HOVER_RPM:g}*pi/30: hover at {paper.HOVER_RPM:g}"
            " rpm (case 1)",
        ),
        "d": ("calibrated", f"d/Izz = {kappa:.5g} from least squares on the Fig. 14 fit"),
        "Jtp": (
            "guessed",
            "10-inch propeller (12 g, tapered slender rod) plus motor bell (25 g ring, r = 14 mm);"
            " no effect on the Table 1 cases",
        ),
    }


def format_report(cal: Calibration) -> str:
    P = cal.parameters
    omega = hover_omega()
    lines = ["# Calibration of the 'paper' parameter set", ""]
    lines += ["## Chosen values", ""]
    for name in ("m", "g", "l"):
        unit, reason = ref.PARAMETER_UNITS[name], CHOSEN[name][1]
        lines.append(f"- {name} = {getattr(P, name):g} {unit}: {reason}")
    lines += ["", "## Hover (case 1) fixes b", ""]
    lines.append(f"- omega_h = 3760*pi/30 = {omega:.10g} rad/s")
    lines.append(f"- b = m*g/(4*omega_h^2) = {P.b!r} N.s2")
    lines.append(f"- hover residual U1 - m*g = {hover_residual(P):.3g} N")
    lines += ["", "## Ratios fixed by the fits", ""]
    lines.append("- Figs. 8, 11 (phi, theta) and through them Figs. 9, 12 (Y, X) fix k = b*l/Ixx.")
    lines.append("- Fig. 14 (psi) fixes kappa = d/Izz.")
    lines.append("- Small-angle guesses from the t^2 coefficient of one fit each:")
    for name, value in cal.guesses.items():
        lines.append(f"  - {name} = {value:.6g}")
    spread = cal.guesses["k (Fig. 8)"] / cal.guesses["k (Fig. 11)"] - 1.0
    lines.append(f"  - Figs. 8 and 11 disagree by {spread:.2%} although the model is symmetric;")
    t = np.arange(round(2.0 / COMMUNICATION_STEP), round(5.0 / COMMUNICATION_STEP) + 1)
    gap = paper.evaluate(paper.FITS[8], t * COMMUNICATION_STEP) / paper.evaluate(
        paper.FITS[11], t * COMMUNICATION_STEP
    )
    lines.append(
        f"    over 2 s to 5 s the Fig. 8 curve lies {gap.min() - 1:.1%} to {gap.max() - 1:.1%}"
        " above the Fig. 11 curve, so one k cannot meet both to better than about 2 %."
    )
    lines.append(
        "- Least squares on the relative differences of the simulated model over all five fits"
        f" ({cal.evaluations} evaluations):"
    )
    lines.append(f"  - k = {cal.k_optimal:.6g}, kappa = {cal.kappa_optimal:.6g}")
    lines += ["", "## Derived and stored values", ""]
    lines.append(f"- Ixx = Iyy = b*l/k, rounded to {STORED_DIGITS} digits = {P.Ixx!r} kg.m2")
    lines.append(f"- Izz = Ixx + Iyy = {P.Izz!r} kg.m2")
    lines.append(f"- d = kappa*Izz, rounded to {STORED_DIGITS} digits = {P.d!r} N.m.s2")
    lines.append(
        f"- stored ratios: k = {P.b * P.l / P.Ixx:.6g}, kappa = {P.d / P.Izz:.6g},"
        f" d/b = {P.d / P.b:.4g} m"
    )
    lines.append(
        f"- Jtp = {PROPELLER_TAPER:g}*{PROPELLER_MASS:g}*{PROPELLER_DIAMETER:g}^2/12"
        f" + {BELL_MASS:g}*{BELL_RADIUS:g}^2 = {rotor_inertia_guess():.3g},"
        f" rounded to {P.Jtp:g} kg.m2"
    )
    lines += ["", "## Check on g", ""]
    for name, value in cal.implied_g.items():
        lines.append(f"- g that best matches {name}: {value:.4g} m/s2")
    lines += ["", "## Residuals of the stored set", ""]
    lines.append("| Fig. | variable | case | t [s] | simulated | fit | relative difference |")
    lines.append("|---:|:---|---:|---:|---:|---:|---:|")
    rows = residual_rows(cal.runs)
    for figure, variable, case, unit, t, simulated, expected, rel in rows:
        lines.append(
            f"| {figure} | {variable} [{unit}] | {case} | {t} | {simulated:.4f} | {expected:.4f}"
            f" | {rel:+.2%} |"
        )
    lines += ["", "Largest relative difference over every 0.01 s point of each window:", ""]
    lines.append("| Fig. | variable | window [s] | max relative difference | tolerance | met |")
    lines.append("|---:|:---|:---|---:|---:|:---|")
    for figure, residual in fit_residuals(cal.runs).items():
        fit = paper.FITS[figure]
        worst = float(np.max(np.abs(residual)))
        met = "yes" if worst <= fit.tolerance else "NO"
        lines.append(
            f"| {figure} | {fit.variable} | {fit.window[0]:g} to {fit.window[1]:g} | {worst:.2%}"
            f" | {fit.tolerance:.0%} | {met} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------
# The parameter-set file
# --------------------------------------------------------------------------

_FILE_HEADER = """\
# Written by `python -m quadfmu.calibration --write`; the derivation is in docs/calibration.md.
name = "paper"
title = "Calibrated to the published curve fits of Benić, Piljek, Kotarski (2016)"
source = "Benić Z., Piljek P., Kotarski D., Mathematical modelling of unmanned aerial vehicles \
with four rotors, Interdisciplinary Description of Complex Systems 14(1), 88-100, 2016"

[parameters]
"""


def _toml_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def parameter_set_text(cal: Calibration) -> str:
    P = cal.parameters
    notes = parameter_notes(cal)
    lines = []
    for name, unit in ref.PARAMETER_UNITS.items():
        origin, note = notes[name]
        value = repr(getattr(P, name))
        lines.append(
            f"{name:<3} = {{ value = {value + ',':<23} unit = {_toml_string(unit) + ',':<9}"
            f" origin = {_toml_string(origin) + ',':<13} note = {_toml_string(note)} }}"
        )
    return _FILE_HEADER + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,
        prog="python -m quadfmu.calibration",
        description="Recompute the 'paper' parameter set and print its derivation.",
    )
    parser.add_argument(
        "--write", action="store_true", help=f"rewrite {PARAMETER_SET_PATH} with the result"
    )
    args = parser.parse_args(argv)
    cal = calibrate()
    sys.stdout.write(format_report(cal))
    if args.write:
        text = parameter_set_text(cal)
        if ref.Parameters.from_dict(_parse_values(text)) != cal.parameters:
            raise RuntimeError("the parameter-set text does not read back as the calibrated set")
        write_text_atomically(PARAMETER_SET_PATH, text)
        sys.stdout.write(f"\nwrote {PARAMETER_SET_PATH}\n")
    return 0


def _parse_values(text: str) -> dict[str, float]:
    import tomllib

    return {name: entry["value"] for name, entry in tomllib.loads(text)["parameters"].items()}


if __name__ == "__main__":
    sys.exit(main())
