/*
 * The model core's types and constants: the vehicle's parameters, the state vector's layout,
 * the controls, the outputs. The lowest header of the core, below the physics (quad_physics.h)
 * and the core's functions (quad_model.h), which both include it. No FMI, no functions.
 */
#ifndef QUAD_TYPES_H
#define QUAD_TYPES_H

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

/* Gain [1/s] of the term that pulls |q| back to 1 in quad_derivatives_any_norm. */
#define QUAD_NORM_GAIN 1.0

/* What the FMU reports at a communication point: QuadOutputs, one double per output row of
 * fmu_src/Quadcopter/model.toml in its order, generated into quad_outputs.h. */
#include "quad_outputs.h"

enum { QUAD_NOUT = (int)(sizeof(QuadOutputs) / sizeof(double)) };

#endif
