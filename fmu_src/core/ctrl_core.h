/*
 * The quadcopter's controllers, without FMI: an LQR and a cascaded PID that turn the measured
 * hybrid state (X Y Z phi theta psi Xdot Ydot Zdot p q r, eq. 27) and a setpoint (X, Y, Z,
 * psi) into rotor speeds n1..n4 in rpm. The same laws, gains and mixer as quadfmu.control
 * (docs/control.md); tests/control/test_controller_core.py checks the two against each other.
 *
 * The core includes no FMI header, allocates nothing and prints nothing. The LQR's gain is
 * designed here, from the vehicle parameters and the weights, by solving the continuous
 * algebraic Riccati equation of the hover linearisation (ctrl_design_lqr).
 */
#ifndef CTRL_CORE_H
#define CTRL_CORE_H

#define CTRL_NX 12 /* the measured state */
#define CTRL_NU 4  /* U1..U4 */

enum { CTRL_MODE_LQR = 1, CTRL_MODE_PID = 2 };

/* Positions in the measured state. */
enum { CX_X, CX_Y, CX_Z, CX_PHI, CX_THETA, CX_PSI, CX_XDOT, CX_YDOT, CX_ZDOT, CX_P, CX_Q, CX_R };

/* One PID loop on error e and measured rate: kp·e + ki·∫e − kd·rate (quadfmu.control.LoopGains). */
typedef struct {
    double kp, kd, ki, integral_limit, integral_zone;
} CtrlLoop;

typedef struct {
    /* The vehicle (Table 1 symbols): only the mixer and the conversion of accelerations into
     * forces and torques use it. */
    double m, g, l, Ixx, Iyy, Izz, b, d;
    int mode;               /* CTRL_MODE_LQR or CTRL_MODE_PID */
    double thrust_to_weight; /* the rotor limit: n_max = sqrt(thrust_to_weight) · n_hover */
    /* LQR (Bryson's rule): largest acceptable deviations of X Y Z, phi theta psi, Xdot Ydot
     * Zdot, p q r, and the accelerations U1/m, U2/Ixx, U3/Iyy, U4/Izz. */
    double dev_x[CTRL_NX];
    double dev_u[CTRL_NU];
    /* Cascaded PID. */
    CtrlLoop horizontal, vertical, attitude, yaw;
    double max_tilt; /* rad */
    /* LQR reference shaping: the horizontal and vertical speeds (m/s) at which the law flies
     * towards a far setpoint; the position error it sees is cut back to give no more. */
    double cruise_xy, cruise_z;
} CtrlParams;

/* What the controller remembers between communication points (its discrete state). */
typedef struct {
    double integral[3]; /* ∫(ξ_s − ξ) dt of the PID's outer loops, m.s */
    double t_last;      /* the time of the last committed evaluation */
    int has_t_last;
} CtrlMemory;

/* The LQR gain for a setpoint yaw, U = u0 − K·(x − x_s). */
typedef struct {
    double K[CTRL_NU][CTRL_NX];
    double u0[CTRL_NU];
    double psi; /* the yaw it was designed for */
} CtrlGain;

/* The hover linearisation at yaw psi with inputs U1..U4 (docs/control.md): A (12 x 12) and
 * B (12 x 4), and the hover controls u0. */
void ctrl_hover_model(const CtrlParams *p, double psi, double A[CTRL_NX][CTRL_NX],
                      double B[CTRL_NX][CTRL_NU], double u0[CTRL_NU]);

/* Designs the LQR gain at yaw psi. Returns 0 on success, non-zero if the Riccati solution
 * could not be found (the gain is then left unchanged). */
int ctrl_design_lqr(const CtrlParams *p, double psi, CtrlGain *gain);

/* Rotor speed limit n_max (rpm) and hover speed (rpm). */
double ctrl_hover_rpm(const CtrlParams *p);
double ctrl_max_rpm(const CtrlParams *p);

/* The controller's output at time t for measured state x and setpoint ref = (X, Y, Z, psi):
 * rotor speeds n[4] (rpm), the controls asked for U[4] (may be NULL), and in *next the memory
 * after this evaluation (committed by the caller when the step is taken). gain is used in
 * LQR mode only and must have been designed for ref[3]. Returns 1 if the rotors could not give
 * the controls asked for (yaw cut back or a rotor speed clipped), else 0. */
int ctrl_evaluate(const CtrlParams *p, const CtrlGain *gain, const CtrlMemory *memory,
                  double t, const double x[CTRL_NX], const double ref[4], double n[4],
                  double U[4], CtrlMemory *next);

/* An angle (rad) wrapped into (−π, π], as quadfmu.reference.wrap_angle. */
double ctrl_wrap_angle(double a);

#endif
