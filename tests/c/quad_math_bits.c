/* For each pair (a, b) of doubles read from argv[1], writes qm_atan2(a, b), qm_sin(a), qm_cos(a),
 * qm_hypot(a, b), qm_atan2_try's result and whether it decided (1.0 or 0.0) to argv[2]: built for Linux and for Windows (run under wine), the two
 * files must be equal byte for byte (tests/core/test_quad_math.py). */
#include <stdio.h>

#include "quad_math.h"

int main(int argc, char **argv)
{
    FILE *in, *out;
    double ab[2];
    if (argc != 3) {
        fprintf(stderr, "usage: %s IN OUT\n", argv[0]);
        return 2;
    }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (in == NULL || out == NULL) {
        fprintf(stderr, "cannot open %s or %s\n", argv[1], argv[2]);
        return 1;
    }
    while (fread(ab, sizeof ab, 1, in) == 1) {
        double fast;
        const double decided = qm_atan2_try(ab[0], ab[1], &fast);
        const double r[6] = {qm_atan2(ab[0], ab[1]), qm_sin(ab[0]), qm_cos(ab[0]),
                             qm_hypot(ab[0], ab[1]), fast, decided};
        if (fwrite(r, sizeof r, 1, out) != 1) return 1;
    }
    return fclose(out) != 0 || ferror(in);
}
