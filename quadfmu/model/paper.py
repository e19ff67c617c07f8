"""Table 1 and the published curve fits of Benić, Piljek and Kotarski (2016).

The paper gives its results only as plots (Figs. 5-14) and, for five of them,
a polynomial fitted to the simulated curve. Those polynomials are the only
numbers we can hold the model to. Their exponents are garbled in print
("4e^{-0,5x}"); they are read here as powers of ten ("4e-5·x").

Time is in s; angles of the fits are in degrees, positions in m. The
simulation (quadfmu.reference) works in SI units, so angles are converted
with `to_fit_unit` before any comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Table 1: case -> rotor speeds (n1, n2, n3, n4) in rpm.
CASES: dict[int, tuple[float, float, float, float]] = {
    1: (3760.0, 3760.0, 3760.0, 3760.0),  # hover: only U1 != 0
    2: (3760.0, 3759.0, 3760.0, 3761.0),  # U2 > 0: roll
    3: (3759.0, 3760.0, 3761.0, 3760.0),  # U3 > 0: pitch
    4: (3759.0, 3761.0, 3759.0, 3761.0),  # U4 > 0: yaw
}

# Rotor speed at which the vehicle hovers in case 1, rpm.
HOVER_RPM = 3760.0

# Slack when testing whether a communication point lies in a fit's window, s:
# far below any communication step, far above the rounding of k·step.
_WINDOW_SLACK = 1e-9


@dataclass(frozen=True)
class Fit:
    """A published polynomial approximation y(t) of one simulated curve."""

    figure: int
    variable: str  # output name in quadfmu.reference.OUTPUT_NAMES
    case: int  # Table 1 case the curve belongs to
    unit: str  # unit of y: "deg" or "m"
    coefficients: tuple[float, ...]  # highest power of t first, t in s
    window: tuple[float, float]  # (t_start, t_end) in s where the model is held to the fit
    tolerance: float  # largest relative difference accepted inside the window
    printed: str  # the polynomial as printed in the paper, for reference


# Angles are held to 5 % and positions to 10 %, each only where the curve is
# well away from zero (the relative difference of a curve passing through
# zero is meaningless): angles from 2 s, positions from 3 s, both to 5 s.
_ANGLE_WINDOW, _ANGLE_TOLERANCE = (2.0, 5.0), 0.05
_POSITION_WINDOW, _POSITION_TOLERANCE = (3.0, 5.0), 0.10

# Figures 5 to 14: (figure, output variable, short caption). Each shows the
# curves of all four cases. (The text calls Fig. 13 "Fig. 10" once.)
FIGURES: tuple[tuple[int, str, str], ...] = (
    (5, "U1", "controllable variable U1"),
    (6, "Z", "Z_E coordinate"),
    (7, "U2", "controllable variable U2"),
    (8, "phi", "roll angle phi"),
    (9, "Y", "Y_E coordinate"),
    (10, "U3", "controllable variable U3"),
    (11, "theta", "pitch angle theta"),
    (12, "X", "X_E coordinate"),
    (13, "U4", "controllable variable U4"),
    (14, "psi", "yaw angle psi"),
)

_VARIABLE_OF = {figure: variable for figure, variable, _ in FIGURES}


def _fit(figure: int, case: int, coefficients: tuple[float, ...], printed: str) -> Fit:
    """Figure `figure`'s fit to case `case`: its variable the figure's, an angle held in deg
    to the angles' window and tolerance, a position in m to the positions'."""
    variable = _VARIABLE_OF[figure]
    angle = variable in ("phi", "theta", "psi")
    return Fit(figure=figure, variable=variable, case=case, unit="deg" if angle else "m",
               coefficients=coefficients,
               window=_ANGLE_WINDOW if angle else _POSITION_WINDOW,
               tolerance=_ANGLE_TOLERANCE if angle else _POSITION_TOLERANCE, printed=printed)


FITS: dict[int, Fit] = {fit.figure: fit for fit in (
    _fit(8, 2, (1.2373, 4e-5, -1e-5), "y = 1,2373x^2 + 4e^{-0,5x} - 1,0e^{-0,5}"),
    _fit(9, 2, (-0.1706, 0.5234, -0.5295, 0.0928),
         "y = -0,1706x^3 + 0,5234x^2 - 0,5295x + 0,0928"),
    _fit(11, 3, (1.2097, -0.0859, 0.0127), "y = 1,2097x^2 - 0,0859x + 0,0127"),
    _fit(12, 3, (0.1687, -0.5381, 0.5628, -0.1059),
         "y = 0,1687x^3 - 0,5381x^2 + 0,5628x - 0,1059"),
    _fit(14, 4, (0.2211, 3e-5, -6e-6), "y = 0,2211x^2 + 3e^{-0,5x} - 6e^{-0,6}"),
)}


def evaluate(fit: Fit, t) -> np.ndarray:
    """The fit's polynomial at times t (s), in the fit's unit."""
    return np.polyval(fit.coefficients, np.asarray(t, dtype=float))


def to_fit_unit(fit: Fit, values_si) -> np.ndarray:
    """Convert simulated values from SI (rad or m) to the fit's unit (deg or m)."""
    values_si = np.asarray(values_si, dtype=float)
    if fit.unit == "deg":
        return np.degrees(values_si)
    if fit.unit == "m":
        return values_si
    raise ValueError(f"unknown unit {fit.unit!r} in the fit of figure {fit.figure}")


def in_window(fit: Fit, t) -> np.ndarray:
    """Mask of the times t (s) that lie in the fit's window, ends included."""
    t = np.asarray(t, dtype=float)
    start, end = fit.window
    return (t >= start - _WINDOW_SLACK) & (t <= end + _WINDOW_SLACK)


def relative_difference(fit: Fit, t, simulated_si) -> np.ndarray:
    """(simulated − fit) / fit at times t, the simulated values given in SI units."""
    expected = evaluate(fit, t)
    return (to_fit_unit(fit, simulated_si) - expected) / expected
