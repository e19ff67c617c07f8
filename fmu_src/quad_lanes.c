/*
 * The lane loops: quad_physics.h's RK4 step inside a loop over the lanes of a block, which
 * the compiler vectorises (one lane per vector element). build_fmu.py compiles this file
 * once per instruction set, naming the function by QUAD_LANES_ISA (baseline, avx2, avx512);
 * quad_batch.c picks one at run time. Every build keeps -ffp-contract=off, so each lane's
 * arithmetic is the scalar core's, operation for operation, whatever the vector width.
 */
#include <string.h>

#include "quad_lanes.h"

#ifndef QUAD_LANES_ISA
#define QUAD_LANES_ISA baseline
#endif
#define LANES_NAME2(isa) quad_lanes_step_##isa
#define LANES_NAME(isa) LANES_NAME2(isa)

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

/* The paper's model (the default parameter set), one copy per formulation. */
static void paper_body(const QuadLaneInputs *restrict in, long n, double h,
                       double (*restrict x)[QUAD_LANES])
{
    long k;
    for (k = 0; k < n; ++k) lanes_rk4(in, QUAD_BODY_FRAME, PHYS_PAPER, h, x);
}

static void paper_hybrid(const QuadLaneInputs *restrict in, long n, double h,
                         double (*restrict x)[QUAD_LANES])
{
    long k;
    for (k = 0; k < n; ++k) lanes_rk4(in, QUAD_HYBRID_FRAME, PHYS_PAPER, h, x);
}

/* Any extension: the same lane loop with the features known only at run time, then what
 * follows each sub-step lane by lane (the motors' limits, the ground contact: branches that
 * differ between lanes). */
static void extended(const QuadLaneInputs *restrict in, QuadFormulation form, QuadFeatures f,
                     long n, double h, double (*restrict x)[QUAD_LANES])
{
    long k;
    int l;
    for (k = 0; k < n; ++k) {
        lanes_rk4(in, form, f, h, x);
        for (l = 0; l < QUAD_LANES; ++l) {
            QuadLane v;
            quad_lane_load(in, x, l, f, &v);
            phys_after_substep(&v.p, form, f, &v.c, v.x);
            quad_lane_put(x, l, v.x);
        }
    }
}

static int is_paper(QuadFeatures f)
{
    return memcmp(&f, &PHYS_PAPER, sizeof f) == 0; /* ints only: no padding */
}

static void integrate(const QuadLaneInputs *restrict in, QuadFormulation form, QuadFeatures f,
                      long n, double h, double (*restrict x)[QUAD_LANES])
{
    int l;
    for (l = 0; l < QUAD_LANES; ++l) {
        QuadControls c;
        double xl[QUAD_NX];
        quad_lane_controls(in, l, f, &c);
        quad_lane_get(x, l, xl);
        phys_set_rotors(f, &c, xl);
        quad_lane_put(x, l, xl);
    }
    if (!is_paper(f))
        extended(in, form, f, n, h, x);
    else if (form == QUAD_HYBRID_FRAME)
        paper_hybrid(in, n, h, x);
    else
        paper_body(in, n, h, x);
}

void LANES_NAME(QUAD_LANES_ISA)(const QuadLaneInputs *restrict in, QuadFormulation form,
                                QuadFeatures f, long n, double h,
                                const QuadLaneLimits *restrict limits,
                                double (*restrict x)[QUAD_LANES],
                                double (*restrict trial)[QUAD_LANES],
                                long *restrict stop)
{
    double code[QUAD_LANES];
    int k, l;
    for (k = 0; k < QUAD_NX; ++k) /* a loop, not memcpy: vector moves, not rep movs */
        for (l = 0; l < QUAD_LANES; ++l) trial[k][l] = x[k][l];
    integrate(in, form, f, n, h, x);
    for (l = 0; l < QUAD_LANES; ++l) {
        double xl[QUAD_NX];
        quad_lane_get(x, l, xl);
        code[l] = quad_lane_stop_code(limits, xl);
    }
    /* Lanes that stopped before, or whose step is not finite, keep the state they had: the
     * rare case, lane by lane. */
    for (l = 0; l < QUAD_LANES; ++l) {
        long why = (long)code[l];
        if (stop[l] == QUAD_STOP_NONE) stop[l] = why;
        else why = QUAD_STOP_NOT_FINITE; /* not to be advanced */
        if (why == QUAD_STOP_NOT_FINITE)
            for (k = 0; k < QUAD_NX; ++k) x[k][l] = trial[k][l];
    }
}
