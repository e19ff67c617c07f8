/*
 * The first floor of the physics (quad_physics.h): how it is compiled (PHYS_INLINE,
 * QUAD_PAPER_ONLY), the features that decide its branches, the inverses, the mixer of
 * eqs. (16), (18)-(20) and the controls. Static inline functions of one vehicle's scalars.
 */
#ifndef QUAD_PHYSICS_BASE_H
#define QUAD_PHYSICS_BASE_H


#include <float.h>
#include <limits.h>
#include <math.h>

#include "quad_math.h"
#include "quad_types.h"

#define QUAD_PI 3.14159265358979323846

/* Inlined always, even into the long lane loops, where GCC would otherwise stop inlining and
 * the loop would no longer vectorise. */
#if defined(__GNUC__)
#define PHYS_INLINE static inline __attribute__((always_inline))
#else
#define PHYS_INLINE static inline
#endif

/* Building with -DQUAD_PAPER_ONLY compiles every extension beyond the paper out, leaving
 * the paper's model alone; a test compares it with the default build, bit for bit. */
#ifdef QUAD_PAPER_ONLY
#define EXTENDED 0
#else
#define EXTENDED 1
#endif

/* Below this cos(theta) the roll and yaw of eq. (7) can no longer be told apart. */
#define QUAD_GIMBAL_COS 1e-10

/* Which of the extensions beyond the paper a derivative and a step evaluate. All zero: the
 * paper's model. */
typedef struct {
    int lagging;       /* tau_rotor > 0: actual rotor speeds are states, lagging n_cmd */
    int cross;         /* the 'X' rotor layout */
    int dragged;       /* translational drag (drag_lin or drag_quad > 0) */
    int rot_dragged;   /* rotational drag (drag_rot > 0) */
    int ground_effect; /* ground_effect_radius > 0 */
    int ground;        /* the ground constraint after each sub-step */
    int disturbed;     /* an external force or torque acts (QuadControls.disturbed) */
    int motors;        /* input_mode 2: throttles drive motors from the battery; the rotor
                        * speeds and the state of charge are states */
    int gyro_printed;  /* eq. (14)'s sign as printed (QUAD_GYRO_PRINTED, the paper-only build) */
} QuadFeatures;

/* The default parameters' features: no extension (and in the paper-only build eq. (14) as
 * printed). */
static const QuadFeatures PHYS_PAPER = {0, 0, 0, 0, 0, 0, 0, 0, !EXTENDED};

PHYS_INLINE QuadFeatures phys_features(const QuadParams *par, const QuadControls *u)
{
    QuadFeatures f;
    f.lagging = EXTENDED && par->tau_rotor > 0.0;
    f.cross = EXTENDED && par->configuration == QUAD_CROSS;
    f.dragged = EXTENDED && (par->drag_lin > 0.0 || par->drag_quad > 0.0);
    f.rot_dragged = EXTENDED && par->drag_rot > 0.0;
    f.ground_effect = EXTENDED && par->ground_effect_radius > 0.0;
    f.ground = EXTENDED && par->ground;
    f.disturbed = EXTENDED && u->disturbed;
    f.motors = EXTENDED && par->input_mode == QUAD_THROTTLE_INPUT;
    f.gyro_printed = !EXTENDED || par->gyro_form == QUAD_GYRO_PRINTED;
    return f;
}

/* The reciprocals the derivative multiplies by, and the inertia ratios of its angular rows,
 * computed once per vehicle (a division costs several multiplications, and the derivative is
 * evaluated four times a sub-step). The one vehicle's functions (quad_model.c) and the lane
 * blocks (quad_lanes.h) both take them from phys_inverses, so both multiply by the same
 * values. */
typedef struct {
    double m, Ixx, Iyy, Izz; /* 1/m [1/kg], 1/Ixx ... [1/(kg m^2)] */
    double tau_rotor;        /* 1/tau_rotor [1/s]; 0 without a lag */
    double ratio_p, ratio_q, ratio_r; /* (Iyy - Izz)/Ixx, (Izz - Ixx)/Iyy, (Ixx - Iyy)/Izz */
} QuadInverses;

/* 1/v of a v > 0, at most DBL_MAX: the reciprocal of a subnormal overflows, and zero times
 * infinity would make a NaN where zero divided by v is zero (a vehicle at rest with a mass
 * of 1e-310 kg, which the parameter ranges allow). */
PHYS_INLINE double phys_reciprocal(double v)
{
    const double r = 1.0 / v;
    return r > DBL_MAX ? DBL_MAX : r;
}

/* v within +-DBL_MAX: a ratio over a subnormal inertia may overflow, and a rate of zero
 * times it must stay zero. */
PHYS_INLINE double phys_capped(double v)
{
    return v > DBL_MAX ? DBL_MAX : v < -DBL_MAX ? -DBL_MAX : v;
}

PHYS_INLINE void phys_inverses(const QuadParams *par, QuadInverses *inv)
{
    inv->m = phys_reciprocal(par->m);
    inv->Ixx = phys_reciprocal(par->Ixx);
    inv->Iyy = phys_reciprocal(par->Iyy);
    inv->Izz = phys_reciprocal(par->Izz);
    inv->tau_rotor = par->tau_rotor > 0.0 ? phys_reciprocal(par->tau_rotor) : 0.0;
    inv->ratio_p = phys_capped((par->Iyy - par->Izz) * inv->Ixx);
    inv->ratio_q = phys_capped((par->Izz - par->Ixx) * inv->Iyy);
    inv->ratio_r = phys_capped((par->Ixx - par->Iyy) * inv->Izz);
}

PHYS_INLINE double phys_rad_per_s(double n_rpm)
{
    return n_rpm * (QUAD_PI / 30.0);
}

/* Eqs. (16), (18)-(20) and (14) from rotor speeds in rpm. The 'X' layout turns every arm
 * by 45 deg: rotor i sits at (l/sqrt 2)(+-1, +-1) and its thrust b w^2 gives the roll and
 * pitch torques y_i b w_i^2 and -x_i b w_i^2. */
PHYS_INLINE void phys_mix(const QuadParams *par, int cross, const double n_rpm[4],
                          QuadControls *out)
{
    double w[4], w2[4];
    int i;
    for (i = 0; i < 4; ++i) {
        w[i] = phys_rad_per_s(n_rpm[i]);
        w2[i] = w[i] * w[i];
    }
    out->U1 = par->b * (w2[0] + w2[1] + w2[2] + w2[3]);      /* eq. (16) */
    if (cross) {
        const double arm = par->b * par->l * 0.70710678118654752440;
        out->U2 = arm * ((w2[0] + w2[3]) - (w2[1] + w2[2]));
        out->U3 = arm * ((w2[2] + w2[3]) - (w2[0] + w2[1]));
    } else {
        out->U2 = par->b * par->l * (w2[3] - w2[1]);         /* eq. (18) */
        out->U3 = par->b * par->l * (w2[2] - w2[0]);         /* eq. (19) */
    }
    out->U4 = par->d * (-w2[0] + w2[1] - w2[2] + w2[3]);     /* eq. (20) */
    out->Omega = -w[0] + w[1] - w[2] + w[3];                 /* eq. (14) */
}

/* See quad_controls in quad_model.h: rotor speeds in rpm, or throttles in input_mode 2. */
PHYS_INLINE void phys_controls(const QuadParams *par, const double inputs[4],
                               QuadControls *out)
{
    const int throttled = EXTENDED && par->input_mode == QUAD_THROTTLE_INPUT;
    int i;
    for (i = 0; i < 4; ++i) {
        double n = throttled ? 0.0 : inputs[i], t = throttled ? inputs[i] : 0.0;
        if (EXTENDED && n < par->n_min) n = par->n_min;
        if (EXTENDED && n > par->n_max) n = par->n_max;
        if (t < 0.0) t = 0.0;
        if (t > 1.0) t = 1.0;
        out->n_cmd[i] = n;
        out->throttle[i] = t;
        out->wind_E[i % 3] = out->F_E[i % 3] = out->M_B[i % 3] = 0.0;
    }
    out->disturbed = 0;
    phys_mix(par, EXTENDED && par->configuration == QUAD_CROSS, out->n_cmd, out);
}

/* The controls that act on the body: those of the rotor speed states when the rotors are
 * states (a lag, or motors), else u itself, whose rotors follow the command at once. */
PHYS_INLINE const QuadControls *phys_acting_controls(const QuadParams *par, QuadFeatures f,
                                                     const QuadControls *u,
                                                     const double x[QUAD_NX],
                                                     QuadControls *actual)
{
    if (!(f.lagging || f.motors)) return u;
    *actual = *u;
    phys_mix(par, f.cross, &x[QUAD_N1], actual);
    return actual;
}

#endif
