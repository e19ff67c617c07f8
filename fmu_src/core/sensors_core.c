/* The sensors' core; see sensors_core.h and docs/sensors.md. */
#include "sensors_core.h"

#include <float.h>
#include <math.h>
#include <stddef.h>

#include "quad_math.h"
#include "quad_model.h"

#define SENS_DEG 0.017453292519943295 /* pi/180 */

/* A sample index k is on or before t when k/rate <= t up to this fraction of a sample:
 * communication points t0 + k*h differ from k/rate in their last bits. */
#define SENS_CLOCK_SLACK 1e-6

/* WGS-84 (NIMA TR8350.2): semi-major axis [m] and flattening. */
#define WGS84_A 6378137.0
#define WGS84_F (1.0 / 298.257223563)

/* ISA (ISO 2533:1975) up to 20 km: sea-level pressure [Pa] and temperature [K], the
 * troposphere's lapse rate [K/m] up to 11 km, g0 [m/s^2], the specific gas constant of air
 * [J/(kg K)]. */
#define ISA_P0 101325.0
#define ISA_T0 288.15
#define ISA_LAPSE 0.0065
#define ISA_H11 11000.0
#define ISA_G0 9.80665
#define ISA_R 287.05287

/* The barometer's measuring range [Pa]: MS5611-01BA03's 10 to 1200 mbar. */
#define BARO_P_MIN 1000.0
#define BARO_P_MAX 120000.0

/* ---- the generator: xoshiro256** (Blackman and Vigna 2018), seeded by SplitMix64 -------- */

typedef struct {
    uint64_t s[4];
} SensRng;

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t rng_next(SensRng *r)
{
    uint64_t *s = r->s;
    const uint64_t out = rotl(s[1] * 5u, 7) * 9u, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return out;
}

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15u);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9u;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebu;
    return z ^ (z >> 31);
}

/* Stream `stream` of a seed: SplitMix64 from seed * 256 + stream. */
static void rng_seed(SensRng *r, int seed, int stream)
{
    uint64_t x = ((uint64_t)(uint32_t)seed << 8) | (uint64_t)stream;
    int j;
    for (j = 0; j < 4; ++j) r->s[j] = splitmix64(&x);
}

/* Uniform on [0, 1) in steps of 2^-53. */
static double rng_uniform(SensRng *r) { return (double)(rng_next(r) >> 11) * 0x1p-53; }

/* n standard normals (n even), pairs by Marsaglia's polar method: +, -, *, /, sqrt and
 * qm_log only, so the same bits everywhere. */
static void rng_normals(SensRng *r, double *out, int n)
{
    int i;
    for (i = 0; i < n; i += 2) {
        double u, v, s, f;
        do {
            u = 2.0 * rng_uniform(r) - 1.0;
            v = 2.0 * rng_uniform(r) - 1.0;
            s = u * u + v * v;
        } while (s >= 1.0 || s == 0.0);
        f = sqrt(-2.0 * qm_log(s) / s);
        out[i] = u * f;
        out[i + 1] = v * f;
    }
}

static void rng_load(const double mem[SENS_NMEM], int stream, SensRng *r)
{
    const double *h = &mem[SM_RNG + 8 * stream];
    int j;
    for (j = 0; j < 4; ++j) r->s[j] = ((uint64_t)h[2 * j] << 32) | (uint64_t)h[2 * j + 1];
}

static void rng_store(const SensRng *r, int stream, double mem[SENS_NMEM])
{
    double *h = &mem[SM_RNG + 8 * stream];
    int j;
    for (j = 0; j < 4; ++j) {
        h[2 * j] = (double)(r->s[j] >> 32);
        h[2 * j + 1] = (double)(r->s[j] & 0xffffffffu);
    }
}

/* ---- parameters and what follows from them ------------------------------------------- */

const char *sens_params_refusal(const SensParams *par)
{
    if (par->gps_latency * par->gps_rate > SENS_FIX_DEPTH - 2)
        return "gps_latency * gps_rate must be <= 14: the delay line holds 16 fixes";
    return NULL;
}

/* Bias b_k+1 = phi b_k + q w_k of a random walk (tau = 0) or a first-order Gauss-Markov
 * process of stationary variance walk^2 tau / 2, sampled at rate. */
static void bias_coefficients(double walk, double tau, double rate, double *phi, double *q)
{
    if (tau > 0.0) {
        *phi = qm_exp(-1.0 / (rate * tau));
        *q = walk * sqrt(0.5 * tau * (1.0 - *phi * *phi));
    } else {
        *phi = 1.0;
        *q = walk * sqrt(1.0 / rate);
    }
}

/* A triad's coefficients and its per-seed draws: turn-on biases, scale factors,
 * misalignments (12 normals, in that order), from the start of its stream. */
static void derive_channel(const SensChannelParams *cp, double rate, int stream, int seed,
                           SensChannel *ch, uint64_t start[4])
{
    static const int ROW[6] = {0, 0, 1, 1, 2, 2}, COL[6] = {1, 2, 0, 2, 0, 1};
    double n[12];
    SensRng r;
    int i, j;
    rng_seed(&r, seed, stream);
    rng_normals(&r, n, stream == SENS_BARO ? 2 : 12);
    ch->sigma = cp->noise * sqrt(rate);
    bias_coefficients(cp->walk, cp->tau, rate, &ch->phi, &ch->q);
    for (i = 0; i < 3; ++i) ch->bias_on[i] = 0.0;
    for (i = 0; i < 9; ++i) ch->M[i] = 0.0;
    if (stream == SENS_BARO) {
        ch->bias_on[0] = cp->bias_sigma * n[0];
        ch->M[0] = 1.0;
    } else {
        for (i = 0; i < 3; ++i) {
            ch->bias_on[i] = cp->bias_sigma * n[i];
            ch->M[4 * i] = 1.0;
        }
        for (i = 0; i < 6; ++i) ch->M[3 * ROW[i] + COL[i]] = cp->misalign_sigma * n[6 + i];
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j) ch->M[3 * i + j] *= 1.0 + cp->scale_sigma * n[3 + j];
    }
    for (i = 0; i < 4; ++i) start[i] = r.s[i];
}

void sens_derive(const SensParams *par, SensDerived *d)
{
    double slat, clat, slon, clon, sdec, cdec, sinc, cinc, N, e2, n[4];
    SensRng r;
    int i;
    derive_channel(&par->accel, par->imu_rate, SENS_ACCEL, par->seed, &d->accel,
                   d->rng_start[SENS_ACCEL]);
    derive_channel(&par->gyro, par->imu_rate, SENS_GYRO, par->seed, &d->gyro,
                   d->rng_start[SENS_GYRO]);
    derive_channel(&par->baro, par->baro_rate, SENS_BARO, par->seed, &d->baro,
                   d->rng_start[SENS_BARO]);
    derive_channel(&par->mag, par->mag_rate, SENS_MAG, par->seed, &d->mag,
                   d->rng_start[SENS_MAG]);
    /* GNSS: its error at the start, drawn from the stationary distribution (4 normals). */
    rng_seed(&r, par->seed, SENS_GPS);
    rng_normals(&r, n, 4);
    d->gps_error_start[0] = par->gps_pos_sigma_h * n[0];
    d->gps_error_start[1] = par->gps_pos_sigma_h * n[1];
    d->gps_error_start[2] = par->gps_pos_sigma_v * n[2];
    for (i = 0; i < 4; ++i) d->rng_start[SENS_GPS][i] = r.s[i];
    d->gps_phi = par->gps_pos_tau > 0.0 ? qm_exp(-1.0 / (par->gps_rate * par->gps_pos_tau)) : 0.0;
    d->gps_q_h = par->gps_pos_sigma_h * sqrt(1.0 - d->gps_phi * d->gps_phi);
    d->gps_q_v = par->gps_pos_sigma_v * sqrt(1.0 - d->gps_phi * d->gps_phi);

    /* Earth's field in ENU: horizontal part toward the declination, east of north; the
     * inclination below the horizontal. */
    qm_sincos(par->mag_declination * SENS_DEG, &sdec, &cdec);
    qm_sincos(par->mag_inclination * SENS_DEG, &sinc, &cinc);
    d->m_E[0] = par->mag_intensity * cinc * sdec;
    d->m_E[1] = par->mag_intensity * cinc * cdec;
    d->m_E[2] = -par->mag_intensity * sinc;

    /* Home on WGS-84 and the ENU axes there, in ECEF. */
    qm_sincos(par->lat0 * SENS_DEG, &slat, &clat);
    qm_sincos(par->lon0 * SENS_DEG, &slon, &clon);
    e2 = WGS84_F * (2.0 - WGS84_F);
    N = WGS84_A / sqrt(1.0 - e2 * slat * slat);
    d->home_ecef[0] = (N + par->alt0) * clat * clon;
    d->home_ecef[1] = (N + par->alt0) * clat * slon;
    d->home_ecef[2] = (N * (1.0 - e2) + par->alt0) * slat;
    d->enu_to_ecef[0] = -slon;
    d->enu_to_ecef[3] = clon;
    d->enu_to_ecef[6] = 0.0;
    d->enu_to_ecef[1] = -slat * clon;
    d->enu_to_ecef[4] = -slat * slon;
    d->enu_to_ecef[7] = clat;
    d->enu_to_ecef[2] = clat * clon;
    d->enu_to_ecef[5] = clat * slon;
    d->enu_to_ecef[8] = slat;
}

/* ---- clocks ------------------------------------------------------------------------- */

/* The first sample index with t_k >= t (up to the slack). */
static double first_at_or_after(double t, double rate)
{
    return ceil(t * rate - SENS_CLOCK_SLACK) + 0.0; /* + 0.0: index 0, not -0 */
}

/* The first sample index with t_k > t (up to the slack). */
static double first_after(double t, double rate)
{
    return floor(t * rate + SENS_CLOCK_SLACK) + 1.0;
}

static const int NEXT_OF[4] = {SM_NEXT_IMU, SM_NEXT_BARO, SM_NEXT_MAG, SM_NEXT_GPS};

static double rate_of(const SensParams *par, int sensor)
{
    const double rates[4] = {par->imu_rate, par->baro_rate, par->mag_rate, par->gps_rate};
    return rates[sensor];
}

void sens_start(const SensParams *par, const SensDerived *d, double t0, double mem[SENS_NMEM])
{
    int i;
    SensRng r;
    for (i = 0; i < SENS_NMEM; ++i) mem[i] = 0.0;
    for (i = 0; i < 4; ++i) mem[NEXT_OF[i]] = first_at_or_after(t0, rate_of(par, i));
    for (i = 0; i < SENS_STREAMS; ++i) {
        int j;
        for (j = 0; j < 4; ++j) r.s[j] = d->rng_start[i][j];
        rng_store(&r, i, mem);
    }
    for (i = 0; i < 3; ++i) mem[SM_GPS_ERROR + i] = d->gps_error_start[i];
}

double sens_samples_in(const SensParams *par, double t, double H)
{
    double most = 0.0;
    int i;
    for (i = 0; i < 4; ++i) {
        const double rate = rate_of(par, i);
        const double n = first_at_or_after(t + H, rate) - first_at_or_after(t, rate);
        if (n > most) most = n;
    }
    return most;
}

/* ---- the samples -------------------------------------------------------------------- */

/* A value the outputs can carry: a truth beyond any sensor's range (|x| near DBL_MAX, which
 * the inputs allow) saturates at +-DBL_MAX, and what that makes of inf - inf reads 0. */
static double finite_or_zero(double y)
{
    if (y != y) return 0.0;
    return y > DBL_MAX ? DBL_MAX : y < -DBL_MAX ? -DBL_MAX : y;
}

static double quantised(double y, double quantum)
{
    return quantum > 0.0 ? quantum * floor(y / quantum + 0.5) : y;
}

static double saturated(double y, double range)
{
    if (range <= 0.0) return y;
    return y > range ? range : y < -range ? -range : y;
}

/* One sample of a channel of `axes` axes (3, or the barometer's 1): the stream's normals
 * for it (white noise, then the bias's increments) are drawn whether the errors are on or
 * not, so that switching one sensor's errors changes no later draw of its own. */
static void channel_sample(const SensParams *par, const SensChannelParams *cp,
                           const SensChannel *ch, int axes, int stream, const double truth[3],
                           double bias[], double mem[SENS_NMEM], double out[])
{
    double n[6];
    SensRng r;
    int i;
    rng_load(mem, stream, &r);
    rng_normals(&r, n, 2 * axes);
    rng_store(&r, stream, mem);
    for (i = 0; i < axes; ++i) {
        double y;
        if (!par->errors) {
            out[i] = finite_or_zero(truth[i]);
            continue;
        }
        y = axes == 1 ? truth[0]
                      : ch->M[3 * i] * truth[0] + ch->M[3 * i + 1] * truth[1] +
                            ch->M[3 * i + 2] * truth[2];
        y += ch->bias_on[i] + bias[i] + ch->sigma * n[i];
        bias[i] = ch->phi * bias[i] + ch->q * n[axes + i];
        out[i] = finite_or_zero(saturated(quantised(y, cp->quantum), cp->range));
    }
}

/* R^T v with R of the quaternion (eq. 7). */
static void to_body(const double quat[4], const double v[3], double out[3])
{
    double R[9];
    int i;
    quad_rotation_matrix(quat, R);
    for (i = 0; i < 3; ++i) out[i] = R[i] * v[0] + R[3 + i] * v[1] + R[6 + i] * v[2];
}

static void imu_sample(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                       double mem[SENS_NMEM])
{
    channel_sample(par, &par->accel, &d->accel, 3, SENS_ACCEL, truth->f_B,
                   &mem[SM_BIAS_ACCEL], mem, &mem[SM_IMU]);
    channel_sample(par, &par->gyro, &d->gyro, 3, SENS_GYRO, truth->omega_B,
                   &mem[SM_BIAS_GYRO], mem, &mem[SM_IMU + 3]);
}

static void baro_sample(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                        double mem[SENS_NMEM])
{
    double p[3], y;
    p[0] = sens_isa_pressure(par->alt0 + truth->xi[2]);
    channel_sample(par, &par->baro, &d->baro, 1, SENS_BARO, p, &mem[SM_BIAS_BARO], mem, &y);
    if (par->errors) y = y < BARO_P_MIN ? BARO_P_MIN : y > BARO_P_MAX ? BARO_P_MAX : y;
    mem[SM_BARO_P] = y;
}

static void mag_sample(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                       double mem[SENS_NMEM])
{
    double m_B[3];
    to_body(truth->quat, d->m_E, m_B);
    channel_sample(par, &par->mag, &d->mag, 3, SENS_MAG, m_B, &mem[SM_BIAS_MAG], mem,
                   &mem[SM_MAG]);
}

/* Fix k, measured at t_k, into the delay line as the outputs will show it once reported:
 * the measurement (FIX_VALID 1), or in an outage the fix before it held (FIX_VALID 2; 0 while
 * there has been none). */
static void gps_sample(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                       double k, double mem[SENS_NMEM])
{
    const long slot = (long)fmod(k, (double)SENS_FIX_DEPTH);
    double *fix = &mem[SM_FIXES + FIX_N * ((slot + SENS_FIX_DEPTH) % SENS_FIX_DEPTH)];
    const double *before =
        &mem[SM_FIXES + FIX_N * ((slot + SENS_FIX_DEPTH - 1) % SENS_FIX_DEPTH)];
    double *e = &mem[SM_GPS_ERROR], n[10], y[6];
    const double noise[3] = {par->gps_pos_noise_h, par->gps_pos_noise_h, par->gps_pos_noise_v};
    const double vnoise[3] = {par->gps_vel_noise_h, par->gps_vel_noise_h, par->gps_vel_noise_v};
    const double q[3] = {d->gps_q_h, d->gps_q_h, d->gps_q_v};
    SensRng r;
    int i;
    rng_load(mem, SENS_GPS, &r);
    rng_normals(&r, n, 10);
    rng_store(&r, SENS_GPS, mem);
    for (i = 0; i < 3; ++i) {
        y[i] = truth->xi[i];
        y[3 + i] = truth->xi_dot[i];
        if (par->errors) {
            y[i] += e[i] + noise[i] * n[3 + i];
            y[3 + i] += vnoise[i] * n[6 + i];
            e[i] = d->gps_phi * e[i] + q[i] * n[i];
        }
    }
    if (truth->gps_enabled) {
        for (i = 0; i < 6; ++i) fix[i] = finite_or_zero(y[i]);
        fix[FIX_VALID] = 1.0;
        fix[FIX_TIME] = k / par->gps_rate;
    } else {
        for (i = 0; i < FIX_N; ++i) fix[i] = before[i];
        if (fix[FIX_VALID] != 0.0) fix[FIX_VALID] = 2.0;
    }
}

void sens_advance(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                  double t, int inclusive, double mem[SENS_NMEM])
{
    int i;
    for (i = 0; i < 4; ++i) {
        const double rate = rate_of(par, i);
        const double end = inclusive ? first_after(t, rate) : first_at_or_after(t, rate);
        double *next = &mem[NEXT_OF[i]];
        for (; *next < end; *next += 1.0) {
            switch (i) {
            case 0: imu_sample(par, d, truth, mem); break;
            case 1: baro_sample(par, d, truth, mem); break;
            case 2: mag_sample(par, d, truth, mem); break;
            default: gps_sample(par, d, truth, *next, mem);
            }
        }
    }
}

/* ---- outputs ------------------------------------------------------------------------ */

double sens_isa_pressure(double h)
{
    const double n = ISA_G0 / (ISA_R * ISA_LAPSE);
    const double T11 = ISA_T0 - ISA_LAPSE * ISA_H11;
    if (h <= ISA_H11) return ISA_P0 * qm_exp(n * qm_log(1.0 - ISA_LAPSE * h / ISA_T0));
    return ISA_P0 * qm_exp(n * qm_log(T11 / ISA_T0)) *
           qm_exp(-ISA_G0 * (h - ISA_H11) / (ISA_R * T11));
}

double sens_isa_altitude(double p)
{
    const double n = ISA_G0 / (ISA_R * ISA_LAPSE);
    const double T11 = ISA_T0 - ISA_LAPSE * ISA_H11;
    const double p11 = ISA_P0 * qm_exp(n * qm_log(T11 / ISA_T0));
    if (p >= p11) return ISA_T0 / ISA_LAPSE * (1.0 - qm_exp(qm_log(p / ISA_P0) / n));
    return ISA_H11 - ISA_R * T11 / ISA_G0 * qm_log(p / p11);
}

void sens_geodetic(const SensDerived *d, const double xi[3], double *lat, double *lon,
                   double *alt)
{
    const double e2 = WGS84_F * (2.0 - WGS84_F);
    double x[3], p, phi, s = 0.0, c = 1.0, N = WGS84_A;
    int i, it;
    for (i = 0; i < 3; ++i)
        x[i] = d->home_ecef[i] + d->enu_to_ecef[3 * i] * xi[0] +
               d->enu_to_ecef[3 * i + 1] * xi[1] + d->enu_to_ecef[3 * i + 2] * xi[2];
    p = qm_hypot(x[0], x[1]);
    /* phi = atan2(z + e2 N sin(phi), p), a contraction by ~e2 per pass: six passes reach
     * rounding anywhere below 10^5 m. */
    phi = qm_atan2(x[2], p * (1.0 - e2));
    for (it = 0; it < 6; ++it) {
        qm_sincos(phi, &s, &c);
        N = WGS84_A / sqrt(1.0 - e2 * s * s);
        phi = qm_atan2(x[2] + e2 * N * s, p);
    }
    qm_sincos(phi, &s, &c);
    N = WGS84_A / sqrt(1.0 - e2 * s * s);
    *lat = finite_or_zero(phi / SENS_DEG);
    *lon = finite_or_zero(qm_atan2(x[1], x[0]) / SENS_DEG);
    *alt = finite_or_zero(p * c + x[2] * s - WGS84_A * WGS84_A / N);
}

void sens_outputs(const SensParams *par, const SensDerived *d, const double mem[SENS_NMEM],
                  double t0, double t, SensOutputs *out)
{
    const double gps_first = first_at_or_after(t0, par->gps_rate);
    const double k = floor((t - par->gps_latency) * par->gps_rate + SENS_CLOCK_SLACK);
    const double imu_first = first_at_or_after(t0, par->imu_rate);
    int i;
    for (i = 0; i < 3; ++i) {
        out->imu_a[i] = mem[SM_IMU + i];
        out->imu_g[i] = mem[SM_IMU + 3 + i];
        out->mag[i] = mem[SM_MAG + i];
    }
    out->imu_time = mem[SM_NEXT_IMU] > imu_first ? (mem[SM_NEXT_IMU] - 1.0) / par->imu_rate : 0.0;
    out->baro_p = mem[SM_BARO_P];
    out->baro_alt = mem[SM_NEXT_BARO] > first_at_or_after(t0, par->baro_rate)
                        ? finite_or_zero(sens_isa_altitude(mem[SM_BARO_P]))
                        : 0.0;
    for (i = 0; i < 3; ++i) out->gps_xi[i] = out->gps_xi_dot[i] = 0.0;
    out->gps_lat = out->gps_lon = out->gps_alt = out->gps_fix = out->gps_time = 0.0;
    if (k >= gps_first && k < mem[SM_NEXT_GPS]) {
        const long slot = (long)fmod(k, (double)SENS_FIX_DEPTH);
        const double *fix = &mem[SM_FIXES + FIX_N * ((slot + SENS_FIX_DEPTH) % SENS_FIX_DEPTH)];
        if (fix[FIX_VALID] != 0.0) {
            for (i = 0; i < 3; ++i) {
                out->gps_xi[i] = fix[FIX_X + i];
                out->gps_xi_dot[i] = fix[FIX_XDOT + i];
            }
            sens_geodetic(d, out->gps_xi, &out->gps_lat, &out->gps_lon, &out->gps_alt);
            out->gps_fix = fix[FIX_VALID] == 1.0 ? 1.0 : 0.0;
            out->gps_time = fix[FIX_TIME];
        }
    }
}

/* ---- FMU states read back ----------------------------------------------------------- */

static int is_whole(double x, double limit) { return fabs(x) <= limit && floor(x) == x; }

int sens_memory_is_valid(const double mem[SENS_NMEM])
{
    int i, stream;
    for (i = 0; i < SENS_NMEM; ++i)
        if (!isfinite(mem[i])) return 0;
    for (i = 0; i < 4; ++i)
        if (!is_whole(mem[NEXT_OF[i]], 0x1p52)) return 0;
    for (stream = 0; stream < SENS_STREAMS; ++stream) {
        int nonzero = 0;
        for (i = 0; i < 8; ++i) {
            const double h = mem[SM_RNG + 8 * stream + i];
            if (!(is_whole(h, 4294967295.0) && h >= 0.0)) return 0;
            if (h != 0.0) nonzero = 1;
        }
        if (!nonzero) return 0; /* xoshiro's one state that never leaves zero */
    }
    for (i = 0; i < SENS_FIX_DEPTH; ++i) {
        const double v = mem[SM_FIXES + FIX_N * i + FIX_VALID];
        if (v != 0.0 && v != 1.0 && v != 2.0) return 0;
    }
    return 1;
}
