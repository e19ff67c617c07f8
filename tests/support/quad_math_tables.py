"""The constants of fmu_src/core/quad_math.h, computed with mpmath: each value as the double nearest
it (hi) and the double nearest what is left (lo), so hi + lo carries ~107 bits.

    python tests/support/quad_math_tables.py    # prints the C tables the header holds

tests/core/test_quad_math.py checks the header's constants against these."""
from __future__ import annotations

import mpmath

mpmath.mp.prec = 300

ATAN_STEPS = 64  # atan(k/64), k = 0..64
SINCOS_STEPS = 64  # sin(j/64), cos(j/64), j = 0..51 (pi/4 * 64 = 50.3)
SINCOS_ENTRIES = 52


def split(value) -> tuple[float, float]:
    hi = float(value)
    return hi, float(value - mpmath.mpf(hi))


def pi_parts() -> list[float]:
    """pi/2 as three 27-bit parts (k * part exact for k < 2^26) and a last full double."""
    rest, parts = mpmath.pi / 2, []
    for _ in range(3):
        exponent = int(mpmath.floor(mpmath.log(abs(rest), 2)))
        unit = mpmath.mpf(2) ** (exponent - 26)  # 27 significant bits
        part = mpmath.nint(rest / unit) * unit
        parts.append(float(part))
        rest -= part
    parts.append(float(rest))
    return parts


def constants() -> dict[str, object]:
    return {
        "atan": [split(mpmath.atan(mpmath.mpf(k) / ATAN_STEPS)) for k in range(ATAN_STEPS + 1)],
        "sincos": [(*split(mpmath.sin(mpmath.mpf(j) / SINCOS_STEPS)),
                    *split(mpmath.cos(mpmath.mpf(j) / SINCOS_STEPS)))
                   for j in range(SINCOS_ENTRIES)],
        "pi": split(mpmath.pi),
        "pi_2": split(mpmath.pi / 2),
        "2_pi": float(2 / mpmath.pi),
        "pi_2_parts": pi_parts(),
        "2pi": float(2 * mpmath.pi),
    }


def main() -> None:
    c = constants()
    print("/* atan(k/64): hi, lo */")
    for hi, lo in c["atan"]:
        print(f"    {{{hi.hex()}, {lo.hex()}}},")
    print("/* sin(j/64) hi, lo, cos(j/64) hi, lo */")
    for row in c["sincos"]:
        print("    {" + ", ".join(v.hex() for v in row) + "},")
    for key in ("pi", "pi_2"):
        print(key, [v.hex() for v in c[key]])
    print("2_pi", c["2_pi"].hex(), "2pi", c["2pi"].hex())
    print("pi_2_parts", [v.hex() for v in c["pi_2_parts"]])


if __name__ == "__main__":
    main()
