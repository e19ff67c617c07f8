/*
 * The Euler angles of a lane block, from its quaternion rows (QuadLaneEuler): compiled once per
 * instruction set, as the lane loops are (quad_lanes.c), and in a file of their own, so that
 * an edit here cannot move the RK4 loop in memory (whose placement alone can change its
 * speed by a quarter: docs/batch-and-gym.md). With AVX2 and FMA, quad_lanes_euler_x86.h's
 * intrinsics; otherwise loops over the lanes, which the compiler vectorises.
 */
#include "quad_lanes.h"

#ifndef QUAD_LANES_ISA
#define QUAD_LANES_ISA baseline
#endif
#define EULER_NAME2(isa) quad_lanes_euler_##isa
#define EULER_NAME(isa) EULER_NAME2(isa)

#if defined(__AVX2__) && defined(__FMA__)
#include "quad_lanes_euler_x86.h"

void EULER_NAME(QUAD_LANES_ISA)(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                               int float32)
{
    if (float32)
        x86_euler_float32(quat, eta);
    else
        x86_euler_bits(quat, eta);
}
#else /* the loops below, which GCC vectorises */
/* The rare lanes whose rounding test did not decide, through qm_atan2 on the same arguments:
 * out of line, one copy for the three angles, which keeps the hot code small (in line, three
 * copies of qm_atan2 made the Euler angles' function 10 kB; without them it is 6.5 kB). */
#if defined(__GNUC__)
__attribute__((noinline, cold))
#endif
static void lanes_atan2_exact(const double *restrict y, const double *restrict x,
                              const int *restrict decided, double *restrict angle)
{
    int l;
    for (l = 0; l < QUAD_LANES; ++l)
        if (!decided[l]) angle[l] = qm_atan2(y[l], x[l]);
}

/* One atan2 of every lane, qm_atan2's bits: qm_atan2_try in loops over the lanes, which
 * vectorise, the table's look-up a loop of its own (a gather, which GCC does not vectorise
 * beside the selects); then lanes_atan2_exact where its rounding test did not decide (some
 * 1 in 400). */
PHYS_INLINE void lanes_atan2(const double *restrict y, const double *restrict x,
                             double *restrict angle)
{
    double k[QUAD_LANES], atan_hi[QUAD_LANES], atan_lo[QUAD_LANES];
    int decided[QUAD_LANES], l, all = 1;
    for (l = 0; l < QUAD_LANES; ++l) k[l] = qm_atan2_try_point(y[l], x[l]);
    for (l = 0; l < QUAD_LANES; ++l) {
        atan_hi[l] = QM_ATAN[(int)k[l]][0];
        atan_lo[l] = QM_ATAN[(int)k[l]][1];
    }
    for (l = 0; l < QUAD_LANES; ++l)
        decided[l] = qm_atan2_try_at(y[l], x[l], k[l], atan_hi[l], atan_lo[l], &angle[l]);
    for (l = 0; l < QUAD_LANES; ++l) all &= decided[l];
    if (!all) lanes_atan2_exact(y, x, decided, angle);
}

/* The Euler angles of every lane: phys_euler_try's parts in loops over the lanes, the
 * arguments (phys_euler_arguments', which phys_euler_from_quat's exact routine takes too, so
 * an angle is its bits either way), each angle's atan2, and phys_euler_of. */
void EULER_NAME(QUAD_LANES_ISA)(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                               int float32)
{
    double y_arg[3][QUAD_LANES], x_arg[3][QUAD_LANES], angle[3][QUAD_LANES];
    int locked[QUAD_LANES], j, l;
    (void)float32; /* the bits themselves */
    for (l = 0; l < QUAD_LANES; ++l) {
        const double q[4] = {quat[0][l], quat[1][l], quat[2][l], quat[3][l]};
        double y[3], xa[3];
        locked[l] = phys_euler_arguments(q, y, xa);
        for (j = 0; j < 3; ++j) {
            y_arg[j][l] = y[j];
            x_arg[j][l] = xa[j];
        }
    }
    /* Written out: in a loop over the angles, GCC 12 vectorised none of the loops inside. */
    lanes_atan2(y_arg[0], x_arg[0], angle[0]);
    lanes_atan2(y_arg[1], x_arg[1], angle[1]);
    lanes_atan2(y_arg[2], x_arg[2], angle[2]);
    for (l = 0; l < QUAD_LANES; ++l) {
        const double a[3] = {angle[0][l], angle[1][l], angle[2][l]};
        QuadEuler e;
        phys_euler_of(a, locked[l], &e);
        eta[0][l] = e.phi;
        eta[1][l] = e.theta;
        eta[2][l] = e.psi;
    }
}
#endif
