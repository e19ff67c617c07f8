/*
 * The lane loops: quad_physics.h's RK4 step inside a loop over the lanes of a block, which
 * the compiler vectorises (one lane per vector element). build_fmu.py compiles this file
 * once per instruction set, naming the function by QUAD_LANES_ISA (baseline, avx2, avx512);
 * quad_batch.c picks one at run time. Every build keeps -ffp-contract=off, so each lane's
 * arithmetic is the scalar core's, operation for operation, whatever the vector width.
 * The loop is compiled once per kind of vehicle (LANE_KINDS), with the kind's features as
 * constants: features known only at run time leave branches in the loop, which stops it
 * vectorising.
 */
#include <stddef.h>
#include <string.h>

#include "quad_lanes.h"
#include "quad_scalar.h" /* for the kinds without a vectorised loop */

#ifndef QUAD_LANES_ISA
#define QUAD_LANES_ISA baseline
#endif
#define LANES_NAME2(isa) quad_lanes_step_##isa
#define LANES_NAME(isa) LANES_NAME2(isa)
#define OUTPUTS_NAME2(isa) quad_lanes_outputs_##isa
#define OUTPUTS_NAME(isa) OUTPUTS_NAME2(isa)

/* One RK4 step of every lane. Inlined with constant form and features, the body has no
 * branch left, and the loop over lanes vectorises; `restrict` tells the compiler that the
 * state and the inputs do not overlap, which it cannot check at run time for so many arrays. */
PHYS_INLINE void lanes_rk4(const QuadLaneInputs *restrict in, QuadFormulation form,
                           QuadFeatures f, double h, double (*restrict x)[QUAD_LANES])
{
    int l;
    for (l = 0; l < QUAD_LANES; ++l) {
        QuadLane v;
        quad_lane_load(in, x, l, f, &v);
        phys_rk4_step(&v.p, &v.inv, form, f, &v.c, v.x, h);
        quad_lane_put(x, l, v.x);
    }
}

/* n sub-steps of every lane: the lane loop, then what follows each sub-step lane by lane (the
 * ground contact: branches that differ between lanes), when f has any. */
PHYS_INLINE void lanes_substeps(const QuadLaneInputs *restrict in, QuadFormulation form,
                                QuadFeatures f, long n, double h,
                                double (*restrict x)[QUAD_LANES])
{
    long k;
    int l;
    for (k = 0; k < n; ++k) {
        lanes_rk4(in, form, f, h, x);
        if (f.motors || f.ground)
            for (l = 0; l < QUAD_LANES; ++l) {
                QuadLane v;
                quad_lane_load(in, x, l, f, &v);
                phys_after_substep(&v.p, form, f, &v.c, v.x);
                quad_lane_put(x, l, v.x);
            }
    }
}

/* The kinds of vehicle the lane loop is compiled for with its features constant, one copy per
 * formulation each: the paper's model, each extension on its own but the motors (whose
 * battery curve is a table lookup, a loop per lane), and the air's usual combinations (drag
 * with wind and gusts). With constant features the derivative has no branch left and the
 * loop vectorises (check with -fopt-info-vec: two loops per kind); see kind_of for the rest. */
#define LANE_KINDS(X) \
    X(paper, .gyro_printed = !EXTENDED) \
    X(disturbed, .disturbed = 1, .gyro_printed = !EXTENDED) \
    X(dragged, .dragged = 1, .gyro_printed = !EXTENDED) \
    X(dragged_disturbed, .dragged = 1, .disturbed = 1, .gyro_printed = !EXTENDED) \
    X(air, .dragged = 1, .rot_dragged = 1, .gyro_printed = !EXTENDED) \
    X(air_disturbed, .dragged = 1, .rot_dragged = 1, .disturbed = 1, \
      .gyro_printed = !EXTENDED) \
    X(rot_dragged, .rot_dragged = 1, .gyro_printed = !EXTENDED) \
    X(lagging, .lagging = 1, .gyro_printed = !EXTENDED) \
    X(cross, .cross = 1, .gyro_printed = !EXTENDED) \
    X(ground_effect, .ground_effect = 1, .gyro_printed = !EXTENDED) \
    X(ground, .ground = 1, .gyro_printed = !EXTENDED) \
    X(printed, .gyro_printed = 1)

typedef void LaneKind(const QuadLaneInputs *restrict in, QuadFormulation form, long n, double h,
                      double (*restrict x)[QUAD_LANES]);
typedef void LaneDrive(const QuadLaneInputs *restrict in, QuadFormulation form,
                       double (*restrict x)[QUAD_LANES], double (*restrict out)[QUAD_LANES]);

#define OUT_INDEX(field) ((int)(offsetof(QuadOutputs, field) / sizeof(double)))

/* The state's outputs X .. qz of every lane (phys_state_outputs'), eta the Euler angles. */
PHYS_INLINE void lanes_state_outputs(QuadFormulation form, double (*restrict x)[QUAD_LANES],
                                     double (*restrict eta)[QUAD_LANES],
                                     double (*restrict out)[QUAD_LANES])
{
    int l, j;
    for (l = 0; l < QUAD_LANES; ++l) {
        double xl[QUAD_NX];
        QuadEuler e;
        QuadOutputs o;
        const double *src = &o.X;
        quad_lane_get(x, l, xl);
        e.phi = eta[0][l];
        e.theta = eta[1][l];
        e.psi = eta[2][l];
        phys_state_outputs(form, xl, &e, &o);
        for (j = 0; j <= OUT_INDEX(qz); ++j) out[j][l] = src[j];
    }
}

/* The drive's outputs of every lane, as phys_drive_outputs gives them: the rotors' and the
 * specific force (phys_rotor_outputs_of's), and the pack's (phys_pack_outputs_of's). */
PHYS_INLINE void lanes_drive_outputs(const QuadLaneInputs *restrict in, QuadFormulation form,
                                     QuadFeatures f, double (*restrict x)[QUAD_LANES],
                                     double (*restrict out)[QUAD_LANES])
{
    int l, j;
    for (l = 0; l < QUAD_LANES; ++l) {
        QuadLane v;
        QuadOutputs o;
        const double *src = &o.X;
        quad_lane_load(in, x, l, f, &v);
        phys_rotor_outputs_of(&v.p, form, f, v.x, &v.c, &o);
        for (j = OUT_INDEX(U1); j <= OUT_INDEX(n4_actual); ++j) out[j][l] = src[j];
        for (j = OUT_INDEX(ax_B); j <= OUT_INDEX(az_B); ++j) out[j][l] = src[j];
    }
    /* The pack's, lane by lane (its curve is looked up in a loop), from the state of charge
     * alone: every kind here is without motors. */
    for (l = 0; l < QUAD_LANES; ++l) {
        Electrics e;
        QuadOutputs o;
        const double *src = &o.X;
        phys_pack_at_rest((int)in->par[QP_cells][l], x[QUAD_SOC][l], &e);
        phys_pack_outputs(&e, x[QUAD_SOC][l], &o);
        for (j = OUT_INDEX(i1); j <= OUT_INDEX(P_batt); ++j) out[j][l] = src[j];
    }
}

#define KIND_FEATURES(name, ...) static const QuadFeatures KIND_##name = {__VA_ARGS__};
LANE_KINDS(KIND_FEATURES)
#undef KIND_FEATURES

#define KIND_STEPPER(name, ...) \
    static void fly_##name(const QuadLaneInputs *restrict in, QuadFormulation form, long n, \
                           double h, double (*restrict x)[QUAD_LANES]) \
    { \
        if (form == QUAD_HYBRID_FRAME) \
            lanes_substeps(in, QUAD_HYBRID_FRAME, KIND_##name, n, h, x); \
        else \
            lanes_substeps(in, QUAD_BODY_FRAME, KIND_##name, n, h, x); \
    }
LANE_KINDS(KIND_STEPPER)
#undef KIND_STEPPER

#define KIND_DRIVE(name, ...) \
    static void drive_##name(const QuadLaneInputs *restrict in, QuadFormulation form, \
                             double (*restrict x)[QUAD_LANES], \
                             double (*restrict out)[QUAD_LANES]) \
    { \
        if (form == QUAD_HYBRID_FRAME) \
            lanes_drive_outputs(in, QUAD_HYBRID_FRAME, KIND_##name, x, out); \
        else \
            lanes_drive_outputs(in, QUAD_BODY_FRAME, KIND_##name, x, out); \
    }
LANE_KINDS(KIND_DRIVE)
#undef KIND_DRIVE

static const struct {
    const QuadFeatures *f;
    LaneKind *fly;
    LaneDrive *drive;
} KINDS[] = {
#define KIND_ENTRY(name, ...) {&KIND_##name, fly_##name, drive_##name},
    LANE_KINDS(KIND_ENTRY)
#undef KIND_ENTRY
};

/* The vectorised loop for vehicles of features f, or NULL if there is none: any other kind
 * (the motors, or several extensions at once) has the features known only at run time, the
 * lane loop does not vectorise, and what GCC makes of it at -O3 flies slower than the scalar
 * core; such blocks are flown one lane at a time by quad_scalar.c's quad_lanes_one_by_one. */
static int kind_index(QuadFeatures f)
{
    int j;
    for (j = 0; j < (int)(sizeof KINDS / sizeof KINDS[0]); ++j)
        if (memcmp(&f, KINDS[j].f, sizeof f) == 0) return j; /* ints: no padding */
    return -1;
}

static LaneKind *kind_of(QuadFeatures f)
{
    const int j = kind_index(f);
    return j >= 0 ? KINDS[j].fly : NULL;
}

/* Each lane's QUAD_STOP_* code after a step, quad_lane_stop_code's, into code[] (zero
 * beforehand); returns whether any lane has a code. A sum of finite values is finite unless
 * it overflows, and a sum with a NaN or an infinity is not: without a tilt or box to compare,
 * the sum's adds tell every lane of a block finite in the common case, and
 * quad_lane_stop_code decides otherwise. */
static int lanes_check(const QuadLaneLimits *restrict lim, double (*restrict x)[QUAD_LANES],
                       double *restrict code)
{
    const int limited = lim->cos_tilt > -HUGE_VAL || lim->low[0] > -HUGE_VAL ||
                        lim->low[1] > -HUGE_VAL || lim->low[2] > -HUGE_VAL ||
                        lim->high[0] < HUGE_VAL || lim->high[1] < HUGE_VAL ||
                        lim->high[2] < HUGE_VAL;
    double sum[QUAD_LANES], zero = 0.0, any = 0.0;
    int k, l;
    if (!limited) {
        /* From zero, not from row 0: that copy became 16-byte moves which the first 32-byte
         * add read back through the store buffer, stalling every step. */
        for (l = 0; l < QUAD_LANES; ++l) sum[l] = 0.0;
        for (k = 0; k < QUAD_NX; ++k)
            for (l = 0; l < QUAD_LANES; ++l) sum[l] += x[k][l];
        for (l = 0; l < QUAD_LANES; ++l) zero += sum[l] - sum[l]; /* NaN if any lane's is */
        if (zero == 0.0) return 0; /* the common case */
    }
    for (l = 0; l < QUAD_LANES; ++l) {
        double xl[QUAD_NX];
        quad_lane_get(x, l, xl);
        code[l] = quad_lane_stop_code(lim, xl);
    }
    for (l = 0; l < QUAD_LANES; ++l) any += code[l];
    return any != 0.0;
}

int LANES_NAME(QUAD_LANES_ISA)(const QuadLaneInputs *restrict in, QuadFormulation form,
                               QuadFeatures f, long n, double h,
                               const QuadLaneLimits *restrict limits,
                               double (*restrict x)[QUAD_LANES],
                               double (*restrict trial)[QUAD_LANES], long *restrict stop)
{
    LaneKind *fly = kind_of(f);
    const int nx = phys_integrated_states(f);
    double code[QUAD_LANES] = {0.0};
    QuadLaneState kept QUAD_LANE_ALIGNED; /* the held lanes' state, without a trial */
    double (*keep)[QUAD_LANES] = trial != NULL ? trial : kept;
    int k, l, held = 0, kept_all, stopped = 0;
    if (fly == NULL) return quad_lanes_one_by_one(in, form, f, n, h, limits, x, trial, stop);
    for (l = 0; l < QUAD_LANES; ++l) held |= stop[l] != QUAD_STOP_NONE;
    /* The rows the step changes: those RK4 integrates (the rotors are set by
     * quad_lane_command). A loop, not memcpy: vector moves, not rep movs. */
    kept_all = trial != NULL || held;
    if (kept_all)
        for (k = 0; k < nx; ++k)
            for (l = 0; l < QUAD_LANES; ++l) keep[k][l] = x[k][l];
    fly(in, form, n, h, x);
    if (!lanes_check(limits, x, code) && !held) return 0; /* the common case */
    /* Lanes that stopped before, or whose step is not finite, keep the state they had (when
     * it was kept): the rare case, lane by lane. */
    for (l = 0; l < QUAD_LANES; ++l) {
        long why = (long)code[l];
        if (stop[l] == QUAD_STOP_NONE) {
            stop[l] = why;
            stopped += why != QUAD_STOP_NONE;
        } else {
            why = QUAD_STOP_NOT_FINITE; /* not to be advanced */
        }
        if (why == QUAD_STOP_NOT_FINITE && kept_all)
            for (k = 0; k < nx; ++k) x[k][l] = keep[k][l];
    }
    return stopped;
}

int OUTPUTS_NAME(QUAD_LANES_ISA)(const QuadLaneInputs *in, QuadFormulation form, QuadFeatures f,
                                 double (*x)[QUAD_LANES], double eta[3][QUAD_LANES], int drive,
                                 double out[QUAD_NOUT][QUAD_LANES])
{
    const int kind = kind_index(f);
    if (kind < 0) return 0;
    /* The state's outputs need only the formulation. */
    if (form == QUAD_HYBRID_FRAME)
        lanes_state_outputs(QUAD_HYBRID_FRAME, x, eta, out);
    else
        lanes_state_outputs(QUAD_BODY_FRAME, x, eta, out);
    if (drive) KINDS[kind].drive(in, form, x, out);
    return 1;
}
