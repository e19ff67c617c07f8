/*
 * The gym env's buffer (quad_gym.c) and its step's lane loops (quad_gym_lanes.c, compiled once
 * per instruction set as the physics' lane loops are, so that the controls, observations and
 * rewards of a block vectorise as wide as its physics).
 */
#ifndef QUAD_GYM_H
#define QUAD_GYM_H

#include <stdint.h>

#include "quad_lanes.h"

/* The config array, in quadfmu.gym.GYM_CONFIG's order. */
enum {
    CFG_INTERNAL_STEP,  /* physics step [s] */
    CFG_PHYSICS_STEPS,  /* physics steps per action */
    CFG_MAX_STEPS,      /* actions per episode before truncation */
    CFG_TARGET,         /* target X Y Z [m] (3) */
    CFG_HOVER_INPUT = CFG_TARGET + 3, /* the input that carries the weight: rotor speed [rpm],
                                       * or throttle in input_mode 2 */
    CFG_ACTION_SCALE,   /* input = hover input (1 + scale a), a in [-1, 1] */
    CFG_TILT,           /* terminate beyond this tilt [rad] */
    CFG_BOX,            /* terminate beyond this distance from the target along an axis [m] */
    CFG_START_POSITION, /* random starts: uniform within +- these of hover at the target */
    CFG_START_VELOCITY,
    CFG_START_ANGLE,
    CFG_START_RATE,
    CFG_W_POSITION,     /* reward = 1 - w_p |e_p| - w_v |v| - w_w |omega| - w_a |a|^2 */
    CFG_W_VELOCITY,
    CFG_W_RATE,
    CFG_W_ACTION,
    CFG_WIND,           /* constant wind_E [m/s] (3) */
    CFG_FORCE = CFG_WIND + 3,     /* constant F_E [N] (3) */
    CFG_GUST = CFG_FORCE + 3,     /* gust F_E [N] (3), added from GUST_START for GUST_DURATION */
    CFG_GUST_START = CFG_GUST + 3, /* [s] from the episode's start */
    CFG_GUST_DURATION,
    CFG_AUTORESET,      /* 1: a finished lane resets on its next step (gymnasium NEXT_STEP) */
    QUAD_GYM_NCFG
};

enum { OBS = 18 }; /* e_p (3), xi_dot (3), R row-major (9), omega_B (3) */

typedef struct {
    QuadLaneInputs in;
    QuadLaneState x QUAD_LANE_ALIGNED, trial QUAD_LANE_ALIGNED;
    long stop[QUAD_LANES];
    long t[QUAD_LANES];        /* actions taken in this episode */
    int done[QUAD_LANES];      /* the episode ended on the last step */
    uint64_t rng[QUAD_LANES];
} GymBlock;

struct GymEnv;
/* One action of every vehicle, as quad_gym_step documents it. */
typedef void QuadGymBlocks(struct GymEnv *e, const float *actions, float *obs, double *rewards,
                           unsigned char *terminated, unsigned char *truncated);
QuadGymBlocks quad_gym_blocks_baseline;
#if defined(QUAD_LANES_X86)
QuadGymBlocks quad_gym_blocks_avx2;
QuadGymBlocks quad_gym_blocks_avx512;
#endif

typedef struct GymEnv {
    double cfg[QUAD_GYM_NCFG];
    QuadParams par;
    double par_row[QUAD_NUM_PARAMS];
    QuadFormulation form;
    QuadLaneLimits limits;
    QuadLaneStepper *step;
    QuadGymBlocks *blocks; /* the step's lane loops, of step's instruction set */
    long n, n_blocks, substeps;
    double h;
    int disturbed;
    GymBlock block[1]; /* n_blocks of them */
} GymEnv;

/* A random start of lane l near hover at the target (quad_gym.c): one lane, rarely. */
void quad_gym_reset_lane(GymEnv *e, GymBlock *b, int l);

#endif
