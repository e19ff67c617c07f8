/*
 * Lane blocks: QUAD_LANES vehicles side by side in structure-of-arrays form, every quantity
 * stored as q[k][lane], so that a loop over the lanes reads and writes whole vectors. The
 * batch core (quad_batch.c) fills and reads them; quad_lanes.c steps them with the physics of
 * quad_physics.h, once per instruction set (see quad_batch.c's dispatcher).
 *
 * Nothing here is physics: the helpers only move one lane's values between a block and the
 * scalar QuadParams, QuadControls and state vector that quad_physics.h takes. The parameter
 * list comes from model.toml (quad_parameters.h) and the state is QUAD_NX doubles, so new
 * parameters and states reach the lanes without an edit here.
 */
#ifndef QUAD_LANE_BLOCK_H
#define QUAD_LANE_BLOCK_H

#include <float.h>
#include <math.h>

#include "quad_model.h"
#include "quad_parameters.h"
#include "quad_physics.h"

/* Eight doubles: one AVX-512 register, two AVX2 registers, four SSE2 or NEON registers. */
#define QUAD_LANES 8

/* The double fields of QuadControls, as X(index name, field). `disturbed` is not among them:
 * a block's lanes share it, through QuadFeatures. */
#define QUAD_CONTROL_FIELDS(X) \
    X(U1, U1) X(U2, U2) X(U3, U3) X(U4, U4) X(Omega, Omega) \
    X(n1, n_cmd[0]) X(n2, n_cmd[1]) X(n3, n_cmd[2]) X(n4, n_cmd[3]) \
    X(t1, throttle[0]) X(t2, throttle[1]) X(t3, throttle[2]) X(t4, throttle[3]) \
    X(wind_X, wind_E[0]) X(wind_Y, wind_E[1]) X(wind_Z, wind_E[2]) \
    X(F_X, F_E[0]) X(F_Y, F_E[1]) X(F_Z, F_E[2]) \
    X(M_X, M_B[0]) X(M_Y, M_B[1]) X(M_Z, M_B[2])

enum {
#define QC_ENUM(name, field) QC_##name,
    QUAD_CONTROL_FIELDS(QC_ENUM)
#undef QC_ENUM
    QUAD_NCTL
};

/* A field added to QuadControls must be added to QUAD_CONTROL_FIELDS too: this fails to
 * compile until it is (the int `disturbed` and padding make up the rest of the struct). */
typedef char quad_control_fields_complete[
    sizeof(QuadControls) <= QUAD_NCTL * sizeof(double) + sizeof(double) ? 1 : -1];

/* The fields of QuadInverses. */
#define QUAD_INVERSE_FIELDS(X) \
    X(m) X(Ixx) X(Iyy) X(Izz) X(tau_rotor) X(ratio_p) X(ratio_q) X(ratio_r)

enum {
#define QINV_ENUM(name) QINV_##name,
    QUAD_INVERSE_FIELDS(QINV_ENUM)
#undef QINV_ENUM
    QUAD_NINV
};

typedef char quad_inverse_fields_complete[
    sizeof(QuadInverses) == QUAD_NINV * sizeof(double) ? 1 : -1];

/* Where a block's arrays start: on a 64-byte boundary, so that no lane row (8 doubles, one
 * AVX-512 register) straddles two cache lines, which costs a load or store twice over. Blocks
 * on the stack at a misaligned address flew a tenth slower (two threads called from Python,
 * whose stack offsets differ from a C caller's). Whatever holds a block aligns it. */
#if defined(__GNUC__)
#define QUAD_LANE_ALIGNED __attribute__((aligned(64)))
#else
#define QUAD_LANE_ALIGNED
#endif

typedef struct {
    double par[QUAD_NUM_PARAMS][QUAD_LANES]; /* parameter rows (quad_parameters.h order) */
    double inv[QUAD_NINV][QUAD_LANES];       /* their reciprocals (phys_inverses) */
    double ctl[QUAD_NCTL][QUAD_LANES];       /* controls held over the step */
} QUAD_LANE_ALIGNED QuadLaneInputs;

typedef double QuadLaneState[QUAD_NX][QUAD_LANES]; /* declared QUAD_LANE_ALIGNED */

PHYS_INLINE void quad_lane_params(const QuadLaneInputs *in, int l, QuadParams *p)
{
#define FROM_REAL(name) p->name = in->par[QP_##name][l];
#define FROM_INTEGER(name) p->name = (int)in->par[QP_##name][l];
    QUAD_PARAMS_FIELDS(FROM_REAL, FROM_INTEGER)
#undef FROM_REAL
#undef FROM_INTEGER
}

PHYS_INLINE void quad_lane_inverses(const QuadLaneInputs *in, int l, QuadInverses *inv)
{
#define FROM_INV(name) inv->name = in->inv[QINV_##name][l];
    QUAD_INVERSE_FIELDS(FROM_INV)
#undef FROM_INV
}

/* Sets lane l's parameters: the row (quad_parameters.h order) and par, the same values as a
 * QuadParams, whose reciprocals the lane's derivative uses. */
PHYS_INLINE void quad_lane_set_params(QuadLaneInputs *in, int l, const double *row,
                                      const QuadParams *par)
{
    QuadInverses inv;
    int k;
    for (k = 0; k < QUAD_NUM_PARAMS; ++k) in->par[k][l] = row[k];
    phys_inverses(par, &inv);
#define TO_INV(name) in->inv[QINV_##name][l] = inv.name;
    QUAD_INVERSE_FIELDS(TO_INV)
#undef TO_INV
}

PHYS_INLINE void quad_lane_controls(const QuadLaneInputs *in, int l, QuadFeatures f,
                                    QuadControls *c)
{
#define FROM_CTL(name, field) c->field = in->ctl[QC_##name][l];
    QUAD_CONTROL_FIELDS(FROM_CTL)
#undef FROM_CTL
    c->disturbed = f.disturbed;
}

PHYS_INLINE void quad_lane_set_controls(QuadLaneInputs *in, int l, const QuadControls *c)
{
#define TO_CTL(name, field) in->ctl[QC_##name][l] = c->field;
    QUAD_CONTROL_FIELDS(TO_CTL)
#undef TO_CTL
}

/* One lane of a state block (not const: C99 has no implicit conversion to a pointer to const
 * arrays). */
PHYS_INLINE void quad_lane_get(QuadLaneState x, int l, double xl[QUAD_NX])
{
    int k;
    for (k = 0; k < QUAD_NX; ++k) xl[k] = x[k][l];
}

PHYS_INLINE void quad_lane_put(QuadLaneState x, int l, const double xl[QUAD_NX])
{
    int k;
    for (k = 0; k < QUAD_NX; ++k) x[k][l] = xl[k];
}

/* Lane l's controls c, and its rotor rows where the rotors follow the command at once
 * (phys_set_rotors, which phys_integrate calls every step): the lane steppers leave those rows
 * as they find them, so whatever sets a lane's controls sets them too, once, and not every
 * step. f: the lane's features. */
PHYS_INLINE void quad_lane_command(QuadLaneInputs *in, double (*x)[QUAD_LANES], int l,
                                   QuadFeatures f, const QuadControls *c)
{
    double xl[QUAD_NX];
    quad_lane_set_controls(in, l, c);
    quad_lane_get(x, l, xl);
    phys_set_rotors(f, c, xl);
    quad_lane_put(x, l, xl);
}

/* One lane as the scalar core takes it: its parameters, controls and state. */
typedef struct {
    QuadParams p;
    QuadInverses inv;
    QuadControls c;
    double x[QUAD_NX];
} QuadLane;

PHYS_INLINE void quad_lane_load(const QuadLaneInputs *in, QuadLaneState x, int l,
                                QuadFeatures f, QuadLane *lane)
{
    quad_lane_params(in, l, &lane->p);
    quad_lane_inverses(in, l, &lane->inv);
    quad_lane_controls(in, l, f, &lane->c);
    quad_lane_get(x, l, lane->x);
}

/* Where a vehicle must stay: a lane stops at the first step that ends outside. */
typedef struct {
    double cos_tilt;         /* R33 = cos(tilt of Z_B from Z_E) at least this */
    double low[3], high[3];  /* the box [m] */
} QuadLaneLimits;

/* Why a lane stopped (0: it flies on). */
enum { QUAD_STOP_NONE = 0, QUAD_STOP_NOT_FINITE = 1, QUAD_STOP_TILT = 2, QUAD_STOP_BOX = 3,
       QUAD_STOP_UNUSED = 4 /* a lane with no vehicle */ };

/* Why a lane's state may not go on (QUAD_STOP_*), as a double and in selects of doubles rather
 * than branches, so that a loop over lanes vectorises. A value times zero is zero if it is
 * finite and NaN if not, and NaN stays NaN through the sum: one multiply and one add a state,
 * not a branch. */
PHYS_INLINE double quad_lane_stop_code(const QuadLaneLimits *lim, const double xl[QUAD_NX])
{
    double R[9], zero = 0.0, outside = 0.0, tilted, bad;
    int k;
    for (k = 0; k < QUAD_NX; ++k) zero += xl[k] * 0.0;
    phys_rotation(&xl[QUAD_QW], R);
    /* Every comparison made whatever the others give: one that is skipped on some lanes would
     * be a branch. */
    for (k = 0; k < 3; ++k) {
        outside = xl[QUAD_X + k] < lim->low[k] ? 1.0 : outside;
        outside = xl[QUAD_X + k] > lim->high[k] ? 1.0 : outside;
    }
    tilted = R[8] < lim->cos_tilt ? 1.0 : 0.0;
    bad = zero == 0.0 ? 0.0 : 1.0;
    return bad > 0.0 ? (double)QUAD_STOP_NOT_FINITE
           : tilted > 0.0 ? (double)QUAD_STOP_TILT : outside * QUAD_STOP_BOX;
}

PHYS_INLINE long quad_lane_stop_reason(const QuadLaneLimits *lim, const double xl[QUAD_NX])
{
    return (long)quad_lane_stop_code(lim, xl);
}

/* One communication step of every lane still flying (stop[l] == 0): n RK4 sub-steps of h of
 * x, exactly as phys_integrate steps one vehicle whose features are f, for lanes whose
 * controls quad_lane_command set (with the rotor rows phys_integrate would set); a lane that
 * ended beyond the limits (or not finite) gets its reason in stop[l]. A lane that had stopped
 * before keeps its state. So does a lane whose step is not finite, when `trial` is given
 * (where the stepper keeps the rows it changes before the step); with trial NULL such a
 * lane's state is left as the step made it, for the caller to restore, and no copy is made
 * of blocks whose lanes all fly (a tenth of a step's time with SSE2). Returns the number of
 * lanes that stopped in this step. One function per instruction set the build compiled
 * (quad_lanes.c). */
typedef int QuadLaneStepper(const QuadLaneInputs *in, QuadFormulation form, QuadFeatures f,
                            long n, double h, const QuadLaneLimits *limits, QuadLaneState x,
                            QuadLaneState trial, long stop[QUAD_LANES]);

/* The Euler angles (phi, theta, psi) of every lane, eta[angle][lane], from its quaternion's
 * rows quat[0..3] (a state block's QUAD_QW .. QUAD_QZ), bit for bit phys_euler_from_quat's;
 * with `float32`, values whose float32 roundings are those of its bits (all a float32 record
 * keeps), which may take less time. One function per instruction set, as the steppers. */
typedef void QuadLaneEuler(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                           int float32);

/* The outputs of every lane of a state block x whose lanes fly with features f, as rows
 * out[k][lane] for QuadOutputs index k: X .. qz (phys_state_outputs', the Euler angles eta
 * from QuadLaneEuler) and, with `drive`, U1 .. az_B (phys_rotor_outputs_of's and
 * phys_pack_outputs_of's), bit for bit, for lanes whose own features are f. Returns 0, having
 * written nothing, where there is no vectorised loop for f (the scalar path's: never). */
typedef int QuadLaneOutputs(const QuadLaneInputs *in, QuadFormulation form, QuadFeatures f,
                            double (*x)[QUAD_LANES], double eta[3][QUAD_LANES], int drive,
                            double out[QUAD_NOUT][QUAD_LANES]);

#endif
