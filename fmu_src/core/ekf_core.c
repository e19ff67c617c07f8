/*
 * The error-state EKF of ekf_core.h. docs/estimation.md derives each block; the comments here
 * say only what the code does and why it is written that way.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ekf_core.h"
#include "quad_physics.h" /* R of eq. (7), Euler angles, quad_math.h's sin/cos/atan2 */

typedef char ekf_state_is_doubles[sizeof(EkfState) % sizeof(double) == 0 ? 1 : -1];

#define N EKF_N

/* ---- small vector helpers ------------------------------------------------------------ */

static void mat_vec(const double R[9], const double a[3], double out[3])
{
    int i;
    for (i = 0; i < 3; ++i) out[i] = R[3 * i] * a[0] + R[3 * i + 1] * a[1] + R[3 * i + 2] * a[2];
}

static void quat_multiply(const double a[4], const double b[4], double out[4])
{
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

/* q <- q * exp(rotation vector theta_B / 2): a rotation by theta_B in the B-frame, then
 * renormalised. A prediction's rotation is small (|omega| dt), where the Taylor series of
 * cos(a/2) and sin(a/2)/a to a^8 is exact to rounding (the next term < 3e-20 for a < 0.1) and
 * costs a tenth of quad_math.h's sin and cos; larger ones (an update's) use those. Either way
 * + - * / and sqrt only: the same bits on every platform. */
static void quat_rotate_body(double q[4], const double theta_B[3])
{
    const double a2 = theta_B[0] * theta_B[0] + theta_B[1] * theta_B[1] +
                      theta_B[2] * theta_B[2];
    double dq[4], out[4], k, norm;
    int i;
    if (a2 < 1e-2) {
        const double h2 = 0.25 * a2; /* (a/2)^2 */
        dq[0] = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0)));
        k = 0.5 * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0))));
    } else {
        const double angle = sqrt(a2);
        double sin_half;
        qm_sincos(0.5 * angle, &sin_half, &dq[0]);
        k = sin_half / angle;
    }
    for (i = 0; i < 3; ++i) dq[i + 1] = k * theta_B[i];
    quat_multiply(q, dq, out);
    norm = sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
    for (i = 0; i < 4; ++i) q[i] = out[i] / norm;
}

/* An angle into [-pi, pi] by whole turns (exact for the few turns the callers' differences
 * of atan2 values span). */
static double wrap_pi(double a)
{
    if (!isfinite(a)) return a;
    while (a > QUAD_PI) a -= 2.0 * QUAD_PI;
    while (a < -QUAD_PI) a += 2.0 * QUAD_PI;
    return a;
}

static int all_finite(const double *v, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void symmetrise(double P[N * N])
{
    int i, j;
    for (i = 0; i < N; ++i)
        for (j = i + 1; j < N; ++j) P[i * N + j] = P[j * N + i] = 0.5 * (P[i * N + j] + P[j * N + i]);
}

#include "ekf_align.h" /* the alignment */

/* ---- prediction --------------------------------------------------------------------- */

typedef struct {
    int row, col;
    double value;
} Entry;

/* P <- Phi P Phi^T + Q with Phi = I + E and E sparse: P + E P + (E P)^T + (E P) E^T. */
static void propagate_covariance(double P[N * N], const Entry *E, int nE, const double Q[N])
{
    static const double zero[N * N];
    double A[N * N], B[N * N];
    int e, i, j;
    memcpy(A, zero, sizeof A);
    for (e = 0; e < nE; ++e)
        for (j = 0; j < N; ++j) A[E[e].row * N + j] += E[e].value * P[E[e].col * N + j];
    for (i = 0; i < N; ++i)
        for (j = 0; j < N; ++j) B[i * N + j] = P[i * N + j] + A[i * N + j] + A[j * N + i];
    for (e = 0; e < nE; ++e)
        for (i = 0; i < N; ++i) B[i * N + E[e].row] += A[i * N + E[e].col] * E[e].value;
    for (i = 0; i < N; ++i) B[i * N + i] += Q[i];
    memcpy(P, B, sizeof B);
    symmetrise(P);
}

static void predict(const EkfParams *par, EkfState *s, const double imu[6], double dt)
{
    double R[9], a_B[3], w_B[3], a_E[3], dtheta[3], Q[N];
    Entry E[40];
    int nE = 0, i, j, slot;
    const double decay = dt / par->gps_bias_tau;
    for (i = 0; i < 3; ++i) {
        a_B[i] = imu[i] - s->ba[i];
        w_B[i] = imu[3 + i] - s->bg[i];
        dtheta[i] = w_B[i] * dt;
    }
    phys_rotation(s->q, R);
    mat_vec(R, a_B, a_E);
    a_E[2] -= par->g;

    /* The error-state transition, first order in dt (docs/estimation.md, eq. P1). */
    for (i = 0; i < 3; ++i) {
        E[nE++] = (Entry){EKF_DP + i, EKF_DV + i, dt};
        E[nE++] = (Entry){EKF_DTH + i, EKF_DBG + i, -dt};
        E[nE++] = (Entry){EKF_DBGPS + i, EKF_DBGPS + i, -decay};
        for (j = 0; j < 3; ++j) {
            /* dv' = -R [a_B]x dtheta - R db_a: column j of -R [a_B]x is R (e_j x a_B). */
            const double c[3] = {j == 0 ? 0.0 : (j == 1 ? a_B[2] : -a_B[1]),
                                 j == 1 ? 0.0 : (j == 0 ? -a_B[2] : a_B[0]),
                                 j == 2 ? 0.0 : (j == 0 ? a_B[1] : -a_B[0])};
            const double Rc = R[3 * i] * c[0] + R[3 * i + 1] * c[1] + R[3 * i + 2] * c[2];
            if (Rc != 0.0) E[nE++] = (Entry){EKF_DV + i, EKF_DTH + j, Rc * dt};
            E[nE++] = (Entry){EKF_DV + i, EKF_DBA + j, -R[3 * i + j] * dt};
        }
    }
    /* dtheta' = -[w_B]x dtheta */
    E[nE++] = (Entry){EKF_DTH + 0, EKF_DTH + 1, w_B[2] * dt};
    E[nE++] = (Entry){EKF_DTH + 0, EKF_DTH + 2, -w_B[1] * dt};
    E[nE++] = (Entry){EKF_DTH + 1, EKF_DTH + 0, -w_B[2] * dt};
    E[nE++] = (Entry){EKF_DTH + 1, EKF_DTH + 2, w_B[0] * dt};
    E[nE++] = (Entry){EKF_DTH + 2, EKF_DTH + 0, w_B[1] * dt};
    E[nE++] = (Entry){EKF_DTH + 2, EKF_DTH + 1, -w_B[0] * dt};

    /* Discrete process noise: white densities integrated over dt (docs/estimation.md). */
    for (i = 0; i < 3; ++i) {
        Q[EKF_DP + i] = 0.0;
        Q[EKF_DV + i] = par->accel_noise * par->accel_noise * dt;
        Q[EKF_DTH + i] = par->gyro_noise * par->gyro_noise * dt;
        Q[EKF_DBG + i] = par->gyro_bias_walk * par->gyro_bias_walk * dt;
        Q[EKF_DBA + i] = par->accel_bias_walk * par->accel_bias_walk * dt;
    }
    Q[EKF_DBGPS + 0] = Q[EKF_DBGPS + 1] = 2.0 * decay * par->gps_bias_sigma_h * par->gps_bias_sigma_h;
    Q[EKF_DBGPS + 2] = 2.0 * decay * par->gps_bias_sigma_v * par->gps_bias_sigma_v;
    Q[EKF_DBBARO] = par->baro_bias_walk * par->baro_bias_walk * dt;
    Q[EKF_DBPSI] = par->mag_heading_bias_walk * par->mag_heading_bias_walk * dt;
    propagate_covariance(s->P, E, nE, Q);

    /* The nominal state: the mean acceleration over dt, then the attitude. */
    for (i = 0; i < 3; ++i) {
        s->p[i] += s->v[i] * dt + 0.5 * a_E[i] * dt * dt;
        s->v[i] += a_E[i] * dt;
        s->bgps[i] *= 1.0 - decay;
    }
    quat_rotate_body(s->q, dtheta);

    slot = ((int)s->hist_head + 1) % EKF_HISTORY;
    for (i = 0; i < 3; ++i) {
        s->hist[slot][i] = s->p[i];
        s->hist[slot][3 + i] = s->v[i];
    }
    s->hist_head = slot;
    if (s->hist_count < EKF_HISTORY) s->hist_count += 1.0;
}

/* ---- updates ------------------------------------------------------------------------ */

/* One measurement row: up to seven non-zero entries of H. */
typedef struct {
    int n, col[7];
    double h[7];
    double innovation, variance; /* y = z - h(x), and the noise variance of z */
} Row;

static double hph(const double P[N * N], const Row *a, const Row *b)
{
    double sum = 0.0;
    int i, j;
    for (i = 0; i < a->n; ++i)
        for (j = 0; j < b->n; ++j) sum += a->h[i] * P[a->col[i] * N + b->col[j]] * b->h[j];
    return sum;
}

/* y^T S^-1 y for the m rows together (S = H P H^T + R), by Cholesky; -1 if S is not
 * positive definite. */
static double normalised_innovation(const double P[N * N], const Row *rows, int m)
{
    double L[6][6], z[6], nis = 0.0;
    int i, j, k;
    for (i = 0; i < m; ++i) {
        for (j = 0; j <= i; ++j) {
            double sum = hph(P, &rows[i], &rows[j]) + (i == j ? rows[i].variance : 0.0);
            for (k = 0; k < j; ++k) sum -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(sum > 0.0)) return -1.0;
                L[i][i] = sqrt(sum);
            } else {
                L[i][j] = sum / L[j][j];
            }
        }
    }
    for (i = 0; i < m; ++i) {
        double sum = rows[i].innovation;
        for (k = 0; k < i; ++k) sum -= L[i][k] * z[k];
        z[i] = sum / L[i][i];
        nis += z[i] * z[i];
    }
    return nis;
}

/* The stored past moves with the estimate, so that a fix is compared with the state of
 * gps_latency ago as it is known now. Left as predicted, a fix would meet the state from
 * before the previous fix's correction (one fix period is the latency by default) and fuse
 * that innovation again: the filter overreacted to the GNSS velocity's noise (1 deg of tilt
 * at 2.8 of its own sigma in the take-off, docs/estimation.md). The correction dx of now is
 * carried back over an age tau by the error dynamics to first order, Phi(tau)^-1 = I - F tau:
 * dp - tau dv, and dv + tau (R [a_B]x dtheta + R db_a). */
static void correct_history(const EkfParams *par, EkfState *s, const double dx[N])
{
    double R[9], a_B[3], back[3];
    int i, j, k;
    phys_rotation(s->q, R);
    for (i = 0; i < 3; ++i) a_B[i] = s->last_imu[i] - s->ba[i];
    for (i = 0; i < 3; ++i) {
        /* row i of R ([a_B]x dtheta + db_a), [a_B]x dtheta = a_B x dtheta */
        const double c[3] = {a_B[1] * dx[EKF_DTH + 2] - a_B[2] * dx[EKF_DTH + 1],
                             a_B[2] * dx[EKF_DTH + 0] - a_B[0] * dx[EKF_DTH + 2],
                             a_B[0] * dx[EKF_DTH + 1] - a_B[1] * dx[EKF_DTH + 0]};
        back[i] = 0.0;
        for (j = 0; j < 3; ++j) back[i] += R[3 * i + j] * (c[j] + dx[EKF_DBA + j]);
    }
    for (k = 0; k < (int)s->hist_count; ++k) {
        const int slot = ((int)s->hist_head - k + EKF_HISTORY) % EKF_HISTORY;
        const double tau = (double)k / par->imu_rate;
        for (i = 0; i < 3; ++i) {
            s->hist[slot][i] += dx[EKF_DP + i] - tau * dx[EKF_DV + i];
            s->hist[slot][3 + i] += dx[EKF_DV + i] + tau * back[i];
        }
    }
}

/* The gain of a heading row limited to the heading: its rotation and gyro bias parts along
 * u = R^T e_z (the rotation about Z_E in the B-frame), and the heading's own error b_psi;
 * nothing else. The heading depends on the tilt (the field is levelled with it) and H says
 * so, so that the covariance knows; but the field's own errors (hard and soft iron, an
 * inclination off) would pull roll and pitch through it, directly or through the states
 * correlated with them, which the GNSS then trades against the accelerometer bias along the
 * direction a hovering vehicle cannot observe (0.6 deg of tilt from the default
 * magnetometer alone; docs/estimation.md). */
static void limit_to_heading(const double u[3], double K[N])
{
    double kept[N] = {0};
    int i, base;
    for (base = EKF_DTH; base <= EKF_DBG; base += EKF_DBG - EKF_DTH) {
        const double along = K[base] * u[0] + K[base + 1] * u[1] + K[base + 2] * u[2];
        for (i = 0; i < 3; ++i) kept[base + i] = along * u[i];
    }
    kept[EKF_DBPSI] = K[EKF_DBPSI];
    memcpy(K, kept, sizeof kept);
}

/* The rows as sequential scalar updates (R diagonal: the same as one batch update), then
 * the error state injected into the nominal one and reset to zero. yaw_axis: NULL, or u of
 * limit_to_heading, whose gain is not the optimal one: then P takes Joseph's form,
 * P - K a^T - a K^T + S K K^T with a = P h, which holds for any gain. */
static void fuse(const EkfParams *par, EkfState *s, const Row *rows, int m,
                 const double *yaw_axis)
{
    double dx[N] = {0}, PH[N], K[N], S, r;
    int i, j, k, r_i;
    for (r_i = 0; r_i < m; ++r_i) {
        const Row *row = &rows[r_i];
        for (i = 0; i < N; ++i) {
            PH[i] = 0.0;
            for (k = 0; k < row->n; ++k) PH[i] += s->P[i * N + row->col[k]] * row->h[k];
        }
        S = row->variance;
        r = row->innovation;
        for (k = 0; k < row->n; ++k) {
            S += row->h[k] * PH[row->col[k]];
            r -= row->h[k] * dx[row->col[k]];
        }
        if (!(S > 0.0)) continue; /* nothing to learn from this row (a degenerate P) */
        for (i = 0; i < N; ++i) K[i] = PH[i] / S;
        if (yaw_axis != NULL) limit_to_heading(yaw_axis, K);
        for (i = 0; i < N; ++i) dx[i] += K[i] * r;
        for (i = 0; i < N; ++i)
            for (j = 0; j < N; ++j)
                s->P[i * N + j] += yaw_axis == NULL ? -PH[i] * K[j]
                                                    : S * K[i] * K[j] - K[i] * PH[j] - PH[i] * K[j];
    }
    symmetrise(s->P);
    for (i = 0; i < N; ++i) s->P[i * N + i] = fmax(s->P[i * N + i], 0.0);
    for (i = 0; i < 3; ++i) {
        s->p[i] += dx[EKF_DP + i];
        s->v[i] += dx[EKF_DV + i];
        s->bg[i] += dx[EKF_DBG + i];
        s->ba[i] += dx[EKF_DBA + i];
        s->bgps[i] += dx[EKF_DBGPS + i];
    }
    s->bbaro += dx[EKF_DBBARO];
    s->bpsi += dx[EKF_DBPSI];
    quat_rotate_body(s->q, &dx[EKF_DTH]);
    correct_history(par, s, dx);
}

/* One row fused if its normalised innovation passes the gate, else counted in *rejected. */
static void fuse_gated(const EkfParams *par, EkfState *s, const Row *row, double gate,
                       double *rejected, const double *yaw_axis)
{
    const double nis = normalised_innovation(s->P, row, 1);
    if (nis < 0.0 || nis > gate) {
        *rejected += 1.0;
        return;
    }
    fuse(par, s, row, 1, yaw_axis);
}

static Row row1(int col, double innovation, double variance)
{
    Row row = {1, {col, 0, 0, 0, 0, 0, 0}, {1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}, innovation,
               variance};
    return row;
}

static int differs(const double *a, const double *b, int n)
{
    return memcmp(a, b, (size_t)n * sizeof *a) != 0;
}

/* Fixes that keep failing the gate mean the estimate, not the fixes, went astray (a filter
 * is never better than its model): position and velocity taken from the fix (less the GNSS
 * error estimate and the innovation's lag), their covariance the fix's, uncorrelated. */
static void reset_to_fix(const EkfParams *par, EkfState *s, const Row rows[6])
{
    int i, j, k;
    (void)par;
    for (i = 0; i < 6; ++i) {
        double *x = i < 3 ? &s->p[i] : &s->v[i - 3];
        *x += rows[i].innovation;
        /* the history moves with the state, so that the next fix's innovation is a fix's */
        for (k = 0; k < EKF_HISTORY; ++k) s->hist[k][i] += rows[i].innovation;
    }
    for (i = EKF_DP; i < EKF_DTH; ++i) {
        for (j = 0; j < N; ++j) s->P[i * N + j] = s->P[j * N + i] = 0.0;
        s->P[i * N + i] = rows[i].variance;
    }
    s->gps_resets += 1.0;
    s->gps_rejected_run = 0.0;
    s->t_last_gps = s->t;
}

/* GNSS position and velocity, a fix of gps_latency ago, against the state of then: the
 * innovation from the state stored then, and H that of the error then in terms of the error
 * now, to first order in the lag L (docs/estimation.md, latency): dp_then = dp - L dv,
 * dv_then = dv + L (R [a_B]x dtheta + R db_a), with the accelerometer's white noise over L
 * added to the velocity's variance. */
static void update_gps(const EkfParams *par, EkfState *s, const EkfInputs *in)
{
    double z[6], past[6], nis, R[9], a_B[3], lag;
    Row rows[6];
    long back = lround(par->gps_latency * par->imu_rate);
    int i, j, slot;
    memcpy(z, in->gps_pos, 3 * sizeof *z);
    memcpy(z + 3, in->gps_vel, 3 * sizeof *z);
    if (s->has_last_gps != 0.0 && !differs(z, s->last_gps, 6)) return;
    memcpy(s->last_gps, z, sizeof z);
    s->has_last_gps = 1.0;
    if (!all_finite(z, 6)) {
        s->invalid_inputs += 1.0;
        return;
    }
    if (back > (long)s->hist_count - 1) back = (long)s->hist_count - 1;
    if (back < 0) {
        back = 0;
        memcpy(past, s->p, 3 * sizeof *past);
        memcpy(past + 3, s->v, 3 * sizeof *past);
    } else {
        slot = ((int)s->hist_head - (int)back + EKF_HISTORY) % EKF_HISTORY;
        memcpy(past, s->hist[slot], sizeof past);
    }
    lag = (double)back / par->imu_rate;
    phys_rotation(s->q, R);
    for (i = 0; i < 3; ++i) a_B[i] = s->last_imu[i] - s->ba[i];
    for (i = 0; i < 3; ++i) {
        const double pos_noise = i < 2 ? par->gps_pos_noise_h : par->gps_pos_noise_v;
        const double vel_noise = i < 2 ? par->gps_vel_noise_h : par->gps_vel_noise_v;
        Row *pos = &rows[i], *vel = &rows[3 + i];
        *pos = row1(EKF_DP + i, z[i] - past[i] - s->bgps[i], pos_noise * pos_noise);
        pos->n = 3;
        pos->col[1] = EKF_DBGPS + i;
        pos->h[1] = 1.0;
        pos->col[2] = EKF_DV + i;
        pos->h[2] = -lag;
        *vel = row1(EKF_DV + i, z[3 + i] - past[3 + i],
                    vel_noise * vel_noise + par->accel_noise * par->accel_noise * lag);
        for (j = 0; j < 3; ++j) {
            /* column j of R [a_B]x is R (a_B x e_j) */
            const double c[3] = {j == 0 ? 0.0 : (j == 1 ? -a_B[2] : a_B[1]),
                                 j == 1 ? 0.0 : (j == 0 ? a_B[2] : -a_B[0]),
                                 j == 2 ? 0.0 : (j == 0 ? -a_B[1] : a_B[0])};
            vel->col[1 + j] = EKF_DTH + j;
            vel->h[1 + j] = lag * (R[3 * i] * c[0] + R[3 * i + 1] * c[1] + R[3 * i + 2] * c[2]);
            vel->col[4 + j] = EKF_DBA + j;
            vel->h[4 + j] = lag * R[3 * i + j];
        }
        vel->n = 7;
    }
    for (i = 0; i < 6; ++i) s->innov_gps[i] = rows[i].innovation;
    nis = normalised_innovation(s->P, rows, 6);
    s->nis_gps = nis;
    if (nis < 0.0 || nis > par->gate_gps) {
        s->gps_rejected += 1.0;
        s->gps_rejected_run += 1.0;
        if (s->gps_rejected_run > par->gps_reset_count) reset_to_fix(par, s, rows);
        return;
    }
    fuse(par, s, rows, 6, NULL);
    s->gps_fused += 1.0;
    s->gps_rejected_run = 0.0;
    s->t_last_gps = s->t;
}

static void update_baro(const EkfParams *par, EkfState *s, const EkfInputs *in)
{
    Row row;
    if (s->has_last_baro != 0.0 && s->last_baro == in->baro_alt) return;
    s->last_baro = in->baro_alt;
    s->has_last_baro = 1.0;
    if (!isfinite(in->baro_alt)) {
        s->invalid_inputs += 1.0;
        return;
    }
    row = row1(EKF_DP + 2, in->baro_alt - s->baro_offset - s->bbaro - s->p[2],
               par->baro_noise * par->baro_noise);
    row.n = 2;
    row.col[1] = EKF_DBBARO;
    row.h[1] = 1.0;
    s->innov_baro = row.innovation;
    fuse_gated(par, s, &row, par->gate_baro, &s->baro_rejected, NULL);
}

/* The Earth field in the E-frame (ENU) as a unit vector: declination east of north,
 * inclination below the horizon. */
static void earth_field(const EkfParams *par, double m_E[3])
{
    double sd, cd, si, ci;
    qm_sincos(par->mag_declination, &sd, &cd);
    qm_sincos(par->mag_inclination, &si, &ci);
    m_E[0] = ci * sd;
    m_E[1] = ci * cd;
    m_E[2] = -si;
}

/* The heading of the field levelled with the estimate's roll and pitch, against the estimate's
 * yaw. The levelling uses the estimate's tilt, so a tilt error shows in the heading too: H is
 * the derivative of the heading of the field a vehicle at R (I + [dtheta]x) would measure,
 * levelled with the estimate's tilt, taken by central differences (docs/estimation.md). */
static void update_mag(const EkfParams *par, EkfState *s, const EkfInputs *in)
{
    static const double eps = 1e-6; /* [rad]: truncation ~eps^2, rounding ~1e-16 / eps */
    QuadEuler eta;
    Row row;
    double R[9], m_E[3], rotated[3], m_B[3], ct, st, sb, cb;
    int j, k;
    if (s->has_last_mag != 0.0 && !differs(in->mag, s->last_mag, 3)) return;
    memcpy(s->last_mag, in->mag, sizeof s->last_mag);
    s->has_last_mag = 1.0;
    if (!all_finite(in->mag, 3) || (in->mag[0] == 0.0 && in->mag[1] == 0.0 && in->mag[2] == 0.0)) {
        s->invalid_inputs += 1.0;
        return;
    }
    phys_euler_from_quat(s->q, &eta);
    qm_sincos(eta.theta, &st, &ct);
    if (fabs(ct) < 0.1) return; /* near gimbal lock the heading of the field is undefined */
    /* The field the estimate expects: R^T Rz(-b_psi) m_E (the heading's error as a yaw). */
    phys_rotation(s->q, R);
    earth_field(par, m_E);
    qm_sincos(s->bpsi, &sb, &cb);
    rotated[0] = cb * m_E[0] + sb * m_E[1];
    rotated[1] = -sb * m_E[0] + cb * m_E[1];
    rotated[2] = m_E[2];
    for (k = 0; k < 3; ++k)
        m_B[k] = R[k] * rotated[0] + R[3 + k] * rotated[1] + R[6 + k] * rotated[2];
    row.n = 4;
    row.col[3] = EKF_DBPSI;
    row.h[3] = 1.0;
    for (j = 0; j < 3; ++j) {
        /* (I - [d]x) m_B = m_B - d x m_B for d = +-eps e_j */
        double plus[3], minus[3], d[3] = {0.0, 0.0, 0.0}, cross[3];
        d[j] = eps;
        cross[0] = d[1] * m_B[2] - d[2] * m_B[1];
        cross[1] = d[2] * m_B[0] - d[0] * m_B[2];
        cross[2] = d[0] * m_B[1] - d[1] * m_B[0];
        for (k = 0; k < 3; ++k) {
            plus[k] = m_B[k] - cross[k];
            minus[k] = m_B[k] + cross[k];
        }
        row.col[j] = EKF_DTH + j;
        row.h[j] = wrap_pi(heading_from_mag(par, plus, eta.phi, eta.theta) -
                           heading_from_mag(par, minus, eta.phi, eta.theta)) / (2.0 * eps);
    }
    row.variance = par->mag_heading_noise * par->mag_heading_noise;
    row.innovation = wrap_pi(heading_from_mag(par, in->mag, eta.phi, eta.theta) - eta.psi -
                             s->bpsi);
    s->innov_heading = row.innovation;
    fuse_gated(par, s, &row, par->gate_mag, &s->mag_rejected, &R[6]);
}

/* ---- the filter --------------------------------------------------------------------- */

void ekf_init(const EkfParams *par, EkfState *s, double t0)
{
    memset(s, 0, sizeof *s);
    s->t = t0;
    s->q[0] = 1.0;
    memcpy(s->p, par->p0, sizeof s->p);
    s->hist_head = EKF_HISTORY - 1;
    s->health = EKF_ALIGNING;
    s->t_last_gps = t0;
    set_initial_covariance(par, s);
}

void ekf_step(const EkfParams *par, EkfState *s, const EkfInputs *in, double dt, double t_next)
{
    double imu[6];
    int i;
    memcpy(imu, in->accel, 3 * sizeof *imu);
    memcpy(imu + 3, in->gyro, 3 * sizeof *imu);
    if (all_finite(imu, 6)) {
        memcpy(s->last_imu, imu, sizeof imu);
    } else {
        s->invalid_inputs += 1.0; /* the last finite sample stands in */
        memcpy(imu, s->last_imu, sizeof imu);
    }
    if (s->health == EKF_ALIGNING) {
        if (all_finite(in->mag, 3) && isfinite(in->baro_alt) && all_finite(imu, 3)) {
            for (i = 0; i < 3; ++i) {
                s->align_accel[i] += imu[i];
                s->align_gyro[i] += imu[3 + i];
                s->align_mag[i] += in->mag[i];
            }
            s->align_baro += in->baro_alt;
            s->align_n += 1.0;
        }
        s->t = t_next;
        if (s->align_n > 0.0 && s->align_n >= par->align_time * par->imu_rate) align(par, s);
        return;
    }
    if (in->gps_fix > 0.5) update_gps(par, s, in);
    update_baro(par, s, in);
    update_mag(par, s, in);
    predict(par, s, imu, dt);
    s->t = t_next;
    s->health = s->t - s->t_last_gps > par->gps_timeout ? EKF_NO_GNSS : EKF_NOMINAL;
}

int ekf_state_is_valid(const EkfState *s)
{
    const double *v = (const double *)s;
    double norm;
    size_t i;
    for (i = 0; i < EKF_MEMORY_N; ++i)
        if (!isfinite(v[i])) return 0;
    norm = s->q[0] * s->q[0] + s->q[1] * s->q[1] + s->q[2] * s->q[2] + s->q[3] * s->q[3];
    if (fabs(norm - 1.0) > 1e-6) return 0;
    for (i = 0; i < N; ++i)
        if (s->P[i * N + i] < 0.0) return 0;
    if (!(s->hist_head >= 0.0 && s->hist_head < EKF_HISTORY && s->hist_head == floor(s->hist_head)))
        return 0;
    if (!(s->hist_count >= 0.0 && s->hist_count <= EKF_HISTORY)) return 0;
    return s->health == EKF_ALIGNING || s->health == EKF_NOMINAL || s->health == EKF_NO_GNSS;
}

int ekf_params_refusal(const EkfParams *par, char *buf, unsigned long size)
{
    const double back = par->gps_latency * par->imu_rate;
    if (back > EKF_HISTORY - 1) {
        snprintf(buf, size, "gps_latency = %g s at imu_rate = %g Hz is %g samples: at most %d "
                 "are kept", par->gps_latency, par->imu_rate, back, EKF_HISTORY - 1);
        return 1;
    }
    return 0;
}

void ekf_euler(const EkfState *s, double eta[3])
{
    QuadEuler e;
    phys_euler_from_quat(s->q, &e);
    eta[0] = e.phi;
    eta[1] = e.theta;
    eta[2] = e.psi;
}

void ekf_rates(const EkfState *s, double omega_B[3])
{
    int i;
    for (i = 0; i < 3; ++i) omega_B[i] = s->last_imu[3 + i] - s->bg[i];
}
