"""Linearise the paper's quadcopter at hover and design an LQR from it.

Prints A and B of the hybrid model (eq. 27) at hover with rotor-speed inputs, the same B in
controls U1..U4, the LQR gain designed from the latter with quadfmu.control's default
weights, and the closed loop's eigenvalues.

    python examples/linearize_hover.py
"""

import numpy as np

import quadfmu
from quadfmu.control import LQR


def show(title, matrix, rows, columns):
    """Print a matrix with its row and column names; rounding noise (below 1e-9 of the
    largest entry) prints as '.' like an exact zero."""
    tiny = 1e-9 * np.max(np.abs(matrix))
    print(f"\n{title}")
    print(" " * 6 + "".join(f"{c:>10}" for c in columns))
    for name, row in zip(rows, matrix, strict=True):
        print(f"{name:>6}" + "".join(f"{v:10.4g}" if abs(v) > tiny else f"{'.':>10}" for v in row))


def main():
    lin = quadfmu.linearize("paper")  # hover, hybrid state, rpm inputs
    print(f"hover at {lin.u0[0]:.1f} rpm on every rotor; |f(x0, u0)| = "
          f"{np.max(np.abs(lin.f0)):.1e} (an equilibrium)")
    show("A (hybrid state)", lin.A, lin.states, lin.states)
    show("B (per rpm)", lin.B, lin.states, lin.inputs)

    lqr = LQR("paper")  # designs from quadfmu.linearize(..., inputs="U")
    show("B (per N, N.m)", lqr.model.B, lqr.model.states, lqr.model.inputs)
    show("LQR gain K (U - U0 = -K (x - x_s))", lqr.K, lqr.model.inputs, lqr.model.states)
    closed = np.linalg.eigvals(lqr.model.A - lqr.model.B @ lqr.K)
    closed = closed[np.argsort(-closed.real)]
    print("\nclosed-loop eigenvalues (1/s):")
    print("  " + "  ".join(f"{z.real:.2f}{z.imag:+.2f}j" for z in closed))
    print(f"slowest time constant: {-1.0 / closed.real.max():.2f} s")


if __name__ == "__main__":
    main()
