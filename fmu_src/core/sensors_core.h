/*
 * The sensors' core: an IMU (accelerometer and gyroscope), a barometer, a magnetometer and a
 * GNSS receiver sampling the truth on their own clocks, with their errors. No FMI: it
 * allocates nothing, prints nothing and keeps no global state; QuadSensors.fmu binds it to
 * the shared glue (sensors_fmu.c), a C test can drive it alone. The contract (frames, units,
 * clocks, what is held) is docs/sensors.md; quadfmu/sensors.py is its numpy reference.
 *
 * The memory between samples (sample counters, generator states, biases, held outputs and
 * the GNSS delay line) is one array of doubles, the glue's state vector, so that an FMU state
 * saves it whole; everything else is derived from the parameters (SensDerived).
 */
#ifndef SENSORS_CORE_H
#define SENSORS_CORE_H

#include <stdint.h>

/* The error model of one sensor channel (a triad, or the barometer's one axis). */
typedef struct {
    double noise;          /* white noise density [unit/sqrt(Hz)]; per sample * sqrt(rate) */
    double walk;           /* bias instability density [unit/s/sqrt(Hz)] */
    double tau;            /* bias correlation time [s]; 0: a random walk */
    double bias_sigma;     /* turn-on bias, drawn per seed [unit] */
    double scale_sigma;    /* scale-factor error, drawn per seed per axis [1] */
    double misalign_sigma; /* cross-axis coupling, drawn per seed per pair of axes [1] */
    double quantum;        /* resolution [unit]; 0: none */
    double range;          /* full scale +-range [unit]; 0: none */
} SensChannelParams;

typedef struct {
    int seed;   /* seeds one generator stream per sensor */
    int errors; /* 0: every error off, the sensors report the truth on their clocks */
    double imu_rate, baro_rate, mag_rate, gps_rate; /* [Hz] */
    double gps_latency;                             /* [s] */
    SensChannelParams accel, gyro, mag, baro;       /* baro: one axis, no scale or range */
    double gps_pos_sigma_h, gps_pos_sigma_v; /* Gauss-Markov position error, stationary [m] */
    double gps_pos_tau;                      /* its correlation time [s] */
    double gps_pos_noise_h, gps_pos_noise_v; /* white position noise per fix [m] */
    double gps_vel_noise_h, gps_vel_noise_v; /* white velocity noise per fix [m/s] */
    double lat0, lon0, alt0; /* home: geodetic latitude, longitude [deg], height [m] */
    double mag_intensity;    /* Earth's field at home [gauss] */
    double mag_declination, mag_inclination; /* [deg]: east of north, below horizontal */
} SensParams;

/* The generator streams, one per sensor. */
enum { SENS_ACCEL, SENS_GYRO, SENS_BARO, SENS_MAG, SENS_GPS, SENS_STREAMS };

/* A channel's coefficients and its per-seed draws. */
typedef struct {
    double sigma;    /* white noise per sample */
    double phi, q;   /* bias b_k+1 = phi b_k + q w_k */
    double bias_on[3];
    double M[9];     /* (I + misalignment) diag(1 + scale), row-major */
} SensChannel;

typedef struct {
    SensChannel accel, gyro, mag, baro;
    double gps_phi, gps_q_h, gps_q_v;
    double m_E[3];             /* Earth's field, E-frame (ENU) [gauss] */
    double home_ecef[3];       /* home in ECEF [m] */
    double enu_to_ecef[9];     /* columns: east, north, up in ECEF */
    uint64_t rng_start[SENS_STREAMS][4]; /* each stream after its per-seed draws */
    double gps_error_start[3]; /* the Gauss-Markov error at the start, stationary */
} SensDerived;

/* The truth a sample sees (the inputs, held over a communication step). */
typedef struct {
    double xi[3], xi_dot[3]; /* E-frame [m], [m/s] */
    double omega_B[3];       /* [rad/s] */
    double quat[4];          /* B to E, scalar first */
    double f_B[3];           /* specific force [m/s^2] */
    int gps_enabled;
} SensTruth;

/* The GNSS delay line: the last SENS_FIX_DEPTH fixes, each as the outputs show it. */
#define SENS_FIX_DEPTH 16
enum { FIX_X, FIX_Y, FIX_Z, FIX_XDOT, FIX_YDOT, FIX_ZDOT, FIX_VALID, FIX_TIME, FIX_N };

/* Layout of the memory. SM_NEXT_*: the index k of the sensor's next sample (t_k = k/rate);
 * SM_RNG: each stream's 256 bits as eight 32-bit halves (exact in doubles). */
enum {
    SM_NEXT_IMU, SM_NEXT_BARO, SM_NEXT_MAG, SM_NEXT_GPS,
    SM_RNG,
    SM_BIAS_ACCEL = SM_RNG + 8 * SENS_STREAMS,
    SM_BIAS_GYRO = SM_BIAS_ACCEL + 3,
    SM_BIAS_MAG = SM_BIAS_GYRO + 3,
    SM_BIAS_BARO = SM_BIAS_MAG + 3,
    SM_GPS_ERROR = SM_BIAS_BARO + 1,
    SM_IMU = SM_GPS_ERROR + 3, /* held: accelerometer 3, gyroscope 3 */
    SM_BARO_P = SM_IMU + 6,
    SM_MAG = SM_BARO_P + 1,
    SM_FIXES = SM_MAG + 3,
    SENS_NMEM = SM_FIXES + SENS_FIX_DEPTH * FIX_N
};

/* What the FMU reports. */
typedef struct {
    double imu_a[3], imu_g[3], imu_time;
    double baro_p, baro_alt;
    double mag[3];
    double gps_xi[3], gps_xi_dot[3];
    double gps_lat, gps_lon, gps_alt; /* [deg], [deg], [m] */
    double gps_fix, gps_time;
} SensOutputs;

/* Why the parameters cannot run (a sentence naming them), or NULL. */
const char *sens_params_refusal(const SensParams *par);

/* The coefficients and the per-seed draws. */
void sens_derive(const SensParams *par, SensDerived *d);

/* The memory at the start time t0: no sample taken yet. */
void sens_start(const SensParams *par, const SensDerived *d, double t0, double mem[SENS_NMEM]);

/* Takes every sample with t_k < t (inclusive = 0) or t_k <= t (inclusive = 1) not taken yet,
 * each from the truth given. */
void sens_advance(const SensParams *par, const SensDerived *d, const SensTruth *truth,
                  double t, int inclusive, double mem[SENS_NMEM]);

/* The number of samples of the fastest sensor in [t, t + H): a step's work. */
double sens_samples_in(const SensParams *par, double t, double H);

/* The outputs at time t of a memory that holds every sample t_k <= t; t0 the start time. */
void sens_outputs(const SensParams *par, const SensDerived *d, const double mem[SENS_NMEM],
                  double t0, double t, SensOutputs *out);

/* 1 if a memory can have come from sens_start and sens_advance (for FMU states read back). */
int sens_memory_is_valid(const double mem[SENS_NMEM]);

/* ISA static pressure [Pa] at a geopotential height [m] (troposphere, then the isothermal
 * layer), and its inverse, the pressure altitude. */
double sens_isa_pressure(double h);
double sens_isa_altitude(double p);

/* Geodetic latitude, longitude [deg] and height [m] on WGS-84 of an E-frame point. */
void sens_geodetic(const SensDerived *d, const double xi[3], double *lat, double *lon,
                   double *alt);

#endif
