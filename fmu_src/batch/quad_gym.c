/*
 * The reinforcement-learning face of the batch core (quadfmu.gym): N vehicles hovering at a
 * target, stepped in lane blocks by the batch core's steppers, with the actions, observations,
 * rewards, terminations and resets of all N computed in one call (the step's lane loops in
 * quad_gym_lanes.c, the buffer's layout in quad_gym_env.h).
 *
 * The caller owns every byte: quad_gym_size gives the size of an environment's buffer, which
 * quad_gym_init fills. Nothing is allocated and nothing is global. Rewards and observations
 * are documented in quadfmu/gym.py, whose GYM_CONFIG names the config array's entries.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "quad_gym_env.h"

#if defined(_WIN32)
#define QUAD_GYM_EXPORT __declspec(dllexport)
#else
#define QUAD_GYM_EXPORT __attribute__((visibility("default")))
#endif

/* The batch core's stepper number `isa` (quad_batch.c). */
QuadLaneStepper *quad_batch_stepper(int isa);

QUAD_GYM_EXPORT int quad_gym_layout(int *n_config, int *n_obs)
{
    *n_config = QUAD_GYM_NCFG;
    *n_obs = OBS;
    return QUAD_LANES;
}

/* The environment's bytes for n vehicles. */
static size_t env_bytes(long n)
{
    const long blocks = (n + QUAD_LANES - 1) / QUAD_LANES;
    return sizeof(GymEnv) + (size_t)(blocks - 1) * sizeof(GymBlock);
}

/* A caller's buffer: this header, then the environment at the first 64-byte boundary after
 * it (its blocks are QUAD_LANE_ALIGNED). A copy of the buffer elsewhere may put that boundary
 * at another offset: the next call moves the environment there. */
typedef struct {
    size_t offset; /* where the environment is, from the buffer's start */
    size_t bytes;  /* its size */
} GymHeader;

static size_t aligned_offset(const void *buffer)
{
    const uintptr_t start = (uintptr_t)buffer + sizeof(GymHeader);
    return (size_t)(((start + 63u) & ~(uintptr_t)63u) - (uintptr_t)buffer);
}

static GymEnv *env_in(void *buffer)
{
    GymHeader *h = (GymHeader *)buffer;
    const size_t at = aligned_offset(buffer);
    if (h->offset != at) {
        memmove((char *)buffer + at, (char *)buffer + h->offset, h->bytes);
        h->offset = at;
    }
    return (GymEnv *)((char *)buffer + at);
}

QUAD_GYM_EXPORT long quad_gym_size(long n)
{
    return (long)(sizeof(GymHeader) + 63u + env_bytes(n));
}

/* ---- one lane ------------------------------------------------------------------------ */

static void observe(const GymEnv *e, GymBlock *b, int l, float *obs)
{
    double xl[QUAD_NX], R[9], xi_dot[3], v_B[3];
    int i;
    quad_lane_get(b->x, l, xl);
    phys_rotation(&xl[QUAD_QW], R);
    phys_velocities(e->form, xl, xi_dot, v_B);
    for (i = 0; i < 3; ++i) {
        obs[i] = (float)(xl[QUAD_X + i] - e->cfg[CFG_TARGET + i]);
        obs[3 + i] = (float)xi_dot[i];
        obs[15 + i] = (float)xl[QUAD_P + i];
    }
    for (i = 0; i < 9; ++i) obs[6 + i] = (float)R[i];
}

/* The step's lane loops of the stepper's instruction set: the baseline's for the baseline and
 * for the scalar stepper (one vehicle at a time, whose loops are not the point). */
static QuadGymBlocks *blocks_for(QuadLaneStepper *step)
{
#if defined(QUAD_LANES_X86)
    if (step == quad_lanes_step_avx512) return quad_gym_blocks_avx512;
    if (step == quad_lanes_step_avx2) return quad_gym_blocks_avx2;
#else
    (void)step;
#endif
    return quad_gym_blocks_baseline;
}

/* ---- the exported calls -------------------------------------------------------------- */

/* Sets up n vehicles of one parameter row and formulation; config as GYM_CONFIG. Returns 0,
 * or -1 if `isa` is not a stepper of this build. */
QUAD_GYM_EXPORT int quad_gym_init(void *buffer, long n, const double *params, int formulation,
                                  const double *config, int isa)
{
    GymHeader *h = (GymHeader *)buffer;
    GymEnv *e;
    h->offset = aligned_offset(buffer);
    h->bytes = env_bytes(n);
    e = env_in(buffer);
    long j;
    int i, l;
    e->step = quad_batch_stepper(isa);
    if (e->step == NULL) return -1;
    e->blocks = blocks_for(e->step);
    memcpy(e->cfg, config, sizeof e->cfg);
    memcpy(e->par_row, params, sizeof e->par_row);
#define FROM_REAL(name) e->par.name = params[QP_##name];
#define FROM_INTEGER(name) e->par.name = (int)params[QP_##name];
    QUAD_PARAMS_FIELDS(FROM_REAL, FROM_INTEGER)
#undef FROM_REAL
#undef FROM_INTEGER
    e->form = (QuadFormulation)formulation;
    e->n = n;
    e->n_blocks = (n + QUAD_LANES - 1) / QUAD_LANES;
    e->substeps = (long)config[CFG_PHYSICS_STEPS];
    e->h = config[CFG_INTERNAL_STEP];
    e->limits.cos_tilt = qm_cos(config[CFG_TILT]);
    for (i = 0; i < 3; ++i) {
        e->limits.low[i] = config[CFG_TARGET + i] - config[CFG_BOX];
        e->limits.high[i] = config[CFG_TARGET + i] + config[CFG_BOX];
    }
    e->disturbed = 0;
    for (i = 0; i < 3; ++i)
        e->disturbed |= config[CFG_FORCE + i] != 0.0 || config[CFG_GUST + i] != 0.0;
    for (j = 0; j < e->n_blocks; ++j) {
        GymBlock *b = &e->block[j];
        for (l = 0; l < QUAD_LANES; ++l) {
            quad_lane_set_params(&b->in, l, params, &e->par);
            b->rng[l] = (uint64_t)(j * QUAD_LANES + l);
            gym_reset_lane(e, b, l);
        }
    }
    return 0;
}

/* Resets the vehicles with mask[i] != 0 (all if mask is NULL), reseeding vehicle i's stream
 * with seeds[i] first if seeds is not NULL, and writes every vehicle's observation. */
QUAD_GYM_EXPORT void quad_gym_reset(void *buffer, const unsigned char *mask,
                                    const uint64_t *seeds, float *obs)
{
    GymEnv *e = env_in(buffer);
    long i;
    for (i = 0; i < e->n; ++i) {
        GymBlock *b = &e->block[i / QUAD_LANES];
        const int l = (int)(i % QUAD_LANES);
        if (mask == NULL || mask[i]) {
            if (seeds != NULL) b->rng[l] = seeds[i];
            gym_reset_lane(e, b, l);
        }
        observe(e, b, l, obs + OBS * i);
    }
}

/* One action of every vehicle: actions [n][4] in [-1, 1] (clipped), then physics_steps
 * sub-steps. A vehicle whose episode ended on the last call is reset instead (when
 * autoreset is on), with reward 0 and neither flag set. The controls, observations and
 * rewards are computed in loops over the lanes of a block (quad_gym_lanes.c), as the
 * physics is, and compiled for the same instruction set. */
QUAD_GYM_EXPORT void quad_gym_step(void *buffer, const float *actions, float *obs,
                                   double *rewards, unsigned char *terminated,
                                   unsigned char *truncated)
{
    GymEnv *e = env_in(buffer);
    e->blocks(e, actions, obs, rewards, terminated, truncated);
}
