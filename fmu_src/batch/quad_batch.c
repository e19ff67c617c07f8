/*
 * Many flights at once over the model core, without FMI and without a Python call per step:
 * the native batch path of quadfmu.batch (loaded through ctypes). Vehicles fly in lane blocks
 * of QUAD_LANES (quad_lanes.h) through the physics of quad_physics.h, the FMU's own source, with
 * the FMU's sub-steps; with the same inputs the outputs are the FMU's bit for bit.
 *
 * A block's lanes share their QuadFeatures (which extensions the step evaluates), so vehicles
 * are flown in the order of quad_batch_keys: vehicles of one key fill a block together.
 *
 * Inputs are checked by the Python layer; this code only computes. It allocates nothing,
 * keeps no global state and may be called from several threads on disjoint vehicles.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "quad_lanes.h"
#include "quad_scalar.h"

#if defined(_WIN32)
#define QUAD_BATCH_EXPORT __declspec(dllexport)
#elif defined(__GNUC__)
#define QUAD_BATCH_EXPORT __attribute__((visibility("default")))
#else
#define QUAD_BATCH_EXPORT
#endif

/* One input row: the four inputs of the vehicle's input_mode (rotor speeds [rpm] or
 * throttles [1]), wind_E [m/s], F_E [N], M_B [N m]. */
enum { IN_N1 = 0, IN_WIND = 4, IN_F = 7, IN_M = 10, QUAD_NIN = 13 };

/* quad_batch_keys' and quad_batch_run's `shared`: which of params, initial and inputs hold one
 * row (one schedule of rows) for every vehicle rather than one per vehicle. */
enum { QUAD_SHARED_PARAMS = 1, QUAD_SHARED_INITIAL = 2, QUAD_SHARED_INPUTS = 4 };

/* Doubles from one vehicle's rows to the next's: `size`, or 0 when `flag` says they are
 * shared. */
static long stride_of(int shared, int flag, long size)
{
    return shared & flag ? 0 : size;
}

/* The limits array: the tilt (angle of Z_B from Z_E) [rad] and the box [m] a vehicle must
 * stay within; a vehicle stops at the first step that ends outside. */
enum { LIM_TILT = 0, LIM_LOW = 1, LIM_HIGH = 4, QUAD_NLIM = 7 };

/* Number of doubles per vehicle in the `params`, `initial`, output and input rows; returns
 * the number of states. */
QUAD_BATCH_EXPORT int quad_batch_layout(int *n_params, int *n_initial, int *n_outputs,
                                        int *n_inputs)
{
    *n_params = QUAD_NUM_PARAMS;
    *n_initial = QUAD_NUM_POSE;
    *n_outputs = QUAD_NOUT;
    *n_inputs = QUAD_NIN;
    return QUAD_NX;
}

/* ---- the dispatcher ------------------------------------------------------------------ */

/* The steppers of this build, the scalar one first, then the lane steppers narrowest first;
 * quadfmu.batch takes the widest the CPU runs unless told otherwise, and reports which. */
static const struct {
    const char *name;
    QuadLaneStepper *step;
    QuadLaneEuler *euler;
    QuadLaneOutputs *outputs;
} ISAS[] = {
    {"scalar (one vehicle at a time)", quad_lanes_one_by_one, quad_lanes_euler_one_by_one,
     quad_lanes_outputs_one_by_one},
#if defined(QUAD_LANES_X86)
    {"baseline (x86-64, SSE2)", quad_lanes_step_baseline, quad_lanes_euler_baseline,
     quad_lanes_outputs_baseline},
    {"avx2 (x86-64-v3)", quad_lanes_step_avx2, quad_lanes_euler_avx2, quad_lanes_outputs_avx2},
    {"avx512 (x86-64-v4)", quad_lanes_step_avx512, quad_lanes_euler_avx512,
     quad_lanes_outputs_avx512},
#elif defined(__aarch64__) || defined(_M_ARM64)
    {"baseline (arm64, NEON)", quad_lanes_step_baseline, quad_lanes_euler_baseline,
     quad_lanes_outputs_baseline},
#else
    {"baseline", quad_lanes_step_baseline, quad_lanes_euler_baseline,
     quad_lanes_outputs_baseline},
#endif
};

enum { N_ISAS = (int)(sizeof ISAS / sizeof ISAS[0]) };

/* Stepper i of ISAS, or NULL: for quad_gym.c (not exported). */
QuadLaneStepper *quad_batch_stepper(int i)
{
    return i >= 0 && i < N_ISAS ? ISAS[i].step : NULL;
}

QUAD_BATCH_EXPORT int quad_batch_isa_count(void)
{
    return N_ISAS;
}

QUAD_BATCH_EXPORT const char *quad_batch_isa_name(int i)
{
    return i >= 0 && i < N_ISAS ? ISAS[i].name : "";
}

/* 1 if this CPU (and its operating system) runs integrator i. */
QUAD_BATCH_EXPORT int quad_batch_isa_supported(int i)
{
    if (i < 0 || i >= N_ISAS) return 0;
#if defined(QUAD_LANES_X86) && defined(__GNUC__)
    __builtin_cpu_init();
    if (i == 2) return __builtin_cpu_supports("x86-64-v3") != 0;
    if (i == 3) return __builtin_cpu_supports("x86-64-v4") != 0;
#endif
    return i <= 1;
}

/* ---- a vehicle's inputs -------------------------------------------------------------- */

static void params_from_row(const double *pv, QuadParams *par)
{
#define FROM_REAL(name) par->name = pv[QP_##name];
#define FROM_INTEGER(name) par->name = (int)pv[QP_##name];
    QUAD_PARAMS_FIELDS(FROM_REAL, FROM_INTEGER)
#undef FROM_REAL
#undef FROM_INTEGER
}

/* Controls of an input row: rotor speeds through the mixer, then the disturbances, as the
 * FMU sets them from its inputs. */
static void controls_of_row(const QuadParams *par, const double *row, QuadControls *c)
{
    phys_controls(par, &row[IN_N1], c);
    phys_set_disturbances(c, &row[IN_WIND], &row[IN_F], &row[IN_M]);
}

/* The features a vehicle flies with over all its input rows: a force or torque in any row
 * sets `disturbed` for the whole flight (with zero disturbances that branch adds exact zeros). */
static QuadFeatures vehicle_features(const QuadParams *par, const double *rows, long n_rows)
{
    QuadControls c;
    QuadFeatures f;
    long k;
    int any = 0;
    for (k = 0; k < n_rows; ++k) {
        controls_of_row(par, rows + (long)QUAD_NIN * k, &c);
        any |= c.disturbed;
    }
    c.disturbed = any;
    f = phys_features(par, &c);
    return f;
}

/* A key per vehicle: vehicles of equal keys may share a block. The formulation and every
 * QuadFeatures flag (all ints 0 or 1), one bit each. */
QUAD_BATCH_EXPORT void quad_batch_keys(long n, const double *params, const int *formulation,
                                       const double *inputs, long n_rows, int shared, long *keys)
{
    enum { N_FLAGS = (int)(sizeof(QuadFeatures) / sizeof(int)) };
    const int same = (shared & QUAD_SHARED_PARAMS) && (shared & QUAD_SHARED_INPUTS);
    const long par_stride = stride_of(shared, QUAD_SHARED_PARAMS, QUAD_NUM_PARAMS);
    const long in_stride = stride_of(shared, QUAD_SHARED_INPUTS, (long)QUAD_NIN * n_rows);
    long i, flags_key = 0;
    for (i = 0; i < n; ++i) {
        if (i == 0 || !same) { /* the same features for every vehicle when both are shared */
            QuadParams par;
            QuadFeatures f;
            int flags[N_FLAGS], j;
            params_from_row(params + par_stride * i, &par);
            f = vehicle_features(&par, inputs + in_stride * i, n_rows);
            memcpy(flags, &f, sizeof f);
            flags_key = 0;
            for (j = 0; j < N_FLAGS; ++j) flags_key |= (long)(flags[j] != 0) << (j + 1);
        }
        keys[i] = flags_key | (formulation[i] == QUAD_HYBRID_FRAME);
    }
}

/* What a recorded output is computed from (record_selected): the state's rows alone (X Y Z,
 * p q r), the Euler angles, phys_state_outputs (the others up to qz), phys_drive_outputs (the
 * rest: the controls, the pack and the specific force). */
enum { NEEDS_EULER = 1, NEEDS_STATE = 2, NEEDS_DRIVE = 4 };

#define OUT_INDEX(field) ((int)(offsetof(QuadOutputs, field) / sizeof(double)))

static int needs_of(int output)
{
    if (output > OUT_INDEX(qz)) return NEEDS_DRIVE;
    if (output >= OUT_INDEX(phi) && output <= OUT_INDEX(psi)) return NEEDS_EULER;
    if (output <= OUT_INDEX(Z) || (output >= OUT_INDEX(p) && output <= OUT_INDEX(r))) return 0;
    return NEEDS_STATE;
}

/* ---- flying a block ------------------------------------------------------------------ */

/* What every block of a call shares. */
typedef struct {
    long n_steps, n_rows, hold, record_every, n_records, substeps;
    double h; /* sub-step [s] */
    const double *params, *initial, *inputs;
    long par_stride, init_stride, in_stride; /* doubles from one vehicle's rows to the next's */
    const int *formulation;
    void *records; /* n_records rows of the outputs `recorded` per vehicle, double or float */
    const int *recorded; /* QuadOutputs indices, n_recorded of them */
    int n_recorded, record_float32;
    int record_needs; /* NEEDS_*: what the recorded outputs are computed from */
    int kept_rows;    /* the state's rows a kept record needs: 0 .. kept_rows - 1 */
    double *final;
    long *stop_step;
    int *stop_reason;
    QuadLaneLimits lim;
    QuadLaneStepper *step;
    QuadLaneEuler *euler;
    QuadLaneOutputs *outputs;
} Batch;

/* Vehicle v's parameter row, pose and first input row. */
static const double *params_of(const Batch *B, long v)
{
    return B->params + B->par_stride * v;
}

static const double *pose_of(const Batch *B, long v)
{
    return B->initial + B->init_stride * v;
}

static const double *inputs_of(const Batch *B, long v)
{
    return B->inputs + B->in_stride * v;
}

/* How many records wait in a block (RecordsLater) before their outputs are computed and
 * stored. Taken one record at a time, between two steps, the outputs' loops and the RK4 loop
 * evicted each other's code and data from the caches: recording the pose cost 2.55x the
 * unrecorded run, taken 16 records at a time 1.97x; 8 gave less, 32 no more. */
enum { RECORDS_LATER = 16 };

/* The states of the records still to be computed and stored, and the first record they are
 * (they are consecutive). They are all taken under the block's controls of now: a block's
 * kept records are recorded before its controls change (set_row). */
typedef struct {
    double x[RECORDS_LATER][QUAD_NX][QUAD_LANES] QUAD_LANE_ALIGNED;
    long first;
    int n;
} RecordsLater;

/* One block: up to QUAD_LANES vehicles of one key; lanes past `used` repeat the first
 * vehicle, are flown, and are never written out. */
typedef struct {
    long vehicle[QUAD_LANES];
    int used;
    QuadFormulation form;
    QuadFeatures f;
    QuadParams par[QUAD_LANES];
    QuadControls c[QUAD_LANES];
    QuadLaneInputs in;
    QuadLaneState x QUAD_LANE_ALIGNED;
    long stop[QUAD_LANES]; /* QUAD_STOP_*: 0 while the lane flies */
    int own_features;      /* every used lane's controls have the block's features f */
    RecordsLater later;    /* the records still to be computed and stored */
} Block;

static long row_of(long k, long hold, long n_rows)
{
    const long row = hold > 0 ? k / hold : 0;
    return row < n_rows ? row : n_rows - 1;
}

/* Whether every used lane's features, its parameters' and its controls', are the block's:
 * then the lane loops' outputs (which take the block's) are the lanes' own. A lane without
 * a force in this row in a block that has one in some row has not. */
static int own_features(const Block *b)
{
    int l, same = 1;
    for (l = 0; l < b->used; ++l) {
        const QuadFeatures f = phys_features(&b->par[l], &b->c[l]);
        same &= memcmp(&f, &b->f, sizeof f) == 0; /* ints: no padding */
    }
    return same;
}

static void set_row(const Batch *B, Block *b, long row)
{
    int l;
    for (l = 0; l < QUAD_LANES; ++l) {
        const double *rv = inputs_of(B, b->vehicle[l]) + (long)QUAD_NIN * row;
        controls_of_row(&b->par[l], rv, &b->c[l]);
        quad_lane_command(&b->in, b->x, l, b->f, &b->c[l]);
    }
    b->own_features = own_features(b);
}

/* The outputs of every used lane, each into its vehicle's row of `base` (rows of `stride`
 * doubles from the vehicle's first, plus `offset`). */
static void record(Block *b, double *base, long stride, long offset)
{
    int l, j;
    for (l = 0; l < b->used; ++l) {
        QuadOutputs o;
        double xl[QUAD_NX], *dst = base + stride * b->vehicle[l] + offset;
        const double *src = &o.X;
        quad_lane_get(b->x, l, xl);
        phys_outputs(&b->par[l], b->form, xl, &b->c[l], &o);
        /* QuadOutputs is a struct of doubles only: copy it field by field into the row. */
        for (j = 0; j < QUAD_NOUT; ++j) dst[j] = src[j];
    }
}

/* The outputs of every used lane that the record needs (B->record_needs) into rows
 * out[k][lane] of QuadOutputs index k: through the lane stepper's loops (B->outputs) where
 * the lanes have the block's features, else lane by lane (phys_state_outputs,
 * phys_drive_outputs). */
static void block_outputs(const Batch *B, const Block *b, double (*x)[QUAD_LANES],
                          double eta[3][QUAD_LANES], double out[QUAD_NOUT][QUAD_LANES])
{
    const int drive = (B->record_needs & NEEDS_DRIVE) != 0;
    const int laned = b->own_features &&
                      B->outputs(&b->in, b->form, b->f, x, eta, drive, out);
    int l, j;
    for (l = 0; l < b->used; ++l) {
        QuadOutputs o;
        const double *src = &o.X;
        double xl[QUAD_NX];
        if (laned) break;
        quad_lane_get(x, l, xl);
        {
            QuadEuler e;
            e.phi = eta[0][l];
            e.theta = eta[1][l];
            e.psi = eta[2][l];
            phys_state_outputs(b->form, xl, &e, &o);
        }
        if (drive) phys_drive_outputs(&b->par[l], b->form, xl, &b->c[l], &o);
        for (j = 0; j < (drive ? QUAD_NOUT : OUT_INDEX(qz) + 1); ++j) out[j][l] = src[j];
    }
}

/* Where the record's output k is, as a row over the lanes of state x: X Y Z and p q r are
 * the state's rows as phys_state_outputs copies them, phi theta psi eta's, the others out's. */
static const double *output_row(const Batch *B, double (*x)[QUAD_LANES], int k,
                                double eta[3][QUAD_LANES], double out[QUAD_NOUT][QUAD_LANES])
{
    if (B->record_needs & (NEEDS_STATE | NEEDS_DRIVE)) return out[k];
    if (k <= OUT_INDEX(Z)) return x[QUAD_X + k];
    if (k >= OUT_INDEX(p) && k <= OUT_INDEX(r)) return x[QUAD_P + k - OUT_INDEX(p)];
    return eta[k - OUT_INDEX(phi)];
}

/* Each lane's values row[j][l], j < n, into its record at records + dst[l] (n values in a
 * row), as doubles or as floats: two lanes and two outputs at a time on x86-64 (a 2 x 2
 * transpose in SSE2, which every x86-64 has), where one value at a time took a load of its
 * row, a load, a store and the loop's count for every value, 1.2x the unrecorded run to
 * record X Y Z alone. */
static void store_doubles(const double *const *row, int n, int used, double *records,
                          const long *dst)
{
    int l = 0, j;
#if defined(__SSE2__)
    for (; l + 1 < used; l += 2) {
        double *a = records + dst[l], *b = records + dst[l + 1];
        for (j = 0; j + 1 < n; j += 2) {
            const __m128d u = _mm_loadu_pd(&row[j][l]), v = _mm_loadu_pd(&row[j + 1][l]);
            _mm_storeu_pd(a + j, _mm_unpacklo_pd(u, v));
            _mm_storeu_pd(b + j, _mm_unpackhi_pd(u, v));
        }
        if (j < n) {
            a[j] = row[j][l];
            b[j] = row[j][l + 1];
        }
    }
#endif
    for (; l < used; ++l)
        for (j = 0; j < n; ++j) records[dst[l] + j] = row[j][l];
}

static void store_floats(const double *const *row, int n, int used, float *records,
                         const long *dst)
{
    int l = 0, j;
#if defined(__SSE2__)
    for (; l + 1 < used; l += 2) {
        float *a = records + dst[l], *b = records + dst[l + 1];
        for (j = 0; j + 1 < n; j += 2) {
            const __m128d u = _mm_loadu_pd(&row[j][l]), v = _mm_loadu_pd(&row[j + 1][l]);
            _mm_storel_pi((__m64 *)(void *)(a + j), _mm_cvtpd_ps(_mm_unpacklo_pd(u, v)));
            _mm_storel_pi((__m64 *)(void *)(b + j), _mm_cvtpd_ps(_mm_unpackhi_pd(u, v)));
        }
        if (j < n) {
            a[j] = (float)row[j][l];
            b[j] = (float)row[j][l + 1];
        }
    }
#endif
    for (; l < used; ++l)
        for (j = 0; j < n; ++j) records[dst[l] + j] = (float)row[j][l];
}

/* Record `at` of every used lane, from its state x and Euler angles eta: the outputs
 * B->recorded, in their order, into the vehicle's row of B->records, as doubles or floats.
 * Only what they need is computed, in loops over the block's lanes: the state's other
 * outputs (the velocities, the quaternion's sign) and the controls' and the pack's only when
 * one of theirs is. Then each lane's values are stored into its row, strided by the outputs'
 * count. */
static void record_state(const Batch *B, const Block *b, double (*x)[QUAD_LANES],
                         double eta[3][QUAD_LANES], long at)
{
    double out[QUAD_NOUT][QUAD_LANES] QUAD_LANE_ALIGNED;
    const double *row[QUAD_NOUT];
    long dst[QUAD_LANES];
    const int n = B->n_recorded;
    int l, j;
    if (B->record_needs & (NEEDS_STATE | NEEDS_DRIVE)) block_outputs(B, b, x, eta, out);
    for (j = 0; j < n; ++j) row[j] = output_row(B, x, B->recorded[j], eta, out);
    for (l = 0; l < b->used; ++l) dst[l] = (long)n * (B->n_records * b->vehicle[l] + at);
    if (B->record_float32)
        store_floats(row, n, b->used, (float *)B->records, dst);
    else
        store_doubles(row, n, b->used, (double *)B->records, dst);
}

/* The records kept in b->later: the Euler angles of all of them first (the lane stepper's
 * quad_lanes_euler, record after record) when one is asked for, then each record. */
static void record_kept(const Batch *B, Block *b)
{
    double eta[RECORDS_LATER][3][QUAD_LANES] QUAD_LANE_ALIGNED;
    int i;
    if (B->record_needs & NEEDS_EULER)
        for (i = 0; i < b->later.n; ++i)
            B->euler((const double (*)[QUAD_LANES])&b->later.x[i][QUAD_QW], eta[i],
                     B->record_float32);
    else
        memset(eta, 0, sizeof eta); /* not recorded, but passed through the state's outputs */
    for (i = 0; i < b->later.n; ++i)
        record_state(B, b, b->later.x[i], eta[i], b->later.first + i);
    b->later.n = 0;
}

/* Record `at` of every used lane: its state kept in b->later, recorded with the others kept
 * when there are RECORDS_LATER of them or the block's controls are to change; at once where
 * the record is of the state's rows alone (X Y Z, p q r), which nothing is computed from. */
static void record_selected(const Batch *B, Block *b, long at)
{
    int k, l;
    if (B->record_needs == 0) {
        double eta[3][QUAD_LANES] QUAD_LANE_ALIGNED = {{0.0}}; /* not recorded */
        record_state(B, b, b->x, eta, at);
        return;
    }
    for (k = 0; k < B->kept_rows; ++k)
        for (l = 0; l < QUAD_LANES; ++l) b->later.x[b->later.n][k][l] = b->x[k][l];
    if (b->later.n == 0) b->later.first = at;
    if (++b->later.n == RECORDS_LATER) record_kept(B, b);
}

/* Reports the lanes that stopped in step k; returns the number still flying. */
static int report_stops(const Batch *B, const Block *b, const long before[QUAD_LANES], long k)
{
    int l, flying = 0;
    for (l = 0; l < b->used; ++l) {
        if (b->stop[l] != QUAD_STOP_NONE && before[l] == QUAD_STOP_NONE) {
            B->stop_step[b->vehicle[l]] = k;
            B->stop_reason[b->vehicle[l]] = (int)b->stop[l];
        }
        flying += b->stop[l] == QUAD_STOP_NONE;
    }
    return flying;
}

/* Vehicle v at its start: its parameters, the controls of its first input row, and its
 * state. */
static void start_vehicle(const Batch *B, long v, QuadFormulation form, QuadParams *par,
                          QuadControls *c, double xl[QUAD_NX])
{
    const double *iv = pose_of(B, v);
    const double xi[3] = {iv[QPOSE_X], iv[QPOSE_Y], iv[QPOSE_Z]};
    const double xi_dot[3] = {iv[QPOSE_Xdot], iv[QPOSE_Ydot], iv[QPOSE_Zdot]};
    const double omega_B[3] = {iv[QPOSE_p], iv[QPOSE_q], iv[QPOSE_r]};
    QuadEuler eta;
    params_from_row(params_of(B, v), par);
    eta.phi = iv[QPOSE_phi]; eta.theta = iv[QPOSE_theta]; eta.psi = iv[QPOSE_psi];
    controls_of_row(par, inputs_of(B, v), c);
    phys_state_from_pose(par, form, xi, &eta, xi_dot, omega_B, c, xl);
}

/* Lane l's vehicle after steps 0 .. k-1, flown again from its start one vehicle at a time
 * (which the lanes equal bit for bit): the state a lane whose step k was not finite goes back
 * to. Rare, so the steppers keep no copy of every block before every step for it. */
static void refly(const Batch *B, const Block *b, int l, long k, double xl[QUAD_NX])
{
    const long v = b->vehicle[l];
    QuadParams par;
    QuadInverses inv;
    QuadControls c;
    long j, row = 0;
    start_vehicle(B, v, b->form, &par, &c, xl);
    phys_inverses(&par, &inv);
    for (j = 0; j < k; ++j) {
        const long want = row_of(j, B->hold, B->n_rows);
        if (want != row)
            controls_of_row(&par, inputs_of(B, v) + (long)QUAD_NIN * (row = want), &c);
        phys_substeps(&par, &inv, b->form, b->f, &c, xl, B->substeps, B->h);
    }
}

static void fly_block(const Batch *B, Block *b)
{
    /* Counters, not k / hold and k % record_every: a division a step costs as much as a
     * tenth of the step of a block. */
    long k, row = 0, next_row = B->hold > 0 ? B->hold : B->n_steps, to_record = B->record_every;
    int l, flying = b->used;

    for (l = 0; l < QUAD_LANES; ++l) {
        const long v = b->vehicle[l];
        double xl[QUAD_NX];
        start_vehicle(B, v, b->form, &b->par[l], &b->c[l], xl);
        quad_lane_set_params(&b->in, l, params_of(B, v), &b->par[l]);
        quad_lane_set_controls(&b->in, l, &b->c[l]);
        quad_lane_put(b->x, l, xl);
        b->stop[l] = l < b->used ? QUAD_STOP_NONE : QUAD_STOP_UNUSED;
        if (l < b->used) {
            B->stop_step[v] = -1;
            B->stop_reason[v] = QUAD_STOP_NONE;
        }
    }
    b->own_features = own_features(b);
    b->later.n = 0;
    if (B->records != NULL) record_selected(B, b, 0);

    for (k = 0; k < B->n_steps; ++k) {
        if (k == next_row) { /* row_of(k): the next row, until the last */
            next_row += B->hold;
            if (b->later.n > 0) record_kept(B, b); /* under the controls they were taken */
            if (row + 1 < B->n_rows) set_row(B, b, ++row);
        }
        if (flying > 0) {
            long before[QUAD_LANES];
            memcpy(before, b->stop, sizeof before);
            if (B->step(&b->in, b->form, b->f, B->substeps, B->h, &B->lim, b->x, NULL,
                        b->stop) > 0) {
                flying = report_stops(B, b, before, k);
                for (l = 0; l < b->used; ++l)
                    if (b->stop[l] == QUAD_STOP_NOT_FINITE && before[l] == QUAD_STOP_NONE) {
                        double xl[QUAD_NX];
                        refly(B, b, l, k, xl);
                        quad_lane_put(b->x, l, xl);
                    }
            }
        }
        /* A record at t_k+1 shows the controls of the step that ended there, as fmpy's
         * results (and so quadfmu.simulate's) do. */
        if (B->records != NULL && --to_record == 0) {
            to_record = B->record_every;
            record_selected(B, b, (k + 1) / B->record_every);
        }
    }
    if (b->later.n > 0) record_kept(B, b);
    {
        const long last = row_of(B->n_steps > 0 ? B->n_steps - 1 : 0, B->hold, B->n_rows);
        if (last != row) set_row(B, b, last);
    }
    record(b, B->final, QUAD_NOUT, 0);
}

/* The features a block flies with: those of its key's vehicles. */
static void block_features(const Batch *B, Block *b)
{
    const long v = b->vehicle[0];
    QuadParams par;
    params_from_row(params_of(B, v), &par);
    b->form = (QuadFormulation)B->formulation[v];
    b->f = vehicle_features(&par, inputs_of(B, v), B->n_rows);
}

/*
 * Vehicles order[0 .. count) of a batch, each flown for n_steps communication steps of `step`
 * seconds with RK4 sub-steps no longer than internal_step; consecutive vehicles of equal key
 * (keys[order[j]], from quad_batch_keys) share blocks.
 *
 *   params       [n_vehicles][QUAD_NUM_PARAMS]  the QuadParams fields in the order of
 *                                       quad_parameters.h (model.toml's); integers as doubles
 *   formulation  [n_vehicles]           1 body frame (eq. 24), 2 hybrid (eq. 27)
 *   initial      [n_vehicles][QUAD_NUM_POSE]  the pose, X Y Z phi theta psi Xdot Ydot Zdot
 *                                       p q r (quad_parameters.h)
 *   inputs       [n_vehicles][n_rows][QUAD_NIN]  rpm, wind_E, F_E, M_B; row k holds on steps
 *                                       k*hold .. (k+1)*hold - 1, the last to the end
 *   shared       QUAD_SHARED_*: params, initial or inputs of one vehicle's size, for all
 *   limits       [QUAD_NLIM]            tilt [rad] (>= pi: none), box low XYZ, high XYZ [m]
 *   recorded     [n_recorded]          the outputs to record: indices into QuadOutputs
 *   records      [n_vehicles][n_records][n_recorded] doubles, or floats if record_float32,
 *                or NULL; n_records = n_steps / record_every + 1 (step 0 and every
 *                record_every-th step)
 *   final        [n_vehicles][QUAD_NOUT] outputs after the last step taken
 *   stop_step    [n_vehicles]           -1, or the step at which the vehicle stopped: one
 *                                       whose result was not finite (the state before it is
 *                                       kept, as the FMU refuses the step) or one that ended
 *                                       beyond a limit; later records repeat the last outputs
 *   stop_reason  [n_vehicles]           0 none, 1 not finite, 2 tilt, 3 box
 *   isa          the lane integrator (quad_batch_isa_name), one the CPU supports
 */
QUAD_BATCH_EXPORT void quad_batch_run(const long *order, const long *keys, long count,
                                      long n_steps, double step, double internal_step,
                                      const double *params, const int *formulation,
                                      const double *initial, const double *inputs, long n_rows,
                                      int shared, long hold, const double *limits,
                                      long record_every, const int *recorded, int n_recorded,
                                      int record_float32, void *records, double *final,
                                      long *stop_step, int *stop_reason, int isa)
{
    Batch B;
    Block b;
    long j = 0;

    B.n_steps = n_steps;
    B.n_rows = n_rows;
    B.hold = hold;
    B.record_every = record_every;
    B.n_records = record_every > 0 ? n_steps / record_every + 1 : 0;
    B.substeps = phys_substep_count(step, internal_step);
    B.h = step / (double)B.substeps;
    B.params = params;
    B.initial = initial;
    B.inputs = inputs;
    B.par_stride = stride_of(shared, QUAD_SHARED_PARAMS, QUAD_NUM_PARAMS);
    B.init_stride = stride_of(shared, QUAD_SHARED_INITIAL, QUAD_NUM_POSE);
    B.in_stride = stride_of(shared, QUAD_SHARED_INPUTS, (long)QUAD_NIN * n_rows);
    B.formulation = formulation;
    B.records = record_every > 0 && n_recorded > 0 ? records : NULL;
    B.recorded = recorded;
    B.n_recorded = n_recorded;
    B.record_float32 = record_float32;
    B.record_needs = 0;
    for (j = 0; j < n_recorded; ++j) B.record_needs |= needs_of(recorded[j]);
    /* The Euler angles need the quaternion, the state's other outputs and the drive's every
     * row. */
    B.kept_rows = B.record_needs & (NEEDS_STATE | NEEDS_DRIVE) ? QUAD_NX : QUAD_QZ + 1;
    B.final = final;
    B.stop_step = stop_step;
    B.stop_reason = stop_reason;
    B.lim.cos_tilt = limits[LIM_TILT] < QUAD_PI ? qm_cos(limits[LIM_TILT]) : -HUGE_VAL;
    for (j = 0; j < 3; ++j) {
        B.lim.low[j] = limits[LIM_LOW + j];
        B.lim.high[j] = limits[LIM_HIGH + j];
    }
    j = 0;
    B.step = ISAS[isa >= 0 && isa < N_ISAS ? isa : 1].step;
    B.euler = ISAS[isa >= 0 && isa < N_ISAS ? isa : 1].euler;
    B.outputs = ISAS[isa >= 0 && isa < N_ISAS ? isa : 1].outputs;

    while (j < count) {
        const long key = keys[order[j]];
        int l = 0;
        while (l < QUAD_LANES && j < count && keys[order[j]] == key) b.vehicle[l++] = order[j++];
        b.used = l;
        for (; l < QUAD_LANES; ++l) b.vehicle[l] = b.vehicle[0];
        block_features(&B, &b);
        fly_block(&B, &b);
    }
}
