/*
 * The scalar steppers of the batch library: one vehicle at a time through the FMU's own
 * sub-step loop, no lanes. quad_batch.c lists them first among the steppers of a build, and
 * the lane steppers (quad_lanes.c) fly with them the kinds of vehicle they have no vectorised
 * loop for. Compiled once, with the batch runner's flags.
 */
#include "quad_scalar.h"

/* One vehicle at a time, each through the FMU's own sub-step loop: no lanes. The yardstick
 * the lane steppers are measured against (benchmarks/run.py), and what they fly the kinds of
 * vehicle with that they have no vectorised loop for (quad_lanes.c's kind_of). */
int quad_lanes_one_by_one(const QuadLaneInputs *in, QuadFormulation form, QuadFeatures f,
                          long n, double h, const QuadLaneLimits *limits, QuadLaneState x,
                          QuadLaneState trial, long stop[QUAD_LANES])
{
    int l, stopped = 0;
    (void)trial;
    for (l = 0; l < QUAD_LANES; ++l) {
        QuadLane v;
        long why;
        if (stop[l] != QUAD_STOP_NONE) continue;
        quad_lane_load(in, x, l, f, &v);
        phys_substeps(&v.p, &v.inv, form, f, &v.c, v.x, n, h);
        why = quad_lane_stop_reason(limits, v.x);
        if (why != QUAD_STOP_NOT_FINITE) quad_lane_put(x, l, v.x);
        stop[l] = why;
        stopped += why != QUAD_STOP_NONE;
    }
    return stopped;
}

/* The Euler angles of a block one lane at a time: the scalar path's, its bits for float32
 * too. */
void quad_lanes_euler_one_by_one(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                                 int float32)
{
    int l;
    (void)float32;
    for (l = 0; l < QUAD_LANES; ++l) {
        double q[4];
        QuadEuler e;
        int k;
        for (k = 0; k < 4; ++k) q[k] = quat[k][l];
        phys_euler_from_quat(q, &e);
        eta[0][l] = e.phi;
        eta[1][l] = e.theta;
        eta[2][l] = e.psi;
    }
}

/* No vectorised outputs: quad_batch.c computes them lane by lane. */
int quad_lanes_outputs_one_by_one(const QuadLaneInputs *in, QuadFormulation form,
                                  QuadFeatures f, double (*x)[QUAD_LANES],
                                  double eta[3][QUAD_LANES], int drive,
                                  double out[QUAD_NOUT][QUAD_LANES])
{
    (void)in;
    (void)form;
    (void)f;
    (void)x;
    (void)eta;
    (void)drive;
    (void)out;
    return 0;
}
