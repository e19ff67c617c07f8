/*
 * The sensors behind the shared FMI glue: the hooks of fmu_model.h (this folder's), which
 * bind the variable table (sens_variables.h, from sensors.toml) to the
 * sensors' core (sensors_core.h). No FMI header.
 *
 * A communication step from t_c takes every sample with t_c <= t_k < t_c + H from the inputs
 * set at t_c (held). The outputs at the instance's time t also take the sample at t itself,
 * if there is one, from the inputs as they are now, without committing it (direct
 * feedthrough): the step from t commits it, from the same inputs, to the same bits.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_glue.h"

static void params_from_variables(const double *v, const int *integer, SensParams *par)
{
#define CHANNEL(ch)                                               \
    par->ch.noise = v[QR_##ch##_noise];                           \
    par->ch.walk = v[QR_##ch##_walk];                             \
    par->ch.tau = v[QR_##ch##_tau];                               \
    par->ch.bias_sigma = v[QR_##ch##_bias_sigma];                 \
    par->ch.scale_sigma = v[QR_##ch##_scale_sigma];               \
    par->ch.misalign_sigma = v[QR_##ch##_misalign_sigma];         \
    par->ch.quantum = v[QR_##ch##_quantum];                       \
    par->ch.range = v[QR_##ch##_range];
    CHANNEL(accel)
    CHANNEL(gyro)
    CHANNEL(mag)
#undef CHANNEL
    par->seed = integer[QI_seed];
    par->errors = integer[QI_errors];
    par->imu_rate = v[QR_imu_rate];
    par->baro_rate = v[QR_baro_rate];
    par->mag_rate = v[QR_mag_rate];
    par->gps_rate = v[QR_gps_rate];
    par->gps_latency = v[QR_gps_latency];
    par->baro.noise = v[QR_baro_noise];
    par->baro.walk = v[QR_baro_walk];
    par->baro.tau = v[QR_baro_tau];
    par->baro.bias_sigma = v[QR_baro_bias_sigma];
    par->baro.scale_sigma = par->baro.misalign_sigma = par->baro.range = 0.0;
    par->baro.quantum = v[QR_baro_quantum];
    par->gps_pos_sigma_h = v[QR_gps_pos_sigma_h];
    par->gps_pos_sigma_v = v[QR_gps_pos_sigma_v];
    par->gps_pos_tau = v[QR_gps_pos_tau];
    par->gps_pos_noise_h = v[QR_gps_pos_noise_h];
    par->gps_pos_noise_v = v[QR_gps_pos_noise_v];
    par->gps_vel_noise_h = v[QR_gps_vel_noise_h];
    par->gps_vel_noise_v = v[QR_gps_vel_noise_v];
    par->lat0 = v[QR_lat0];
    par->lon0 = v[QR_lon0];
    par->alt0 = v[QR_alt0];
    par->mag_intensity = v[QR_mag_intensity];
    par->mag_declination = v[QR_mag_declination];
    par->mag_inclination = v[QR_mag_inclination];
}

static void truth_from_variables(const double *v, SensTruth *truth)
{
    const int xi[3] = {QR_X, QR_Y, QR_Z}, xi_dot[3] = {QR_Xdot, QR_Ydot, QR_Zdot};
    const int omega[3] = {QR_p, QR_q, QR_r}, f[3] = {QR_ax_B, QR_ay_B, QR_az_B};
    const int quat[4] = {QR_qw, QR_qx, QR_qy, QR_qz};
    int i;
    for (i = 0; i < 3; ++i) {
        truth->xi[i] = v[xi[i]];
        truth->xi_dot[i] = v[xi_dot[i]];
        truth->omega_B[i] = v[omega[i]];
        truth->f_B[i] = v[f[i]];
    }
    for (i = 0; i < 4; ++i) truth->quat[i] = v[quat[i]];
    truth->gps_enabled = v[QR_gps_enabled] >= 0.5;
}

void fmu_model_refresh(GlueInstance *inst)
{
    FmuModelData *md = &inst->model;
    params_from_variables(inst->s.real, inst->s.integer, &md->par);
    sens_derive(&md->par, &md->derived);
    /* Before initialisation ends, the memory is that of a fresh start: no sample yet. */
    if (inst->s.phase & PH_PRE_INIT) sens_start(&md->par, &md->derived, inst->s.time, inst->s.x);
}

void fmu_model_update_outputs(GlueInstance *inst)
{
    const FmuModelData *md = &inst->model;
    double *v = inst->s.real, mem[SENS_NMEM];
    SensTruth truth;
    SensOutputs o;
    int i;
    truth_from_variables(v, &truth);
    memcpy(mem, inst->s.x, sizeof mem);
    sens_advance(&md->par, &md->derived, &truth, inst->s.time, 1, mem);
    sens_outputs(&md->par, &md->derived, mem, inst->s.start_time, inst->s.time, &o);
    v[QR_imu_ax] = o.imu_a[0];
    v[QR_imu_ay] = o.imu_a[1];
    v[QR_imu_az] = o.imu_a[2];
    v[QR_imu_gx] = o.imu_g[0];
    v[QR_imu_gy] = o.imu_g[1];
    v[QR_imu_gz] = o.imu_g[2];
    v[QR_imu_time] = o.imu_time;
    v[QR_baro_p] = o.baro_p;
    v[QR_baro_alt] = o.baro_alt;
    v[QR_mag_x] = o.mag[0];
    v[QR_mag_y] = o.mag[1];
    v[QR_mag_z] = o.mag[2];
    v[QR_gps_X] = o.gps_xi[0];
    v[QR_gps_Y] = o.gps_xi[1];
    v[QR_gps_Z] = o.gps_xi[2];
    v[QR_gps_Xdot] = o.gps_xi_dot[0];
    v[QR_gps_Ydot] = o.gps_xi_dot[1];
    v[QR_gps_Zdot] = o.gps_xi_dot[2];
    v[QR_gps_lat] = o.gps_lat;
    v[QR_gps_lon] = o.gps_lon;
    v[QR_gps_alt] = o.gps_alt;
    v[QR_gps_fix] = o.gps_fix;
    v[QR_gps_time] = o.gps_time;
    for (i = 0; i < FMU_NUM_STATES; ++i) v[FMU_STATE_REALS[i]] = inst->s.x[i];
}

int fmu_model_exit_initialization(GlueInstance *inst, const char *fn)
{
    const char *why = sens_params_refusal(&inst->model.par);
    if (why != NULL) {
        glue_fail(inst, "%s: %s (gps_latency = %g s, gps_rate = %g Hz)", fn, why,
                  inst->model.par.gps_latency, inst->model.par.gps_rate);
        return 0;
    }
    return 1;
}

int fmu_model_states_are_valid(const double x[]) { return sens_memory_is_valid(x); }

/* One sub-step per sample of the fastest sensor, so that the glue's bound on the sub-steps
 * of one call bounds a step's work too. */
long fmu_model_substep_count(const GlueInstance *inst, double H, double *h_max)
{
    const double n = sens_samples_in(&inst->model.par, inst->s.time, H);
    const long count = n < 1.0 ? 1 : n > 2e9 ? 2000000000L : (long)n;
    *h_max = H / (double)count;
    return count;
}

static void advance(const GlueInstance *inst, double x[], double t_end)
{
    SensTruth truth;
    truth_from_variables(inst->s.real, &truth);
    sens_advance(&inst->model.par, &inst->model.derived, &truth, t_end, 0, x);
}

void fmu_model_integrate(const GlueInstance *inst, double x[], double H)
{
    advance(inst, x, inst->s.time + H);
}

void fmu_model_begin_step(const GlueInstance *inst, double x[])
{
    (void)inst;
    (void)x;
}

/* The glue keeps the instance's time at the sub-step's start. */
void fmu_model_substep(const GlueInstance *inst, double x[], double h)
{
    advance(inst, x, inst->s.time + h);
}

void fmu_model_describe_inputs(const GlueInstance *inst, char *buf, size_t size)
{
    const double *v = inst->s.real;
    snprintf(buf, size, "X Y Z = %g %g %g m, ax_B ay_B az_B = %g %g %g m/s2, p q r = %g %g %g "
             "rad/s, gps_enabled = %g", v[QR_X], v[QR_Y], v[QR_Z], v[QR_ax_B], v[QR_ay_B],
             v[QR_az_B], v[QR_p], v[QR_q], v[QR_r], v[QR_gps_enabled]);
}
