/*
 * The gym env's buffer and a lane's seeded start, for its calls (quad_gym.c) and its step's
 * lane loops (quad_gym_lanes.c, compiled once per instruction set as the physics' lane loops
 * are, so that the controls, observations and rewards of a block vectorise as wide as its
 * physics).
 */
#ifndef QUAD_GYM_ENV_H
#define QUAD_GYM_ENV_H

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

/* ---- seeded random starts: splitmix64, one stream per vehicle ----------------------- */

static inline uint64_t gym_next_u64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Uniform in [-a, a]. */
static inline double gym_uniform(uint64_t *s, double a)
{
    const double u = (double)(gym_next_u64(s) >> 11) * (1.0 / 9007199254740992.0); /* [0, 1) */
    return a * (2.0 * u - 1.0);
}

static inline void gym_set_controls(GymEnv *e, GymBlock *b, int l, const double input[4],
                                    long t)
{
    const double *c = e->cfg;
    const double seconds = (double)t * c[CFG_PHYSICS_STEPS] * c[CFG_INTERNAL_STEP];
    const int gust = seconds >= c[CFG_GUST_START] - 1e-9 &&
                     seconds < c[CFG_GUST_START] + c[CFG_GUST_DURATION] - 1e-9;
    const double no_torque[3] = {0.0, 0.0, 0.0};
    double F[3];
    QuadControls u;
    int i;
    for (i = 0; i < 3; ++i) F[i] = c[CFG_FORCE + i] + (gust ? c[CFG_GUST + i] : 0.0);
    phys_controls(&e->par, input, &u);
    phys_set_disturbances(&u, &c[CFG_WIND], F, no_torque);
    quad_lane_command(&b->in, b->x, l, phys_features(&e->par, &u), &u);
}

/* A random start near hover at the target, the rotors at the hover input (quad_gym.c's
 * resets and the step's autoresets, one lane at a time, rarely). */
static inline void gym_reset_lane(GymEnv *e, GymBlock *b, int l)
{
    const double *c = e->cfg;
    const double hover[4] = {c[CFG_HOVER_INPUT], c[CFG_HOVER_INPUT], c[CFG_HOVER_INPUT],
                             c[CFG_HOVER_INPUT]};
    double xi[3], xi_dot[3], omega_B[3], xl[QUAD_NX];
    QuadEuler eta;
    QuadControls u;
    uint64_t *s = &b->rng[l];
    int i;
    for (i = 0; i < 3; ++i) {
        xi[i] = c[CFG_TARGET + i] + gym_uniform(s, c[CFG_START_POSITION]);
        xi_dot[i] = gym_uniform(s, c[CFG_START_VELOCITY]);
        omega_B[i] = gym_uniform(s, c[CFG_START_RATE]);
    }
    eta.phi = gym_uniform(s, c[CFG_START_ANGLE]);
    eta.theta = gym_uniform(s, c[CFG_START_ANGLE]);
    eta.psi = gym_uniform(s, c[CFG_START_ANGLE]);
    phys_controls(&e->par, hover, &u);
    phys_state_from_pose(&e->par, e->form, xi, &eta, xi_dot, omega_B, &u, xl);
    quad_lane_put(b->x, l, xl);
    b->stop[l] = QUAD_STOP_NONE;
    b->t[l] = 0;
    b->done[l] = 0;
    gym_set_controls(e, b, l, hover, 0);
}

#endif
