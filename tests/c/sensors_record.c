/* Long records of the sensors' core for the statistics tests (tests/gnc/test_sensors_statistics.py),
 * taken in C: a 2-hour IMU record at 1 kHz is 7.2 million samples. The vehicle sits still and
 * level at home: f_B = [0 0 g], omega_B = 0. */
#include <stddef.h>

#include "sensors_core.h"

size_t record_params_size(void) { return sizeof(SensParams); }

static void still(SensTruth *truth)
{
    int i;
    for (i = 0; i < 3; ++i) truth->xi[i] = truth->xi_dot[i] = truth->omega_B[i] = truth->f_B[i] = 0.0;
    truth->f_B[2] = 9.81;
    truth->quat[0] = 1.0;
    truth->quat[1] = truth->quat[2] = truth->quat[3] = 0.0;
    truth->gps_enabled = 1;
}

/* n bins of `every` IMU samples each: out[b] = the bin's means of accelerometer x y z,
 * gyroscope x y z. */
void record_imu(const SensParams *par, long n, long every, double *out)
{
    SensDerived d;
    SensTruth truth;
    double mem[SENS_NMEM];
    long b, k;
    int i;
    still(&truth);
    sens_derive(par, &d);
    sens_start(par, &d, 0.0, mem);
    for (b = 0; b < n; ++b) {
        double sum[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        for (k = 0; k < every; ++k) {
            sens_advance(par, &d, &truth, (double)(b * every + k) / par->imu_rate, 1, mem);
            for (i = 0; i < 6; ++i) sum[i] += mem[SM_IMU + i];
        }
        for (i = 0; i < 6; ++i) out[6 * b + i] = sum[i] / (double)every;
    }
}

/* n GNSS fixes as measured (before the delay): out[k] = X Y Z of fix k. */
void record_gps(const SensParams *par, long n, double *out)
{
    SensDerived d;
    SensTruth truth;
    double mem[SENS_NMEM];
    long k;
    int i;
    still(&truth);
    sens_derive(par, &d);
    sens_start(par, &d, 0.0, mem);
    for (k = 0; k < n; ++k) {
        sens_advance(par, &d, &truth, (double)k / par->gps_rate, 1, mem);
        for (i = 0; i < 3; ++i) out[3 * k + i] = mem[SM_FIXES + FIX_N * (k % SENS_FIX_DEPTH) + i];
    }
}
