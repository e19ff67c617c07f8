/*
 * The estimator's core: an error-state (multiplicative) extended Kalman filter for the
 * quadcopter of docs/conventions.md (E-frame ENU, Z_E up; B-frame X_B front, Z_B along the
 * thrust; R of eq. 7 from a scalar-first unit quaternion, B to E). No FMI, no allocation, no
 * printing: QuadEstimator.fmu binds it to the shared glue (est_fmu.c), and tests drive it
 * directly (tests/c/ekf_harness.c). Its design, and every approximation it makes, is
 * docs/estimation.md.
 *
 * Nominal state: position p_E, velocity v_E, attitude q (B to E), gyro bias b_g, accelerometer
 * bias b_a, the GNSS position error b_gps (a first-order Gauss-Markov process, so that the
 * filter stays consistent when the fixes' errors are correlated in time) and the barometer's
 * drift b_baro (a random walk from the offset taken at the alignment) and the magnetic
 * heading's error b_psi (the hard and soft iron's, constant while the vehicle holds its
 * attitude; GNSS accelerations tell it apart from the yaw). Error state, in this order
 * (EKF_DP.. below): dp, dv, dtheta (a small rotation in the B-frame: R_true = R (I +
 * [dtheta]x)), db_g, db_a, db_gps, db_baro, db_psi.
 *
 * EkfState is doubles only, so that the FMU's memory (saved with an FMU state) is its bytes.
 */
#ifndef EKF_CORE_H
#define EKF_CORE_H

#define EKF_N 20           /* error-state dimension */
#define EKF_HISTORY 256    /* past IMU samples kept for the GNSS latency */

enum { EKF_DP = 0, EKF_DV = 3, EKF_DTH = 6, EKF_DBG = 9, EKF_DBA = 12, EKF_DBGPS = 15,
       EKF_DBBARO = 18, EKF_DBPSI = 19 };

/* Health (EkfState.health). */
enum { EKF_ALIGNING = 0, EKF_NOMINAL = 1, EKF_NO_GNSS = 2 };

typedef struct {
    double imu_rate;            /* IMU sample rate [Hz]: one prediction per sample */
    double g;                   /* gravity [m/s2] */
    double gyro_noise;          /* gyro white noise density [rad/s/sqrt(Hz)] */
    double accel_noise;         /* accelerometer white noise density [m/s2/sqrt(Hz)] */
    double gyro_bias_walk;      /* gyro bias random walk [rad/s2/sqrt(Hz)] */
    double accel_bias_walk;     /* accelerometer bias random walk [m/s3/sqrt(Hz)] */
    double gyro_bias_sigma;     /* initial gyro bias uncertainty (turn-on bias) [rad/s] */
    double accel_bias_sigma;    /* initial accelerometer bias uncertainty [m/s2] */
    double pos_sigma;           /* initial position uncertainty [m] */
    double vel_sigma;           /* initial velocity uncertainty [m/s] */
    double tilt_sigma;          /* initial roll and pitch uncertainty [rad] */
    double yaw_sigma;           /* initial yaw uncertainty [rad] */
    double gps_pos_noise_h;     /* GNSS horizontal position white noise [m] */
    double gps_pos_noise_v;     /* GNSS vertical position white noise [m] */
    double gps_vel_noise_h;     /* GNSS horizontal velocity white noise [m/s] */
    double gps_vel_noise_v;     /* GNSS vertical velocity white noise [m/s] */
    double gps_bias_sigma_h;    /* GNSS horizontal Gauss-Markov error, steady sigma [m] */
    double gps_bias_sigma_v;    /* GNSS vertical Gauss-Markov error, steady sigma [m] */
    double gps_bias_tau;        /* its correlation time [s] */
    double gps_latency;         /* age of a fix when it arrives [s] */
    double gps_timeout;         /* no fix fused for this long: health EKF_NO_GNSS [s] */
    double baro_noise;          /* barometric altitude noise [m] */
    double baro_bias_sigma;     /* the baro offset's uncertainty after the alignment [m] */
    double baro_bias_walk;      /* the baro drift's random walk density [m/sqrt(s)] */
    double mag_heading_noise;   /* magnetic heading noise [rad] */
    double mag_heading_bias_sigma; /* the magnetic heading's error, initial sigma [rad] */
    double mag_heading_bias_walk;  /* its random walk density [rad/sqrt(s)] */
    double mag_declination;     /* magnetic declination, east of north [rad] */
    double mag_inclination;     /* magnetic inclination, below the horizon [rad] */
    double gate_gps;            /* chi-square gate on the 6-dof GNSS innovation */
    double gps_reset_count;     /* this many fixes rejected in a row: the next resets p, v */
    double gate_baro;           /* chi-square gate on the baro innovation (1 dof) */
    double gate_mag;            /* chi-square gate on the heading innovation (1 dof) */
    double align_time;          /* averaging time of the alignment at rest [s] */
    double p0[3];               /* position at the start (where the alignment is) [m] */
} EkfParams;

/* The latest sensor outputs, held between samples as QuadSensors.fmu holds them. A sample is
 * new when any of its values differs from the one fused last (EkfState.last_*). */
typedef struct {
    double accel[3];   /* imu_ax..az, specific force in B [m/s2] */
    double gyro[3];    /* imu_gx..gz [rad/s] */
    double baro_alt;   /* [m] */
    double mag[3];     /* mag_x..z, B-frame [gauss] */
    double gps_pos[3]; /* gps_X..Z, E-frame [m] */
    double gps_vel[3]; /* gps_Xdot..Zdot [m/s] */
    double gps_fix;    /* > 0.5: the fix is valid (QuadSensors.fmu's 1 or 0) */
} EkfInputs;

typedef struct {
    double t;                     /* time of the estimate [s] */
    double p[3], v[3], q[4], bg[3], ba[3], bgps[3], bbaro, bpsi;
    double P[EKF_N * EKF_N];      /* error-state covariance, row-major */
    /* p and v after each of the last EKF_HISTORY predictions; hist_count filled, hist_head
     * the slot of the newest. */
    double hist[EKF_HISTORY][6];
    double hist_head, hist_count;
    /* Alignment: sums over the samples at rest, and their number. */
    double align_accel[3], align_gyro[3], align_mag[3], align_baro, align_n;
    double baro_offset;           /* baro_alt - Z, set at alignment [m] */
    double last_imu[6];           /* the last finite IMU sample (accel, gyro) */
    double last_baro, last_mag[3], last_gps[6], has_last_baro, has_last_mag, has_last_gps;
    double t_last_gps;            /* time the last fix was fused [s] */
    /* Innovations of the last update of each kind, and the GNSS one's normalised square. */
    double innov_gps[6], innov_baro, innov_heading, nis_gps;
    double gps_fused, gps_rejected, baro_rejected, mag_rejected, invalid_inputs;
    double gps_rejected_run, gps_resets; /* rejections since the last fused fix; resets */
    double health;
} EkfState;

#define EKF_MEMORY_N (sizeof(EkfState) / sizeof(double))

/* A fresh filter at time t0, aligning from its first align_time of samples. */
void ekf_init(const EkfParams *par, EkfState *s, double t0);
/* One IMU sample period dt, ending at t_next (the caller's clock, t0 + k dt): the new
 * measurements in `in` fused (GNSS against the state of gps_latency ago), then the state
 * predicted over dt with the IMU sample. dt is given, not t_next - s->t, so that the
 * prediction does not depend on how the caller's clock rounds. */
void ekf_step(const EkfParams *par, EkfState *s, const EkfInputs *in, double dt, double t_next);
/* Whether a state can be one of ekf_step's: finite, unit quaternion, non-negative variances,
 * counters in range. */
int ekf_state_is_valid(const EkfState *s);
/* Why par cannot run (text into buf), or 0 if it can. */
int ekf_params_refusal(const EkfParams *par, char *buf, unsigned long size);
/* The estimate as the controller reads it: Euler angles of eq. (7) and the body rates. */
void ekf_euler(const EkfState *s, double eta[3]);
void ekf_rates(const EkfState *s, double omega_B[3]);

#endif
