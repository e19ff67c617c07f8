/*
 * Drives the estimator core (fmu_src/core/ekf_core.c) over a whole record with no FMI, for
 * tests/support/ekf_core_binding.py: n IMU periods of dt (ending at t0 + k dt), the held sensor outputs of each period in
 * `inputs`, the whole filter state after every `every`-th period into `states` (n / every of
 * them). One C call per flight keeps fifty seeds of a minute's flight cheap.
 */
#include <string.h>

#include "ekf_core.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

EXPORT long ekf_harness_memory_size(void) { return (long)sizeof(EkfState); }

EXPORT void ekf_harness_run(const EkfParams *par, double t0, long n, double dt,
                            const EkfInputs *inputs, long every, EkfState *states)
{
    EkfState s;
    long k;
    ekf_init(par, &s, t0);
    for (k = 0; k < n; ++k) {
        ekf_step(par, &s, &inputs[k], dt, t0 + (double)(k + 1) * dt);
        if ((k + 1) % every == 0) memcpy(&states[(k + 1) / every - 1], &s, sizeof s);
    }
}
