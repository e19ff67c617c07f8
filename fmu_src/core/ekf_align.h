/*
 * The estimator's alignment: the attitude and heading it starts from, and the covariance
 * it starts with, once the vehicle is at rest. Part of ekf_core.c, which includes it once,
 * after its small vector helpers; apart only to keep each file short.
 */
#ifndef EKF_ALIGN_H
#define EKF_ALIGN_H

/* ---- alignment ---------------------------------------------------------------------- */

/* The yaw at which the B-frame field mag_B, levelled with roll phi and pitch theta, points
 * along the Earth field's horizontal direction (declination east of north, E-frame ENU). */
static double heading_from_mag(const EkfParams *par, const double mag_B[3], double phi,
                               double theta)
{
    double sf, cf, st, ct, level_x, level_y, north_x, north_y;
    qm_sincos(phi, &sf, &cf);
    qm_sincos(theta, &st, &ct);
    /* m_L = Ry(theta) Rx(phi) m_B, the field in the yawed frame (R = Rz Ry Rx, eq. 7). */
    level_x = ct * mag_B[0] + st * sf * mag_B[1] + st * cf * mag_B[2];
    level_y = cf * mag_B[1] - sf * mag_B[2];
    qm_sincos(par->mag_declination, &north_x, &north_y); /* (sin D, cos D) in ENU */
    return wrap_pi(qm_atan2(north_y, north_x) - qm_atan2(level_y, level_x));
}

static void set_initial_covariance(const EkfParams *par, EkfState *s)
{
    const double sig[N] = {par->pos_sigma, par->pos_sigma, par->pos_sigma,
                           par->vel_sigma, par->vel_sigma, par->vel_sigma,
                           par->tilt_sigma, par->tilt_sigma, par->yaw_sigma,
                           par->gyro_bias_sigma, par->gyro_bias_sigma, par->gyro_bias_sigma,
                           par->accel_bias_sigma, par->accel_bias_sigma, par->accel_bias_sigma,
                           par->gps_bias_sigma_h, par->gps_bias_sigma_h, par->gps_bias_sigma_v,
                           par->baro_bias_sigma, par->mag_heading_bias_sigma};
    int i;
    memset(s->P, 0, sizeof s->P);
    for (i = 0; i < N; ++i) s->P[i * N + i] = sig[i] * sig[i];
}

/* The tilt the alignment finds is off by the accelerometer bias across the specific force f:
 * dtheta = [f]x b_a / |f|^2 (docs/estimation.md, alignment), plus tilt_sigma; the covariance
 * says so, so that the filter knows the two errors are one until the vehicle manoeuvres. */
static void tilt_covariance(const EkfParams *par, const double f[3], double P[N * N])
{
    const double f2 = f[0] * f[0] + f[1] * f[1] + f[2] * f[2];
    const double s2 = par->accel_bias_sigma * par->accel_bias_sigma;
    const double M[3][3] = {{0.0, -f[2] / f2, f[1] / f2},
                            {f[2] / f2, 0.0, -f[0] / f2},
                            {-f[1] / f2, f[0] / f2, 0.0}};
    int i, j, k;
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            double mm = 0.0;
            for (k = 0; k < 3; ++k) mm += M[i][k] * M[j][k];
            P[(EKF_DTH + i) * N + EKF_DTH + j] = s2 * mm + (i == j && i < 2 ? par->tilt_sigma *
                                                            par->tilt_sigma : 0.0);
            P[(EKF_DTH + i) * N + EKF_DBA + j] = P[(EKF_DBA + j) * N + EKF_DTH + i] =
                s2 * M[i][j];
        }
    }
    /* The yaw from the field carries the heading's error: dpsi = -b_psi + noise. */
    P[(EKF_DTH + 2) * N + EKF_DTH + 2] += par->yaw_sigma * par->yaw_sigma +
                                          par->mag_heading_bias_sigma * par->mag_heading_bias_sigma;
    P[(EKF_DTH + 2) * N + EKF_DBPSI] = P[EKF_DBPSI * N + EKF_DTH + 2] =
        -par->mag_heading_bias_sigma * par->mag_heading_bias_sigma;
}

static int at_rest(const EkfParams *par, const EkfState *s)
{
    double f2 = 0.0, w;
    int i;
    for (i = 0; i < 3; ++i) {
        f2 += (s->align_accel[i] / s->align_n) * (s->align_accel[i] / s->align_n);
        w = s->align_gyro[i] / s->align_n;
        if (fabs(w) > 0.05) return 0;
    }
    return fabs(sqrt(f2) - par->g) < 0.05 * par->g;
}

/* Tilt from the mean specific force at rest (f_B = R^T (0, 0, g)), yaw from the mean field. */
static void align(const EkfParams *par, EkfState *s)
{
    QuadEuler eta;
    double f[3], m[3];
    int i;
    for (i = 0; i < 3; ++i) {
        f[i] = s->align_accel[i] / s->align_n;
        m[i] = s->align_mag[i] / s->align_n;
    }
    /* At rest (the specific force g within 5 %, no rate above 0.05 rad/s) the mean gyro
     * sample is the gyro bias plus the averaged noise: combined with the turn-on prior. A
     * vehicle already thrusting or turning (a take-off from t = 0) keeps the prior. */
    if (at_rest(par, s)) {
        const double prior = par->gyro_bias_sigma * par->gyro_bias_sigma;
        const double noise = par->gyro_noise * par->gyro_noise * par->imu_rate / s->align_n;
        for (i = 0; i < 3; ++i) {
            s->bg[i] = s->align_gyro[i] / s->align_n * prior / (prior + noise);
            s->P[(EKF_DBG + i) * N + EKF_DBG + i] = prior * noise / (prior + noise);
        }
    }
    tilt_covariance(par, f, s->P);
    eta.phi = qm_atan2(f[1], f[2]);
    eta.theta = qm_atan2(-f[0], qm_hypot(f[1], f[2]));
    eta.psi = heading_from_mag(par, m, eta.phi, eta.theta);
    phys_quat_from_euler(&eta, s->q);
    /* The baro offset is taken as if the vehicle were at p0: its error is the start's. */
    s->baro_offset = s->align_baro / s->align_n - par->p0[2];
    s->P[EKF_DBBARO * N + EKF_DBBARO] += s->P[(EKF_DP + 2) * N + EKF_DP + 2];
    s->P[EKF_DBBARO * N + EKF_DP + 2] = s->P[(EKF_DP + 2) * N + EKF_DBBARO] =
        -s->P[(EKF_DP + 2) * N + EKF_DP + 2];
    s->health = EKF_NOMINAL;
    s->t_last_gps = s->t;
}

#endif
