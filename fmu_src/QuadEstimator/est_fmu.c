/*
 * The estimator behind the shared FMI glue: the hooks of fmu_hooks.h (this folder's
 * fmu_model.h), which bind the variable table (est_variables.h, from estimator.toml) to the
 * filter core (ekf_core.h). No FMI header.
 *
 * A communication step of H from tc runs round(H * imu_rate) (at least one) filter steps of
 * H / n with the inputs as set at tc (held, as QuadSensors.fmu holds its samples). The
 * outputs are the filter's memory at the instance's time: no direct feedthrough.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"

static EkfState *memory(double x[]) { return (EkfState *)(void *)x; }
static const EkfState *memory_c(const double x[]) { return (const EkfState *)(const void *)x; }

static void params_from_variables(const double *v, EkfParams *p)
{
    memset(p, 0, sizeof *p);
    p->imu_rate = v[QR_imu_rate];
    p->g = v[QR_g];
    p->gyro_noise = v[QR_gyro_noise];
    p->accel_noise = v[QR_accel_noise];
    p->gyro_bias_walk = v[QR_gyro_bias_walk];
    p->accel_bias_walk = v[QR_accel_bias_walk];
    p->gyro_bias_sigma = v[QR_gyro_bias_sigma];
    p->accel_bias_sigma = v[QR_accel_bias_sigma];
    p->pos_sigma = v[QR_pos_sigma];
    p->vel_sigma = v[QR_vel_sigma];
    p->tilt_sigma = v[QR_tilt_sigma];
    p->yaw_sigma = v[QR_yaw_sigma];
    p->gps_pos_noise_h = v[QR_gps_pos_noise_h];
    p->gps_pos_noise_v = v[QR_gps_pos_noise_v];
    p->gps_vel_noise_h = v[QR_gps_vel_noise_h];
    p->gps_vel_noise_v = v[QR_gps_vel_noise_v];
    p->gps_bias_sigma_h = v[QR_gps_bias_sigma_h];
    p->gps_bias_sigma_v = v[QR_gps_bias_sigma_v];
    p->gps_bias_tau = v[QR_gps_bias_tau];
    p->gps_latency = v[QR_gps_latency];
    p->gps_timeout = v[QR_gps_timeout];
    p->baro_noise = v[QR_baro_noise];
    p->baro_bias_sigma = v[QR_baro_bias_sigma];
    p->baro_bias_walk = v[QR_baro_bias_walk];
    p->mag_heading_noise = v[QR_mag_heading_noise];
    p->mag_heading_bias_sigma = v[QR_mag_heading_bias_sigma];
    p->mag_heading_bias_walk = v[QR_mag_heading_bias_walk];
    p->mag_declination = v[QR_mag_declination];
    p->mag_inclination = v[QR_mag_inclination];
    p->gate_gps = v[QR_gate_gps];
    p->gps_reset_count = v[QR_gps_reset_count];
    p->gate_baro = v[QR_gate_baro];
    p->gate_mag = v[QR_gate_mag];
    p->align_time = v[QR_align_time];
    p->p0[0] = v[QR_X0];
    p->p0[1] = v[QR_Y0];
    p->p0[2] = v[QR_Z0];
}

static void inputs_from_variables(const GlueInstance *inst, EkfInputs *in)
{
    const double *v = inst->s.real;
    in->accel[0] = v[QR_imu_ax];
    in->accel[1] = v[QR_imu_ay];
    in->accel[2] = v[QR_imu_az];
    in->gyro[0] = v[QR_imu_gx];
    in->gyro[1] = v[QR_imu_gy];
    in->gyro[2] = v[QR_imu_gz];
    in->baro_alt = v[QR_baro_alt];
    in->mag[0] = v[QR_mag_x];
    in->mag[1] = v[QR_mag_y];
    in->mag[2] = v[QR_mag_z];
    in->gps_pos[0] = v[QR_gps_X];
    in->gps_pos[1] = v[QR_gps_Y];
    in->gps_pos[2] = v[QR_gps_Z];
    in->gps_vel[0] = v[QR_gps_Xdot];
    in->gps_vel[1] = v[QR_gps_Ydot];
    in->gps_vel[2] = v[QR_gps_Zdot];
    in->gps_fix = v[QR_gps_fix];
}

void fmu_model_refresh(GlueInstance *inst)
{
    params_from_variables(inst->s.real, &inst->model.par);
    /* Before initialisation ends, the memory is that of a fresh start at the start time. */
    if (inst->s.phase & PH_PRE_INIT) ekf_init(&inst->model.par, memory(inst->s.x), inst->s.time);
}

void fmu_model_update_outputs(GlueInstance *inst)
{
    const EkfState *s = memory_c(inst->s.x);
    double *v = inst->s.real, eta[3], omega[3];
    int *n = inst->s.integer, i;
    static const int pos[3] = {QR_X, QR_Y, QR_Z}, vel[3] = {QR_Xdot, QR_Ydot, QR_Zdot},
                     att[3] = {QR_phi, QR_theta, QR_psi}, rate[3] = {QR_p, QR_q, QR_r},
                     quat[4] = {QR_qw, QR_qx, QR_qy, QR_qz},
                     bg[3] = {QR_gyro_bias_x, QR_gyro_bias_y, QR_gyro_bias_z},
                     ba[3] = {QR_accel_bias_x, QR_accel_bias_y, QR_accel_bias_z},
                     bgps[3] = {QR_gps_bias_X, QR_gps_bias_Y, QR_gps_bias_Z},
                     innov[6] = {QR_innov_gps_X, QR_innov_gps_Y, QR_innov_gps_Z,
                                 QR_innov_gps_Xdot, QR_innov_gps_Ydot, QR_innov_gps_Zdot};
    /* The covariance diagonal in EKF_DP.. order (ekf_core.h). */
    static const int var[EKF_N] = {QR_var_X, QR_var_Y, QR_var_Z, QR_var_Xdot, QR_var_Ydot,
                                   QR_var_Zdot, QR_var_att_x, QR_var_att_y, QR_var_att_z,
                                   QR_var_gyro_bias_x, QR_var_gyro_bias_y, QR_var_gyro_bias_z,
                                   QR_var_accel_bias_x, QR_var_accel_bias_y,
                                   QR_var_accel_bias_z, QR_var_gps_bias_X, QR_var_gps_bias_Y,
                                   QR_var_gps_bias_Z, QR_var_baro_bias,
                                   QR_var_heading_bias};
    ekf_euler(s, eta);
    ekf_rates(s, omega);
    for (i = 0; i < 3; ++i) {
        v[pos[i]] = s->p[i];
        v[vel[i]] = s->v[i];
        v[att[i]] = eta[i];
        v[rate[i]] = omega[i];
        v[bg[i]] = s->bg[i];
        v[ba[i]] = s->ba[i];
        v[bgps[i]] = s->bgps[i];
    }
    for (i = 0; i < 4; ++i) v[quat[i]] = s->q[i];
    for (i = 0; i < 6; ++i) v[innov[i]] = s->innov_gps[i];
    for (i = 0; i < EKF_N; ++i) v[var[i]] = s->P[i * EKF_N + i];
    v[QR_baro_bias] = s->bbaro;
    v[QR_heading_bias] = s->bpsi;
    v[QR_nis_gps] = s->nis_gps;
    v[QR_innov_baro] = s->innov_baro;
    v[QR_innov_heading] = s->innov_heading;
    v[QR_memory_t] = s->t;
    /* Counters saturate rather than wrap (an FMU flown for years at 10 Hz stays in range). */
    n[QI_health] = (int)s->health;
    n[QI_gps_rejected] = (int)fmin(s->gps_rejected, 2147483647.0);
    n[QI_gps_fused] = (int)fmin(s->gps_fused, 2147483647.0);
    n[QI_baro_rejected] = (int)fmin(s->baro_rejected, 2147483647.0);
    n[QI_mag_rejected] = (int)fmin(s->mag_rejected, 2147483647.0);
    n[QI_invalid_inputs] = (int)fmin(s->invalid_inputs, 2147483647.0);
    n[QI_gps_resets] = (int)fmin(s->gps_resets, 2147483647.0);
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    char why[300];
    if (ekf_params_refusal(&inst->model.par, why, sizeof why)) {
        glue_fail(inst, "%s: %s", fn, why);
        return 0;
    }
    return 1;
}

int fmu_model_states_are_valid(const double x[])
{
    return ekf_state_is_valid(memory_c(x));
}

long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    const double samples = H * inst->model.par.imu_rate;
    long n = samples < 1.0 ? 1 : lround(samples);
    if (!(samples < 1e9)) n = 1000000000L; /* the glue refuses this many, naming H */
    *h_max = H / (double)n;
    return n;
}

/* The filter's clock restarts from the glue's at each communication point, so that a long
 * run does not drift from the master's t0 + k H. */
void fmu_model_begin_step(const GlueInstance *inst, double x[])
{
    memory(x)->t = inst->s.time;
}

/* One filter step of h from the instance's time (the glue's tc + (k - 1) H / n). */
void fmu_model_substep(const GlueInstance *inst, double x[], double h)
{
    EkfInputs in;
    inputs_from_variables(inst, &in);
    ekf_step(&inst->model.par, memory(x), &in, h, inst->s.time + h);
}

/* A whole communication step from tc: the same n filter steps at the same times as the glue's
 * sub-steps, bit for bit. */
void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    EkfInputs in;
    const double tc = inst->s.time;
    double h_max, h;
    long n = fmu_model_substep_count(inst, H, &h_max), k;
    h = H / (double)n;
    inputs_from_variables(inst, &in);
    fmu_model_begin_step(inst, x);
    for (k = 1; k <= n; ++k) {
        const double t_prev = k == 1 ? tc : tc + (double)(k - 1) * h;
        ekf_step(&inst->model.par, memory(x), &in, h, t_prev + h);
    }
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "imu_a = %g %g %g m/s2, imu_g = %g %g %g rad/s, gps = %g %g %g m",
             v[QR_imu_ax], v[QR_imu_ay], v[QR_imu_az], v[QR_imu_gx], v[QR_imu_gy],
             v[QR_imu_gz], v[QR_gps_X], v[QR_gps_Y], v[QR_gps_Z]);
}
