/*
 * The motors and the battery of input_mode 2 (docs/motors-and-battery.md), over the physics'
 * first floor (quad_physics_base.h); quad_physics.h builds the derivative on them.
 */
#ifndef QUAD_PHYSICS_MOTORS_H
#define QUAD_PHYSICS_MOTORS_H

#include "quad_physics_base.h"

/* ---- motors and battery (input_mode 2; docs/motors-and-battery.md) -------------------- */

/* Open-circuit voltage of one cell against its state of charge: the fit of Chen and
 * Rincon-Mora (2006) to a lithium-ion polymer cell, V = -1.031 exp(-35 SoC) + 3.685 +
 * 0.2156 SoC - 0.1178 SoC^2 + 0.3201 SoC^3, tabulated to 4 decimals (denser below 5 %, where
 * the exponential falls fast); interpolated linearly. */
static const double OCV_SOC[] = {0.0,  0.01, 0.02, 0.03, 0.04, 0.05, 0.1,  0.15, 0.2,
                                 0.25, 0.3,  0.35, 0.4,  0.45, 0.5,  0.55, 0.6,  0.65,
                                 0.7,  0.75, 0.8,  0.85, 0.9,  0.95, 1.0};
static const double OCV_V[] = {2.6540, 2.9606, 3.1773, 3.3306, 3.4392, 3.5164, 3.6746,
                               3.7104, 3.7250, 3.7364, 3.7477, 3.7597, 3.7729, 3.7873,
                               3.8034, 3.8212, 3.8411, 3.8633, 3.8880, 3.9155, 3.9460,
                               3.9797, 4.0170, 4.0580, 4.1029};
enum { OCV_POINTS = (int)(sizeof OCV_SOC / sizeof OCV_SOC[0]) };

PHYS_INLINE double phys_cell_ocv(double SoC)
{
    int k = 1;
    double t;
    if (!(SoC > 0.0)) return OCV_V[0];
    if (SoC >= 1.0) return OCV_V[OCV_POINTS - 1];
    while (OCV_SOC[k] < SoC) ++k;
    t = (SoC - OCV_SOC[k - 1]) / (OCV_SOC[k] - OCV_SOC[k - 1]);
    return OCV_V[k - 1] + t * (OCV_V[k] - OCV_V[k - 1]);
}

PHYS_INLINE int phys_battery_empty(const double x[QUAD_NX])
{
    return x[QUAD_SOC] <= 0.0;
}

/* K_v in SI, rad/s per volt; 1/K_v is both the back-EMF and the torque constant. */
PHYS_INLINE double phys_kv_si(const QuadParams *par)
{
    return phys_rad_per_s(par->Kv);
}

/* The electrical side at a state: the pack, four ideal ESCs (V_k = throttle_k V_batt, power
 * passed on: V_batt I_ESC = sum V_k i_k) and four DC motors with their inductance
 * neglected. */
typedef struct {
    double E;         /* the pack's open-circuit voltage, cells OCV(SoC) [V] */
    double V;         /* terminal voltage V_batt [V] */
    double I;         /* pack current I_batt [A] */
    double i[4];      /* motor currents [A] */
    double torque[4]; /* shaft torques (i_k - i_0)/K_v [N m] */
} Electrics;

PHYS_INLINE void phys_electrics(const QuadParams *par, const QuadControls *u,
                                const double x[QUAD_NX], Electrics *e)
{
    const double kv = phys_kv_si(par);
    double emf[4], s1 = 0.0, s2 = 0.0;
    int k;
    e->E = par->cells * phys_cell_ocv(x[QUAD_SOC]);
    if (phys_battery_empty(x)) {
        /* The ESCs cut off: no current flows, only the no-load losses brake the motors. */
        e->V = e->E;
        e->I = 0.0;
        for (k = 0; k < 4; ++k) {
            e->i[k] = 0.0;
            e->torque[k] = -par->i_0 / kv;
        }
        return;
    }
    for (k = 0; k < 4; ++k) {
        emf[k] = phys_rad_per_s(x[QUAD_N1 + k]) / kv;
        s1 += u->throttle[k] * emf[k];
        s2 += u->throttle[k] * u->throttle[k];
    }
    /* i_k = (t_k V - emf_k)/R_m, I = sum t_k i_k + i_avionics, V = E - R_batt I: linear in V. */
    e->V = (e->E + par->R_batt * (s1 / par->R_m - par->i_avionics)) /
           (1.0 + par->R_batt * s2 / par->R_m);
    e->I = par->i_avionics;
    for (k = 0; k < 4; ++k) {
        e->i[k] = (u->throttle[k] * e->V - emf[k]) / par->R_m;
        e->I += u->throttle[k] * e->i[k];
        e->torque[k] = (e->i[k] - par->i_0) / kv;
    }
}

/* Rotor k's acceleration [rad/s^2]: J_tp w_dot = (i_k - i_0)/K_v - d w |w|, the propeller's
 * drag torque being eq. (20)'s d w^2. A rotor at rest stays there while the motor's torque
 * cannot overcome the no-load friction (the ESCs do not reverse). */
PHYS_INLINE double phys_rotor_acceleration(const QuadParams *par, const Electrics *e, int k,
                                           double w)
{
    const double net = e->torque[k] - par->d * w * fabs(w);
    if (w <= 0.0 && net < 0.0) return 0.0;
    return net / par->Jtp;
}

/* The speed [rad/s] at which a motor at voltage V_k carries its propeller: (i - i_0)/K_v =
 * d w^2 with i = (V_k - w/K_v)/R_m, i.e. d w^2 + w/(K_v^2 R_m) - (V_k/R_m - i_0)/K_v = 0,
 * the positive root (in the form that does not cancel). */
PHYS_INLINE double phys_steady_rotor_speed(const QuadParams *par, double V_k)
{
    const double kv = phys_kv_si(par);
    const double a = 1.0 / (kv * kv * par->R_m), c = (V_k / par->R_m - par->i_0) / kv;
    if (c <= 0.0) return 0.0;
    if (par->d <= 0.0) return c / a;
    return 2.0 * c / (a + sqrt(a * a + 4.0 * par->d * c));
}

/* The rotor speeds the motors settle at under u's throttles: each the steady speed at
 * throttle_k V_batt, with V_batt the voltage those speeds load the pack to. R_batt is small
 * against R_m, so the fixed-point iteration contracts fast; it stops when nothing changes. */
PHYS_INLINE void phys_settle_rotors(const QuadParams *par, const QuadControls *u,
                                    double x[QUAD_NX])
{
    Electrics e;
    int it, k;
    for (k = 0; k < 4; ++k) x[QUAD_N1 + k] = 0.0;
    if (phys_battery_empty(x)) return;
    for (it = 0; it < 200; ++it) {
        int changed = 0;
        phys_electrics(par, u, x, &e);
        for (k = 0; k < 4; ++k) {
            const double n =
                phys_steady_rotor_speed(par, u->throttle[k] * e.V) * (30.0 / QUAD_PI);
            if (n != x[QUAD_N1 + k]) changed = 1;
            x[QUAD_N1 + k] = n;
        }
        if (!changed) break;
    }
}

#endif
