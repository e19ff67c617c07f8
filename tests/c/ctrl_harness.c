/* The controller core (fmu_src/core/ctrl_core.c) on the records of argv[1], for the same run built
 * for Linux and for Windows (under wine): tests/control/test_controller_core.py requires the two
 * output files to be equal byte for byte, as QuadController.fmu's results must be.
 *
 * The input: one CtrlParams (its bytes, the same layout on x86-64 Linux and Windows), then
 * records of psi, t, x[12], ref[4] (18 doubles). The output, per record: the LQR gain designed
 * for psi (K, u0: 52 doubles), then n[4], U[4] and the memory's integral[3] of one evaluation
 * with it and of one PID evaluation (11 doubles each). */
#include <stdio.h>
#include <string.h>

#include "ctrl_core.h"

int main(int argc, char **argv)
{
    CtrlParams p;
    double rec[18];
    FILE *in, *out;
    if (argc != 3) {
        fprintf(stderr, "usage: %s IN OUT\n", argv[0]);
        return 2;
    }
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (in == NULL || out == NULL || fread(&p, sizeof p, 1, in) != 1) {
        fprintf(stderr, "cannot read %s or write %s\n", argv[1], argv[2]);
        return 1;
    }
    while (fread(rec, sizeof rec, 1, in) == 1) {
        CtrlGain gain;
        CtrlMemory memory, next;
        double n[4], U[4];
        int mode;
        if (ctrl_design_lqr(&p, rec[0], &gain) != 0) return 3;
        fwrite(gain.K, sizeof gain.K, 1, out);
        fwrite(gain.u0, sizeof gain.u0, 1, out);
        for (mode = CTRL_MODE_LQR; mode <= CTRL_MODE_PID; ++mode) {
            p.mode = mode;
            memset(&memory, 0, sizeof memory);
            memory.t_last = rec[1] - 0.01;
            memory.has_t_last = 1;
            ctrl_evaluate(&p, &gain, &memory, rec[1], &rec[2], &rec[14], n, U, &next);
            fwrite(n, sizeof n, 1, out);
            fwrite(U, sizeof U, 1, out);
            fwrite(next.integral, sizeof next.integral, 1, out);
        }
    }
    return fclose(out) != 0 || ferror(in);
}
