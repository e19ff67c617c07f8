/* The C runtime's own sin, cos, atan2, hypot, exp, log and sqrt on seeded arguments over the
 * ranges the FMUs meet, their bits written to argv[2] (argv[1] rows of 9 doubles). Built for
 * Linux (glibc) and for Windows (run under wine, the UCRT's), the two files show where the
 * C runtimes differ, which is why fmu_src/core/quad_math.h exists:
 *     python tests/core/test_quad_math.py --libm [N]                                      */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

static uint64_t state = 0x9e3779b97f4a7c15u;

static double uniform(void) /* [0, 1), xorshift64* */
{
    state ^= state >> 12;
    state ^= state << 25;
    state ^= state >> 27;
    return (double)((state * 2685821657736338717u) >> 11) * 0x1p-53;
}

int main(int argc, char **argv)
{
    const double pi = 3.14159265358979323846;
    long n, i;
    FILE *out;
    if (argc != 3) {
        fprintf(stderr, "usage: %s N OUT\n", argv[0]);
        return 2;
    }
    n = atol(argv[1]);
    out = fopen(argv[2], "wb");
    if (out == NULL) return 1;
    for (i = 0; i < n; ++i) {
        const double angle = (2.0 * uniform() - 1.0) * pi; /* an Euler angle, the yaw */
        const double u = 2.0 * uniform() - 1.0, v = 2.0 * uniform() - 1.0; /* entries of R */
        const double fx = (2.0 * uniform() - 1.0) * 50.0, fz = (2.0 * uniform() - 1.0) * 50.0;
        const double e = (2.0 * uniform() - 1.0) * 50.0;
        const double mantissa = 1.0 + uniform(); /* apart: arguments' order is unspecified */
        const double l = ldexp(mantissa, (int)(uniform() * 66.0) - 33); /* exact */
        const double r[9] = {sin(0.5 * angle), cos(0.5 * angle), sin(angle), cos(angle),
                             atan2(u, v), hypot(fx, fz), exp(e), log(l), sqrt(l)};
        if (fwrite(r, sizeof r, 1, out) != 1) return 1;
    }
    return fclose(out) != 0;
}
