/*
 * Quadcopter model core: Benić, Piljek, Kotarski (2016), the paper's '+' frame and the 'X'.
 *
 * Pure C99 physics with no FMI dependency: it allocates nothing, prints nothing and keeps
 * no global state, so the FMI glue, a batch runner or a plain C test can all drive it.
 * Frames and signs: docs/conventions.md.
 */
#ifndef QUAD_MODEL_H
#define QUAD_MODEL_H

#include "quad_types.h"

/* The extensions switched off: the paper's model, with the gyroscopic torque consistent
 * with eq. (20). The paper's own fields are left alone. */
void quad_params_defaults(QuadParams *par);

/* omega = n * pi / 30 for n in rpm. */
double quad_rad_per_s(double n_rpm);

/* Eqs. (16), (18)-(20) and (14) from the four inputs of par->input_mode: rotor speeds in
 * rpm, limited to [n_min, n_max], or throttles, limited to [0, 1] (the controls then come
 * from the rotor speed states); no disturbances. */
void quad_controls(const QuadParams *par, const double inputs[4], QuadControls *out);

/* Sets the wind, external force and external torque of a QuadControls. */
void quad_set_disturbances(QuadControls *u, const double wind_E[3], const double F_E[3],
                           const double M_B[3]);

/* The time derivative of the state vector: eq. (24) or (27) with the kinematics of eqs.
 * (3)-(8) (the attitude through q_dot = q * [0, omega_B] / 2). */
void quad_derivatives(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                      const double x[QUAD_NX], double dx[QUAD_NX]);

/* The derivative for an external integrator (FMI Model Exchange), which knows nothing of the
 * constraint |q| = 1 and lets it drift. Valid for any non-zero quaternion q: the physics sees
 * the attitude q/|q| (so eqs. 3-8, 24, 27 are evaluated exactly as quad_derivatives does on a
 * unit quaternion), and the quaternion rows are q_dot = q * [0, omega_B] / 2, tangent to the
 * sphere |q| = const, plus QUAD_NORM_GAIN (1 - |q|^2) q, which is zero on the unit sphere and
 * makes it attracting. On a unit quaternion this equals quad_derivatives up to rounding. */
void quad_derivatives_any_norm(const QuadParams *par, QuadFormulation form,
                               const QuadControls *u, const double x[QUAD_NX],
                               double dx[QUAD_NX]);

/* The state with its quaternion scaled to unit length, in place (|q| must be > 0). */
void quad_normalise_state(double x[QUAD_NX]);

/* One classical RK4 step of size h, in place; renormalises the quaternion afterwards. */
void quad_rk4_step(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                   double x[QUAD_NX], double h);

/* Number of equal RK4 sub-steps, none longer than h_max, that cover an interval H > 0. */
long quad_substep_count(double H, double h_max);

/* The start of an integration over a communication step: without a rotor lag the rotors
 * take the commanded speeds at once. */
void quad_begin_integration(const QuadParams *par, const QuadControls *u, double x[QUAD_NX]);

/* One RK4 sub-step of size h, in place; with par->ground, the ground constraint after it. */
void quad_substep(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                  double x[QUAD_NX], double h);

/* Integrates over H with quad_substep_count(H, h_max) equal RK4 sub-steps, in place; with
 * par->ground, the ground constraint after each sub-step (co-simulation only: an external
 * integrator sees the free-flight derivative): bit for bit quad_begin_integration, then
 * quad_substep quad_substep_count(H, h_max) times. */
void quad_integrate(const QuadParams *par, QuadFormulation form, const QuadControls *u,
                    double x[QUAD_NX], double H, double h_max);

/* Rotation matrix R of eq. (7) (B to E) from a unit quaternion, row-major. */
void quad_rotation_matrix(const double quat[4], double R[9]);

/* Quaternion (scalar first) of the Z-Y-X rotation of eq. (7). */
void quad_quat_from_euler(const QuadEuler *eta, double quat[4]);

/* Roll-pitch-yaw of a quaternion: theta in [-pi/2, pi/2], phi and psi in (-pi, pi];
 * where cos(theta) vanishes only psi - phi (or psi + phi) is defined and phi is set to 0. */
void quad_euler_from_quat(const double quat[4], QuadEuler *eta);

/* Sets the state from a pose, the earth-frame velocity xi_dot and the body rates; the
 * rotors start in steady state (at the commanded speeds of u, or at the speeds the motors
 * settle at under u's throttles) and the battery at par->SoC_start. */
void quad_state_from_pose(const QuadParams *par, QuadFormulation form, const double xi[3],
                          const QuadEuler *eta,
                          const double xi_dot[3], const double omega_B[3],
                          const QuadControls *u, double x[QUAD_NX]);

/* Earth-frame velocity xi_dot and body-frame velocity v_B of a state. */
void quad_velocities(QuadFormulation form, const double x[QUAD_NX], double xi_dot[3],
                     double v_B[3]);

/* The outputs of a state under the given controls. */
void quad_outputs(const QuadParams *par, QuadFormulation form, const double x[QUAD_NX],
                  const QuadControls *c, QuadOutputs *out);

/* Open-circuit voltage of one LiPo cell at a state of charge in [0, 1] [V]: linear in the
 * table of quad_model.c (Chen and Rincon-Mora 2006); SoC is held to [0, 1]. */
double quad_cell_ocv(double SoC);

/* 1 when throttles drive the motors (input_mode 2 in a build with the extensions). */
int quad_motorised(const QuadParams *par);

/* 1 when the pack is empty (SoC <= 0): the ESCs cut the motors off. */
int quad_battery_empty(const double x[QUAD_NX]);

/* 1 if every element is finite, else 0. */
int quad_state_is_finite(const double x[QUAD_NX]);

#endif
