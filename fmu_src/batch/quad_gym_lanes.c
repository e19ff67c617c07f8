/*
 * The gym env's step over the lane blocks (quad_gym.c's quad_gym_step): the actions'
 * controls, the physics through the env's stepper, then the observations and rewards, each in
 * a loop over a block's lanes. The build compiles this file once per instruction set, as it
 * does quad_lanes.c, naming the function by QUAD_LANES_ISA: a loop compiled for the baseline
 * alone ran at a quarter of the AVX2 physics' width and took a third of the step's time.
 */
#include <math.h>
#include <string.h>

#include "quad_gym_env.h"

#ifndef QUAD_LANES_ISA
#define QUAD_LANES_ISA baseline
#endif
#define BLOCKS_NAME2(isa) quad_gym_blocks_##isa
#define BLOCKS_NAME(isa) BLOCKS_NAME2(isa)

/* The controls of the actions a (clipped) of every lane, as gym_set_controls sets one
 * lane's: a loop over the lanes, writing the lane rows directly, which vectorises. So that it
 * does, nothing in it is loaded under a condition (the gust's force is read before it, the
 * env's parameters copied: the block's rows could alias them), no row is stored under one,
 * and the rotor rows (phys_set_rotors' rule) are set in a loop of their own. A lane that reset
 * on this call gets them too, in place of its start's: it is not stepped on this call (its
 * stop is set), and its next action sets them again before it is. f: the block's features. */
static void block_controls(const GymEnv *e, GymBlock *b, QuadFeatures f,
                           double a[4][QUAD_LANES])
{
    const double *c = e->cfg;
    const double no_torque[3] = {0.0, 0.0, 0.0};
    const double gust_F[3] = {c[CFG_GUST], c[CFG_GUST + 1], c[CFG_GUST + 2]};
    const QuadParams par = e->par;
    double n_cmd[4][QUAD_LANES];
    int gust[QUAD_LANES], l, k;
    for (l = 0; l < QUAD_LANES; ++l) {
        const double seconds = (double)b->t[l] * c[CFG_PHYSICS_STEPS] * c[CFG_INTERNAL_STEP];
        gust[l] = seconds >= c[CFG_GUST_START] - 1e-9 &&
                  seconds < c[CFG_GUST_START] + c[CFG_GUST_DURATION] - 1e-9;
    }
    for (l = 0; l < QUAD_LANES; ++l) {
        double input[4], F[3];
        QuadControls u;
        for (k = 0; k < 4; ++k) {
            const double ak = a[k][l] < -1.0 ? -1.0 : a[k][l] > 1.0 ? 1.0 : a[k][l];
            a[k][l] = ak;
            input[k] = c[CFG_HOVER_INPUT] * (1.0 + c[CFG_ACTION_SCALE] * ak);
        }
        for (k = 0; k < 3; ++k) F[k] = c[CFG_FORCE + k] + (gust[l] ? gust_F[k] : 0.0);
        phys_controls(&par, input, &u);
        phys_set_disturbances(&u, &c[CFG_WIND], F, no_torque);
#define TO_CTL(name, field) b->in.ctl[QC_##name][l] = u.field;
        QUAD_CONTROL_FIELDS(TO_CTL)
#undef TO_CTL
        for (k = 0; k < 4; ++k) n_cmd[k][l] = u.n_cmd[k];
    }
    if (!(f.lagging || f.motors))
        for (k = 0; k < 4; ++k)
            for (l = 0; l < QUAD_LANES; ++l) b->x[QUAD_N1 + k][l] = n_cmd[k][l];
}

/* Every lane's observation (as quad_gym.c's observe's), as rows o[entry][lane], and reward,
 * from the block's rows, in a loop over the lanes that vectorises (rows, not each lane's
 * observation: its stores are then a vector's): form is a constant where it is inlined. */
PHYS_INLINE void block_observe(const GymEnv *e, GymBlock *b, QuadFormulation form,
                               double a[4][QUAD_LANES], float o[OBS][QUAD_LANES],
                               double reward_of[QUAD_LANES])
{
    const double *c = e->cfg;
    const double target[3] = {c[CFG_TARGET], c[CFG_TARGET + 1], c[CFG_TARGET + 2]};
    const double w_p = c[CFG_W_POSITION], w_v = c[CFG_W_VELOCITY], w_w = c[CFG_W_RATE],
                 w_a = c[CFG_W_ACTION];
    int l, i;
    for (l = 0; l < QUAD_LANES; ++l) {
        double xl[QUAD_NX], R[9], xi_dot[3], v_B[3], p = 0.0, v = 0.0, w = 0.0, u = 0.0;
        quad_lane_get(b->x, l, xl);
        phys_rotation(&xl[QUAD_QW], R);
        phys_velocities(form, xl, xi_dot, v_B);
        for (i = 0; i < 3; ++i) {
            o[i][l] = (float)(xl[QUAD_X + i] - target[i]);
            o[3 + i][l] = (float)xi_dot[i];
            o[15 + i][l] = (float)xl[QUAD_P + i];
        }
        for (i = 0; i < 9; ++i) o[6 + i][l] = (float)R[i];
        for (i = 0; i < 3; ++i) {
            p += (double)o[i][l] * o[i][l];
            v += (double)o[3 + i][l] * o[3 + i][l];
            w += (double)o[15 + i][l] * o[15 + i][l];
        }
        for (i = 0; i < 4; ++i) u += a[i][l] * a[i][l];
        reward_of[l] = 1.0 - w_p * sqrt(p) - w_v * sqrt(v) - w_w * sqrt(w) - w_a * u;
    }
}

void BLOCKS_NAME(QUAD_LANES_ISA)(GymEnv *e, const float *actions, float *obs, double *rewards,
                                 unsigned char *terminated, unsigned char *truncated)
{
    const double *c = e->cfg;
    QuadFeatures f;
    QuadControls u;
    long j;
    int l, k;
    /* Every lane shares the parameters and the disturbances' presence: one QuadFeatures. */
    memset(&u, 0, sizeof u);
    u.disturbed = e->disturbed;
    f = phys_features(&e->par, &u);
    for (j = 0; j < e->n_blocks; ++j) {
        GymBlock *b = &e->block[j];
        double a[4][QUAD_LANES], reward_of[QUAD_LANES];
        float o[OBS][QUAD_LANES];
        int resets[QUAD_LANES];
        const int used = e->n - j * QUAD_LANES < QUAD_LANES ? (int)(e->n - j * QUAD_LANES)
                                                             : QUAD_LANES;
        for (l = 0; l < QUAD_LANES; ++l) {
            const long i = j * QUAD_LANES + l;
            for (k = 0; k < 4; ++k) a[k][l] = l < used ? (double)actions[4 * i + k] : 0.0;
            resets[l] = c[CFG_AUTORESET] != 0.0 && b->done[l];
            if (resets[l]) gym_reset_lane(e, b, l);
        }
        block_controls(e, b, f, a);
        for (l = 0; l < QUAD_LANES; ++l)
            if (resets[l]) b->stop[l] = QUAD_STOP_UNUSED; /* the fresh start is not stepped */
        e->step(&b->in, e->form, f, e->substeps, e->h, &e->limits, b->x, b->trial, b->stop);
        if (e->form == QUAD_HYBRID_FRAME)
            block_observe(e, b, QUAD_HYBRID_FRAME, a, o, reward_of);
        else
            block_observe(e, b, QUAD_BODY_FRAME, a, o, reward_of);
        for (l = 0; l < QUAD_LANES; ++l) {
            int term, trunc;
            if (resets[l]) {
                b->stop[l] = QUAD_STOP_NONE;
                term = trunc = 0;
            } else {
                b->t[l] += 1;
                term = b->stop[l] != QUAD_STOP_NONE;
                trunc = !term && (double)b->t[l] >= c[CFG_MAX_STEPS];
                b->done[l] = term || trunc;
            }
            if (l < used) {
                const long i = j * QUAD_LANES + l;
                rewards[i] = resets[l] ? 0.0 : reward_of[l];
                terminated[i] = (unsigned char)term;
                truncated[i] = (unsigned char)trunc;
            }
        }
        for (l = 0; l < used; ++l)
            for (k = 0; k < OBS; ++k) obs[OBS * (j * QUAD_LANES + l) + k] = o[k][l];
    }
}
