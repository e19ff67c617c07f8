/*
 * The controller's variables and its core, for every FMU whose table holds the controller's
 * rows under their names (QuadController.fmu; QuadClosedLoop.fmu, whose table build_fmu.py
 * composes): its parameters into CtrlParams, and the LQR gain designed again only when they
 * or the setpoint's yaw changed. Include it after the table; it includes no FMI header.
 */
#ifndef CTRL_BINDING_H
#define CTRL_BINDING_H

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ctrl_core.h"

static CtrlLoop ctrl_loop_from_variables(const double *v, int kp, int kd, int ki, int limit,
                                         int zone)
{
    CtrlLoop L;
    L.kp = v[kp];
    L.kd = v[kd];
    L.ki = ki >= 0 ? v[ki] : 0.0;
    L.integral_limit = limit >= 0 ? v[limit] : 0.0;
    L.integral_zone = zone >= 0 ? v[zone] : 0.0;
    return L;
}

static void ctrl_params_from_variables(const double *v, const int *integer, CtrlParams *p)
{
    static const int dev[CTRL_NX] = {QR_lqr_dev_X, QR_lqr_dev_Y, QR_lqr_dev_Z,
                                     QR_lqr_dev_phi, QR_lqr_dev_theta, QR_lqr_dev_psi,
                                     QR_lqr_dev_Xdot, QR_lqr_dev_Ydot, QR_lqr_dev_Zdot,
                                     QR_lqr_dev_p, QR_lqr_dev_q, QR_lqr_dev_r};
    static const int dev_u[CTRL_NU] = {QR_lqr_dev_U1, QR_lqr_dev_U2, QR_lqr_dev_U3,
                                       QR_lqr_dev_U4};
    int i;
    memset(p, 0, sizeof *p); /* padding too: the parameters are compared bytewise */
    p->m = v[QR_m];
    p->g = v[QR_g];
    p->l = v[QR_l];
    p->Ixx = v[QR_Ixx];
    p->Iyy = v[QR_Iyy];
    p->Izz = v[QR_Izz];
    p->b = v[QR_b];
    p->d = v[QR_d];
    p->mode = integer[QI_mode];
    p->thrust_to_weight = v[QR_thrust_to_weight];
    for (i = 0; i < CTRL_NX; ++i) p->dev_x[i] = v[dev[i]];
    for (i = 0; i < CTRL_NU; ++i) p->dev_u[i] = v[dev_u[i]];
    p->horizontal = ctrl_loop_from_variables(v, QR_pid_xy_kp, QR_pid_xy_kd, QR_pid_xy_ki,
                                             QR_pid_xy_integral_limit,
                                             QR_pid_xy_integral_zone);
    p->vertical = ctrl_loop_from_variables(v, QR_pid_z_kp, QR_pid_z_kd, QR_pid_z_ki,
                                           QR_pid_z_integral_limit, QR_pid_z_integral_zone);
    p->attitude = ctrl_loop_from_variables(v, QR_pid_att_kp, QR_pid_att_kd, -1, -1, -1);
    p->yaw = ctrl_loop_from_variables(v, QR_pid_yaw_kp, QR_pid_yaw_kd, -1, -1, -1);
    p->max_tilt = v[QR_max_tilt];
    p->cruise_xy = v[QR_lqr_cruise_xy];
    p->cruise_z = v[QR_lqr_cruise_z];
}

/* The LQR gain for p and the yaw psi_ref, designed again only when either changed
 * (quadfmu.control.LQR does the same); *failed is set if the last design failed. */
static void ctrl_update_gain(const CtrlParams *p, double psi_ref, CtrlGain *gain,
                             CtrlParams *designed_par, int *designed, int *failed)
{
    if (p->mode != CTRL_MODE_LQR ||
        (*designed && gain->psi == psi_ref && memcmp(designed_par, p, sizeof *p) == 0))
        return;
    *failed = ctrl_design_lqr(p, psi_ref, gain) != 0;
    *designed = !*failed;
    *designed_par = *p;
}

/* Whether the vehicle's hover speed and rotor limit are finite numbers (m·g/(4b) can
 * overflow for extreme values within the variables' ranges). */
static int ctrl_vehicle_is_flyable(const CtrlParams *p)
{
    return isfinite(ctrl_hover_rpm(p)) && isfinite(ctrl_max_rpm(p)) && ctrl_hover_rpm(p) > 0.0;
}

/* Why the controller cannot fly these variables, as text into buf (for a refusal at the end of
 * initialisation), or 0 if it can: no finite hover speed, or no LQR gain for psi_ref. */
static int ctrl_design_refusal(const CtrlParams *p, int design_failed, const double *v,
                               char *buf, size_t size)
{
    if (!ctrl_vehicle_is_flyable(p)) {
        snprintf(buf, size, "m = %g kg, g = %g m/s2 and b = %g N.s2 give no finite hover "
                 "speed sqrt(m*g/(4*b))", v[QR_m], v[QR_g], v[QR_b]);
        return 1;
    }
    if (design_failed) {
        snprintf(buf, size, "the LQR gain could not be designed for these parameters and "
                 "psi_ref = %g rad (the Riccati equation has no stabilising solution)",
                 v[QR_psi_ref]);
        return 1;
    }
    return 0;
}

/* The memory in a state vector: X, Y, Z integrals and the time of the last step. */
static void ctrl_memory_from_state(const double x[4], CtrlMemory *m)
{
    m->integral[0] = x[0];
    m->integral[1] = x[1];
    m->integral[2] = x[2];
    m->t_last = x[3];
    m->has_t_last = 1;
}

static void ctrl_memory_to_state(const CtrlMemory *m, double x[4])
{
    x[0] = m->integral[0];
    x[1] = m->integral[1];
    x[2] = m->integral[2];
    x[3] = m->t_last;
}

#endif
