/*
 * The quadcopter's variables and its core, for every FMU whose table holds the quadcopter's
 * rows under their names (Quadcopter.fmu; QuadClosedLoop.fmu, whose table build_fmu.py
 * composes from model.toml and controller.toml): parameters into QuadParams, disturbance
 * inputs into QuadControls, the initial state from the pose outputs' start values, and the
 * outputs back into the variables. Include it after the table (quadcopter_variables.h) and
 * quad_parameters.h; it includes no FMI header.
 */
#ifndef QUAD_BINDING_H
#define QUAD_BINDING_H

#include <stddef.h>
#include <stdio.h>

#include "quad_model.h"

/* Every QuadParams field from its variable of the same name (quad_parameters.h). */
static void quad_params_from_variables(const double *v, const int *integer, QuadParams *par)
{
#define FROM_REAL(name) par->name = v[QR_##name];
#define FROM_INTEGER(name) par->name = integer[QI_##name];
    QUAD_PARAMS_FIELDS(FROM_REAL, FROM_INTEGER)
#undef FROM_REAL
#undef FROM_INTEGER
}

/* The shortest rotor lag: 1/tau_rotor of a shorter one, times a rotor speed, overflows the
 * rotor accelerations and the reaction torque. */
#define QUAD_TAU_ROTOR_MIN 1e-6
/* The smallest rotor inertia the motors of input_mode 2 may accelerate (their torque over
 * it is the rotor acceleration). */
#define QUAD_JTP_MOTORISED_MIN 1e-9

/* The quadcopter's checks at the end of initialisation that no declared range expresses (a
 * pair of values, or a range with a hole); the reason into why, 0 if refused. */
static int quad_params_are_consistent(const double *v, const QuadParams *par, char *why,
                                      size_t size)
{
    if (v[QR_n_min] > v[QR_n_max])
        snprintf(why, size, "the rotor speed limits are reversed: n_min = %g rpm > n_max = %g "
                 "rpm", v[QR_n_min], v[QR_n_max]);
    else if (v[QR_tau_rotor] > 0.0 && v[QR_tau_rotor] < QUAD_TAU_ROTOR_MIN)
        snprintf(why, size, "tau_rotor = %g s: the rotor lag is 0 (none) or at least %g s",
                 v[QR_tau_rotor], QUAD_TAU_ROTOR_MIN);
    else if (quad_motorised(par) && !(v[QR_Jtp] >= QUAD_JTP_MOTORISED_MIN))
        snprintf(why, size, "input_mode = 2 needs the rotor inertia Jtp > 0 (at least %g kg.m2: "
                 "the motors accelerate it), got Jtp = %g kg.m2", QUAD_JTP_MOTORISED_MIN,
                 v[QR_Jtp]);
    else
        return 1;
    return 0;
}

/* Whether the attitude quaternion of a state can be normalised: its norm in (1e-6, 1e6). The
 * restoring term keeps an integrated |q| near 1, far from these bounds; outside them q/|q|
 * loses its digits or |q|^2 overflows the outputs. */
static int quad_attitude_is_valid(const double x[QUAD_NX])
{
    const double n2 = x[QUAD_QW] * x[QUAD_QW] + x[QUAD_QX] * x[QUAD_QX] +
                      x[QUAD_QY] * x[QUAD_QY] + x[QUAD_QZ] * x[QUAD_QZ];
    return n2 > 1e-12 && n2 < 1e12;
}

/* The rotor commands (rpm or throttles, after quad_controls) are set; now the disturbances. */
static void quad_disturbances_from_variables(const double *v, QuadControls *u)
{
    const double wind_E[3] = {v[QR_wind_x_E], v[QR_wind_y_E], v[QR_wind_z_E]};
    const double F_E[3] = {v[QR_Fx_E], v[QR_Fy_E], v[QR_Fz_E]};
    const double M_B[3] = {v[QR_Mx_B], v[QR_My_B], v[QR_Mz_B]};
    quad_set_disturbances(u, wind_E, F_E, M_B);
}

/* Before initialisation ends, the state follows the start values of the pose outputs. */
static void quad_state_from_start_values(const double *v, const QuadParams *par,
                                         QuadFormulation f, const QuadControls *u,
                                         double x[QUAD_NX])
{
    const double xi[3] = {v[QR_X], v[QR_Y], v[QR_Z]};
    const double xi_dot[3] = {v[QR_Xdot], v[QR_Ydot], v[QR_Zdot]};
    const double omega_B[3] = {v[QR_p], v[QR_q], v[QR_r]};
    QuadEuler eta;
    eta.phi = v[QR_phi];
    eta.theta = v[QR_theta];
    eta.psi = v[QR_psi];
    quad_state_from_pose(par, f, xi, &eta, xi_dot, omega_B, u, x);
}

/* The outputs into their variables; the pose outputs only once initialisation has ended
 * (before, they are the exact start values a tool has set). */
static void quad_outputs_to_variables(const QuadOutputs *o, int with_pose, double *v)
{
#define POSE_TO_VARIABLE(name) if (with_pose) v[QR_##name] = o->name;
#define OUTPUT_TO_VARIABLE(name) v[QR_##name] = o->name;
    QUAD_OUTPUT_FIELDS(POSE_TO_VARIABLE, OUTPUT_TO_VARIABLE)
#undef POSE_TO_VARIABLE
#undef OUTPUT_TO_VARIABLE
}

#endif
