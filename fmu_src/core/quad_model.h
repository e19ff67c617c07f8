/*
 * Quadcopter model core: Benić, Piljek, Kotarski (2016), '+' configuration.
 *
 * Pure C99 physics with no FMI dependency: it allocates nothing, prints nothing and keeps
 * no global state, so the FMI glue, a batch runner or a plain C test can all drive it.
 * Frames and signs: docs/conventions.md.
 */
#ifndef QUAD_MODEL_H
#define QUAD_MODEL_H

/* Rotor layouts. The paper's is '+'; its conclusion names the X as a modification. */
typedef enum {
    QUAD_PLUS = 1,  /* X_B through rotor 1, Y_B through rotor 4 (the paper) */
    QUAD_CROSS = 2  /* 'X': every rotor 45 deg from the axes, rotor 1 front-left */
} QuadConfiguration;

/* Which sign eq. (14)'s gyroscopic torque takes (docs/conventions.md derives both). */
typedef enum {
    QUAD_GYRO_CONSISTENT = 1, /* the torque of the rotor spins eq. (20) implies: rotors 1, 3
                               * counter-clockwise seen from above (the default) */
    QUAD_GYRO_PRINTED = 2     /* eq. (14) as printed: the torque of the opposite spins */
} QuadGyroForm;

/* What the four inputs are. */
typedef enum {
    QUAD_RPM_INPUT = 1,     /* rotor speeds in rpm (the paper's, Table 1) */
    QUAD_THROTTLE_INPUT = 2 /* throttles in [0, 1] of ideal ESCs driving DC motors from a
                             * LiPo battery; rotor speeds and state of charge are states */
} QuadInputMode;

/* Vehicle parameters, SI units, symbols as in the paper. The fields after Jtp extend the
 * paper (its conclusion's further work); quad_params_defaults sets them so that they change
 * nothing, and then every result is the paper's model bit for bit. */
typedef struct {
    double m;    /* mass [kg] (eq. 10) */
    double g;    /* gravitational acceleration along -Z_E [m/s^2] (eq. 13) */
    double l;    /* arm: centre of gravity to propulsor axis [m] (eqs. 18, 19) */
    double Ixx;  /* principal moments of inertia [kg m^2] (eq. 9) */
    double Iyy;
    double Izz;
    double b;    /* thrust coefficient [N s^2] (eq. 17) */
    double d;    /* drag (yaw torque) coefficient [N m s^2] (eq. 21) */
    double Jtp;  /* rotor + propeller moment of inertia [kg m^2] (eq. 14) */
    QuadGyroForm gyro_form; /* sign of eq. (14); -DQUAD_PAPER_ONLY: always as printed */

    QuadConfiguration configuration;
    double tau_rotor;        /* first-order lag from commanded to actual rpm [s]; 0: none */
    double n_min, n_max;     /* rotor speed limits [rpm] */
    double drag_lin;         /* translational drag -drag_lin v_rel [N s/m] */
    double drag_quad;        /* translational drag -drag_quad |v_rel| v_rel [N s^2/m^2] */
    double drag_rot;         /* rotational drag -drag_rot omega_B [N m s] */
    int ground;              /* 1: the ground Z = 0 carries the vehicle (co-simulation) */
    double ground_effect_radius; /* rotor radius for the ground effect [m]; 0: none */

    /* Motors and battery (input_mode 2; docs/motors-and-battery.md). */
    QuadInputMode input_mode;
    double Kv;         /* motor velocity constant [rpm/V], as datasheets give it */
    double R_m;        /* motor winding resistance [ohm] */
    double i_0;        /* motor no-load current [A] */
    int cells;         /* LiPo cells in series */
    double capacity;   /* pack capacity [mAh] */
    double R_batt;     /* pack internal resistance [ohm] */
    double i_avionics; /* current drawn by everything but the motors [A] */
    double SoC_start;  /* state of charge at the start [1] */
} QuadParams;

/* The extensions switched off: the paper's model, with the gyroscopic torque consistent
 * with eq. (20). The paper's own fields are left alone. */
void quad_params_defaults(QuadParams *par);

/* Translational dynamics: which velocity is integrated. */
typedef enum {
    QUAD_BODY_FRAME = 1,   /* eq. (24): v_B = [u v w] */
    QUAD_HYBRID_FRAME = 2  /* eq. (27): xi_dot = [Xdot Ydot Zdot] */
} QuadFormulation;

/* State vector layout. The attitude is a unit quaternion (scalar first) rather than the
 * Euler angles of eq. (4), so that eq. (8)'s singularity at theta = +-90 deg never enters
 * the integration. V1..V3 hold v_B (body frame) or xi_dot (hybrid frame). */
enum {
    QUAD_X, QUAD_Y, QUAD_Z,
    QUAD_V1, QUAD_V2, QUAD_V3,
    QUAD_P, QUAD_Q, QUAD_R,
    QUAD_QW, QUAD_QX, QUAD_QY, QUAD_QZ,
    QUAD_N1, QUAD_N2, QUAD_N3, QUAD_N4, /* actual rotor speeds [rpm] (lag or motors) */
    QUAD_SOC,                           /* battery state of charge [1] (input_mode 2) */
    QUAD_NX
};

/* What is held over a communication step: the controllable variables of eq. (15) and the
 * gyroscopic residual of eq. (14) from the commanded rotor speeds, and the disturbances. */
typedef struct {
    double U1, U2, U3, U4;  /* [N], [N m], [N m], [N m] (eqs. 16, 18-20) */
    double Omega;           /* -w1 + w2 - w3 + w4 [rad/s] (eq. 14) */
    double n_cmd[4];        /* commanded rotor speeds within [n_min, n_max] [rpm] */
    double throttle[4];     /* ESC throttles within [0, 1] (input_mode 2) */
    double wind_E[3];       /* wind velocity, E-frame [m/s]; acts through the drag */
    double F_E[3];          /* external force, E-frame [N] */
    double M_B[3];          /* external torque, B-frame [N m] */
    int disturbed;          /* any of F_E, M_B non-zero (set by quad_set_disturbances) */
} QuadControls;

/* Attitude as roll-pitch-yaw (eq. 2), with the conventions of docs/conventions.md. */
typedef struct {
    double phi, theta, psi;
} QuadEuler;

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

/* Gain [1/s] of the term that pulls |q| back to 1 in quad_derivatives_any_norm. */
#define QUAD_NORM_GAIN 1.0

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

/* What the FMU reports at a communication point: QuadOutputs, one double per output row of
 * fmu_src/Quadcopter/model.toml in its order, generated into quad_outputs.h. */
#include "quad_outputs.h"

enum { QUAD_NOUT = (int)(sizeof(QuadOutputs) / sizeof(double)) };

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
