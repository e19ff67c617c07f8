/*
 * The physics of the model core, written once as static inline functions of one vehicle's
 * scalars: the mixer, the derivative, the RK4 step, the ground contact and the outputs.
 * Equation numbers refer to Benić, Piljek, Kotarski (2016); types and layouts are those of
 * quad_types.h. Two floors lie below this file: quad_physics_base.h (the features, the mixer,
 * the controls) and quad_physics_motors.h (the motors and the battery).
 *
 * Two layouts use this one source. quad_model.c wraps it for one vehicle (the FMU, the C
 * test); quad_batch.c calls the same functions inside loops over the lanes of a block of
 * vehicles (state x[k][lane]), copying each lane's state in and out, so that the compiler
 * vectorises the same source across lanes. Both compile with -ffp-contract=off and without
 * -ffast-math, which keeps every operation and its order, so the two agree bit for bit.
 *
 * Every branch that depends on a vehicle's parameters or on its disturbances is decided by
 * a QuadFeatures value, computed once by phys_features. A lane loop passes one QuadFeatures
 * for all its lanes (a constant, for the paper's model), so the lanes never branch apart
 * and the loop stays vectorisable. New physics that needs a switch adds a field there.
 */
#ifndef QUAD_PHYSICS_H
#define QUAD_PHYSICS_H

#include "quad_physics_motors.h" /* and, below it, quad_physics_base.h */

PHYS_INLINE void phys_set_disturbances(QuadControls *u, const double wind_E[3],
                                       const double F_E[3], const double M_B[3])
{
    int i;
    u->disturbed = 0;
    for (i = 0; i < 3; ++i) {
        u->wind_E[i] = wind_E[i];
        u->F_E[i] = F_E[i];
        u->M_B[i] = M_B[i];
        if (F_E[i] != 0.0 || M_B[i] != 0.0) u->disturbed = 1;
    }
}

/* Thrust factor in ground effect (Cheeseman and Bennett): 1 / (1 - (r / 4Z)^2), held at its
 * value at Z = r/2 below that height, where the formula stops being meaningful. */
PHYS_INLINE double phys_ground_effect_of(double r, double Z)
{
    double k;
    if (Z < 0.5 * r) Z = 0.5 * r;
    k = r / (4.0 * Z);
    return 1.0 / (1.0 - k * k);
}

/* The same for any radius: 1 without ground effect (radius 0). */
PHYS_INLINE double phys_ground_effect(const QuadParams *par, double Z)
{
    const double r = par->ground_effect_radius;
    if (!EXTENDED || r <= 0.0) return 1.0;
    return phys_ground_effect_of(r, Z);
}

/* Angular momentum of the four rotors relative to the body, along Z_B [kg m^2/s]. Eq. (20)'s
 * yaw torque -d w_k^2 of rotors 1 and 3 is the reaction of rotors spinning about +Z_B
 * (counter-clockwise seen from above), +d w_k^2 of rotors 2 and 4 that of rotors spinning
 * about -Z_B, so h = Jtp (w1 - w2 + w3 - w4) = -Jtp Omega. The printed eq. (14),
 * -Jtp (omega_B x e_z) Omega, is the torque -omega_B x h e_z of h = +Jtp Omega: rotors whose
 * spins contradict eq. (20). The paper-only build keeps the printed form. */
PHYS_INLINE double phys_rotor_momentum(const QuadParams *par, QuadFeatures f, double Omega)
{
    if (f.gyro_printed) return par->Jtp * Omega;
    return -par->Jtp * Omega;
}

/* R of eq. (7) from a quaternion. The doubled components make every entry one product
 * sum (multiplying by 2 is exact, so this equals the textbook 2(xy - wz) bit for bit). */
PHYS_INLINE void phys_rotation(const double *quat, double R[9])
{
    const double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
    const double x2 = x + x, y2 = y + y, z2 = z + z;
    const double xx = x * x2, yy = y * y2, zz = z * z2;
    const double xy = x * y2, xz = x * z2, yz = y * z2;
    const double wx = w * x2, wy = w * y2, wz = w * z2;
    R[0] = 1.0 - (yy + zz);
    R[1] = xy - wz;
    R[2] = xz + wy;
    R[3] = xy + wz;
    R[4] = 1.0 - (xx + zz);
    R[5] = yz - wx;
    R[6] = xz - wy;
    R[7] = yz + wx;
    R[8] = 1.0 - (xx + yy);
}

/* The rows of the quaternion, whose derivative phys_rates gives doubled. */
PHYS_INLINE int phys_is_quaternion_row(int i)
{
    return i >= QUAD_QW && i <= QUAD_QZ;
}

/* The time derivative of the state vector but for the quaternion rows, which hold twice the
 * quaternion's derivative: q * [0, omega_B]. RK4 halves its step sizes for those rows
 * instead (phys_rk4_step), four multiplications a derivative fewer; halving is exact, so
 * the steps are those of the true derivative bit for bit. */
PHYS_INLINE void phys_rates(const QuadParams *par, const QuadInverses *inv,
                            QuadFormulation form, QuadFeatures f, const QuadControls *u,
                            const double x[QUAD_NX], double dx[QUAD_NX])
{
    const double p = x[QUAD_P], q = x[QUAD_Q], r = x[QUAD_R];
    const double qw = x[QUAD_QW], qx = x[QUAD_QX], qy = x[QUAD_QY], qz = x[QUAD_QZ];
    QuadControls actual;
    double R[9], a_thrust, h, w_dot[4] = {0.0, 0.0, 0.0, 0.0};
    int i;

    /* The controls follow the actual rotor speeds when they lag or are driven by motors. */
    u = phys_acting_controls(par, f, u, x, &actual);
    if (f.motors) {
        Electrics e;
        phys_electrics(par, u, x, &e);
        for (i = 0; i < 4; ++i)
            w_dot[i] = phys_rotor_acceleration(par, &e, i, phys_rad_per_s(x[QUAD_N1 + i]));
        /* dSoC/dt = -I_batt / (3600 s/h capacity/1000 Ah/mAh); an empty pack stays empty. */
        dx[QUAD_SOC] = phys_battery_empty(x) ? 0.0 : -e.I / (3.6 * par->capacity);
    } else {
        dx[QUAD_SOC] = 0.0;
    }
    a_thrust = u->U1 * inv->m;
    /* f.ground_effect: the radius is > 0, no test left to branch on. */
    if (f.ground_effect) a_thrust *= phys_ground_effect_of(par->ground_effect_radius, x[QUAD_Z]);

    phys_rotation(&x[QUAD_QW], R);

    if (form == QUAD_HYBRID_FRAME) {
        /* eq. (27): xi_ddot = R [0 0 U1/m]^T - [0 0 g]^T; no Coriolis term in the E-frame. */
        dx[QUAD_X] = x[QUAD_V1];
        dx[QUAD_Y] = x[QUAD_V2];
        dx[QUAD_Z] = x[QUAD_V3];
        dx[QUAD_V1] = R[2] * a_thrust;
        dx[QUAD_V2] = R[5] * a_thrust;
        dx[QUAD_V3] = R[8] * a_thrust - par->g;
    } else {
        /* eq. (3): xi_dot = R v_B. */
        const double vu = x[QUAD_V1], vv = x[QUAD_V2], vw = x[QUAD_V3];
        dx[QUAD_X] = R[0] * vu + R[1] * vv + R[2] * vw;
        dx[QUAD_Y] = R[3] * vu + R[4] * vv + R[5] * vw;
        dx[QUAD_Z] = R[6] * vu + R[7] * vv + R[8] * vw;
        /* eq. (24), linear rows: v_B_dot = -omega_B x v_B + R^T [0 0 -g]^T + [0 0 U1/m]^T,
         * the gravity term being eq. (13). */
        dx[QUAD_V1] = r * vv - q * vw - par->g * R[6];
        dx[QUAD_V2] = p * vw - r * vu - par->g * R[7];
        dx[QUAD_V3] = q * vu - p * vv - par->g * R[8] + a_thrust;
    }

    if (f.dragged || f.disturbed) {
        /* Beyond the paper: drag against the air's velocity relative to the vehicle, and an
         * external force, both in the E-frame; in eq. (24) they enter through R^T. */
        double F[3];
        const double *v_E = &dx[QUAD_X]; /* xi_dot, just computed */
        const double v_rel[3] = {v_E[0] - u->wind_E[0], v_E[1] - u->wind_E[1],
                                 v_E[2] - u->wind_E[2]};
        const double speed = sqrt(v_rel[0] * v_rel[0] + v_rel[1] * v_rel[1] +
                                  v_rel[2] * v_rel[2]);
        const double c = par->drag_lin + par->drag_quad * speed;
        for (i = 0; i < 3; ++i) F[i] = (u->F_E[i] - c * v_rel[i]) * inv->m;
        if (form == QUAD_HYBRID_FRAME) {
            for (i = 0; i < 3; ++i) dx[QUAD_V1 + i] += F[i];
        } else {
            for (i = 0; i < 3; ++i)
                dx[QUAD_V1 + i] += R[i] * F[0] + R[3 + i] * F[1] + R[6 + i] * F[2];
        }
    }

    /* eq. (24)/(27), angular rows: I omega_dot = -omega x (I omega) + the gyroscopic torque
     * of eq. (14), -omega_B x h e_z = [-q h, p h, 0] with h of phys_rotor_momentum,
     * + [U2 U3 U4]; each row divided through by its inertia, p_dot = q ((Iyy - Izz)/Ixx r -
     * h/Ixx) + U2/Ixx, whose h/Ixx and U2/Ixx hold over the step (one product a step, not
     * four). */
    h = phys_rotor_momentum(par, f, u->Omega);
    dx[QUAD_P] = q * (inv->ratio_p * r - h * inv->Ixx) + u->U2 * inv->Ixx;
    dx[QUAD_Q] = p * (inv->ratio_q * r + h * inv->Iyy) + u->U3 * inv->Iyy;
    dx[QUAD_R] = inv->ratio_r * (p * q) + u->U4 * inv->Izz;
    if (f.motors) {
        /* The motors' reaction to spinning their rotors up, -J_tp sum s_k w_dot_k about Z_B
         * with eq. (20)'s spins s = (+1, -1, +1, -1): with it the yaw torque is the sum of
         * the motors' reactions, U4 only in steady state. */
        dx[QUAD_R] -= par->Jtp * (w_dot[0] - w_dot[1] + w_dot[2] - w_dot[3]) * inv->Izz;
    }
    if (f.rot_dragged || f.disturbed) {
        /* Beyond the paper: rotational drag and an external torque, B-frame. */
        dx[QUAD_P] += (u->M_B[0] - par->drag_rot * p) * inv->Ixx;
        dx[QUAD_Q] += (u->M_B[1] - par->drag_rot * q) * inv->Iyy;
        dx[QUAD_R] += (u->M_B[2] - par->drag_rot * r) * inv->Izz;
    }

    /* Attitude kinematics, the quaternion form of eta_dot = T omega_B (eq. 8):
     * q_dot = q * [0, omega_B] / 2, here doubled. */
    dx[QUAD_QW] = -qx * p - qy * q - qz * r;
    dx[QUAD_QX] = qw * p + qy * r - qz * q;
    dx[QUAD_QY] = qw * q + qz * p - qx * r;
    dx[QUAD_QZ] = qw * r + qx * q - qy * p;

    /* Rotor lag: tau n_dot = n_cmd - n; motors: n_dot = w_dot 30/pi; otherwise the rotors
     * are set, not integrated. */
    for (i = 0; i < 4; ++i) {
        if (f.motors)
            dx[QUAD_N1 + i] = w_dot[i] * (30.0 / QUAD_PI);
        else
            dx[QUAD_N1 + i] = f.lagging ? (u->n_cmd[i] - x[QUAD_N1 + i]) * inv->tau_rotor : 0.0;
    }
}

/* The time derivative of the state vector, see quad_derivatives in quad_model.h. */
PHYS_INLINE void phys_derivatives(const QuadParams *par, const QuadInverses *inv,
                                  QuadFormulation form, QuadFeatures f, const QuadControls *u,
                                  const double x[QUAD_NX], double dx[QUAD_NX])
{
    int i;
    phys_rates(par, inv, form, f, u, x, dx);
    for (i = QUAD_QW; i <= QUAD_QZ; ++i) dx[i] *= 0.5;
}

PHYS_INLINE void phys_normalise_quaternion(double x[QUAD_NX])
{
    const double n = sqrt(x[QUAD_QW] * x[QUAD_QW] + x[QUAD_QX] * x[QUAD_QX] +
                          x[QUAD_QY] * x[QUAD_QY] + x[QUAD_QZ] * x[QUAD_QZ]);
    const double s = 1.0 / n; /* one division, not four */
    int i;
    for (i = QUAD_QW; i <= QUAD_QZ; ++i) x[i] *= s;
}

/* See quad_derivatives_any_norm in quad_model.h. */
PHYS_INLINE void phys_derivatives_any_norm(const QuadParams *par, QuadFormulation form,
                                           const QuadControls *u, const double x[QUAD_NX],
                                           double dx[QUAD_NX])
{
    const double n2 = x[QUAD_QW] * x[QUAD_QW] + x[QUAD_QX] * x[QUAD_QX] +
                      x[QUAD_QY] * x[QUAD_QY] + x[QUAD_QZ] * x[QUAD_QZ];
    const double n = sqrt(n2);
    QuadInverses inv;
    double xs[QUAD_NX];
    int i;
    for (i = 0; i < QUAD_NX; ++i) xs[i] = x[i];
    for (i = QUAD_QW; i <= QUAD_QZ; ++i) xs[i] = x[i] / n;
    phys_inverses(par, &inv);
    phys_derivatives(par, &inv, form, phys_features(par, u), u, xs, dx);
    /* The quaternion rows are linear in q: scale those of q/|q| back to q, and add the term
     * that restores |q| = 1. */
    for (i = QUAD_QW; i <= QUAD_QZ; ++i)
        dx[i] = n * dx[i] + QUAD_NORM_GAIN * (1.0 - n2) * x[i];
}

/* The states RK4 integrates: rows [0, n) of the state vector. The rotor speeds are states
 * only with a lag or motors, the state of charge only with motors; the other rows have a zero
 * derivative, and adding h times zero would leave them as they are (but for the sign of a
 * zero), so they are not carried through the stages. */
PHYS_INLINE int phys_integrated_states(QuadFeatures f)
{
    return f.motors ? QUAD_NX : f.lagging ? QUAD_SOC : QUAD_N1;
}

/* One classical RK4 step of size h, in place; renormalises the quaternion afterwards. */
PHYS_INLINE void phys_rk4_step(const QuadParams *par, const QuadInverses *inv,
                               QuadFormulation form, QuadFeatures f, const QuadControls *u,
                               double x[QUAD_NX], double h)
{
    double k1[QUAD_NX], k2[QUAD_NX], k3[QUAD_NX], k4[QUAD_NX], xs[QUAD_NX];
    /* The step sizes, and their halves for the quaternion rows of phys_rates. */
    const double h2 = 0.5 * h, h6 = h / 6.0, hq = 0.5 * h, hq2 = 0.5 * h2, hq6 = 0.5 * h6;
    const int nx = phys_integrated_states(f);
    int i;

    for (i = nx; i < QUAD_NX; ++i) xs[i] = x[i];
    phys_rates(par, inv, form, f, u, x, k1);
    for (i = 0; i < nx; ++i) xs[i] = x[i] + (phys_is_quaternion_row(i) ? hq2 : h2) * k1[i];
    phys_rates(par, inv, form, f, u, xs, k2);
    for (i = 0; i < nx; ++i) xs[i] = x[i] + (phys_is_quaternion_row(i) ? hq2 : h2) * k2[i];
    phys_rates(par, inv, form, f, u, xs, k3);
    for (i = 0; i < nx; ++i) xs[i] = x[i] + (phys_is_quaternion_row(i) ? hq : h) * k3[i];
    phys_rates(par, inv, form, f, u, xs, k4);
    for (i = 0; i < nx; ++i)
        x[i] += (phys_is_quaternion_row(i) ? hq6 : h6) * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);

    /* RK4 does not keep |q| = 1; the drift per step is O(h^5), removed at once. */
    phys_normalise_quaternion(x);
}

/* The number of equal RK4 sub-steps over H, none longer than h_max. A count that a long
 * cannot hold (H / h_max from about 9.2e18 with a 64-bit long, 2.1e9 with a 32-bit one, or not
 * a number) saturates at LONG_MAX: converting it would be undefined and in practice wrapped to
 * 1, one giant sub-step. Every caller refuses a count that large. */
PHYS_INLINE long phys_substep_count(double H, double h_max)
{
    /* The slack absorbs rounding in H / h_max, so that e.g. H = 0.003, h_max = 0.001 gives 3
     * sub-steps and not 4. */
    const double n = ceil(H / h_max * (1.0 - 1e-12));
    /* (double)LONG_MAX rounds up to a power of two, so n < it converts exactly. */
    if (!(n < (double)LONG_MAX)) return LONG_MAX;
    return n < 1.0 ? 1 : (long)n;
}

/* Earth-frame velocity xi_dot and body-frame velocity v_B of a state. */
PHYS_INLINE void phys_velocities(QuadFormulation form, const double x[QUAD_NX],
                                 double xi_dot[3], double v_B[3])
{
    double R[9];
    int i;
    phys_rotation(&x[QUAD_QW], R);
    if (form == QUAD_HYBRID_FRAME) {
        for (i = 0; i < 3; ++i) xi_dot[i] = x[QUAD_V1 + i];
        for (i = 0; i < 3; ++i)
            v_B[i] = R[i] * xi_dot[0] + R[3 + i] * xi_dot[1] + R[6 + i] * xi_dot[2];
    } else {
        for (i = 0; i < 3; ++i) v_B[i] = x[QUAD_V1 + i];
        for (i = 0; i < 3; ++i)
            xi_dot[i] = R[3 * i] * v_B[0] + R[3 * i + 1] * v_B[1] + R[3 * i + 2] * v_B[2];
    }
}

/* The net upward force on a vehicle at the ground [N]: the thrust's vertical part (in ground
 * effect at Z = 0) and the external force's, against the weight. R is that of x. */
PHYS_INLINE double phys_ground_lift(const QuadParams *par, QuadFeatures f, const QuadControls *u,
                                    const double x[QUAD_NX], const double R[9])
{
    QuadControls actual;
    u = phys_acting_controls(par, f, u, x, &actual);
    return R[8] * u->U1 * phys_ground_effect(par, 0.0) + u->F_E[2] - par->m * par->g;
}

/* The ground at Z = 0 as a constraint applied after each sub-step: the vehicle cannot go
 * below it, and while the thrust's vertical part and any external force cannot lift it, it
 * rests there (legs and friction take every velocity and rate). Takes off as soon as the
 * net vertical force is upward. */
PHYS_INLINE void phys_ground_contact(const QuadParams *par, QuadFormulation form,
                                     QuadFeatures f, const QuadControls *u,
                                     double x[QUAD_NX])
{
    double R[9], v_E[3], v_B[3];
    int i;
    if (x[QUAD_Z] > 0.0) return;
    phys_rotation(&x[QUAD_QW], R);
    phys_velocities(form, x, v_E, v_B);
    x[QUAD_Z] = 0.0;
    if (phys_ground_lift(par, f, u, x, R) <= 0.0 && v_E[2] <= 0.0) {
        for (i = 0; i < 3; ++i) v_E[i] = x[QUAD_P + i] = 0.0;
    } else if (v_E[2] < 0.0) {
        v_E[2] = 0.0;
    }
    if (form == QUAD_HYBRID_FRAME) {
        for (i = 0; i < 3; ++i) x[QUAD_V1 + i] = v_E[i];
    } else {
        for (i = 0; i < 3; ++i)
            x[QUAD_V1 + i] = R[i] * v_E[0] + R[3 + i] * v_E[1] + R[6 + i] * v_E[2];
    }
}

/* Before the sub-steps of an interval: without a lag or motors the rotors follow the
 * command at once. */
PHYS_INLINE void phys_set_rotors(QuadFeatures f, const QuadControls *u, double x[QUAD_NX])
{
    int i;
    if (!(f.lagging || f.motors))
        for (i = 0; i < 4; ++i) x[QUAD_N1 + i] = u->n_cmd[i];
}

/* After a sub-step with motors: a sub-step may overshoot a stop by rounding, but rotors do
 * not turn backwards and the pack does not go below empty. */
PHYS_INLINE void phys_motor_limits(double x[QUAD_NX])
{
    int i;
    for (i = 0; i < 4; ++i)
        if (x[QUAD_N1 + i] < 0.0) x[QUAD_N1 + i] = 0.0;
    if (x[QUAD_SOC] < 0.0) x[QUAD_SOC] = 0.0;
}

/* What follows each RK4 sub-step: the motors' limits, then the ground contact. */
PHYS_INLINE void phys_after_substep(const QuadParams *par, QuadFormulation form, QuadFeatures f,
                                    const QuadControls *u, double x[QUAD_NX])
{
    if (f.motors) phys_motor_limits(x);
    if (f.ground) phys_ground_contact(par, form, f, u, x);
}

/* n sub-steps of h. */
PHYS_INLINE void phys_substeps(const QuadParams *par, const QuadInverses *inv,
                               QuadFormulation form, QuadFeatures f, const QuadControls *u,
                               double x[QUAD_NX], long n, double h)
{
    long k;
    phys_set_rotors(f, u, x);
    for (k = 0; k < n; ++k) {
        phys_rk4_step(par, inv, form, f, u, x, h);
        phys_after_substep(par, form, f, u, x);
    }
}

/* See quad_integrate in quad_model.h. */
PHYS_INLINE void phys_integrate(const QuadParams *par, QuadFormulation form,
                                const QuadControls *u, double x[QUAD_NX], double H,
                                double h_max)
{
    const long n = phys_substep_count(H, h_max);
    QuadInverses inv;
    phys_inverses(par, &inv);
    phys_substeps(par, &inv, form, phys_features(par, u), u, x, n, H / (double)n);
}

PHYS_INLINE void phys_quat_from_euler(const QuadEuler *eta, double quat[4])
{
    /* quad_math.h's sin and cos, not the C runtime's: the same bits on every platform. */
    double cf, sf, ct, st, cp, sp;
    qm_sincos(0.5 * eta->phi, &sf, &cf);
    qm_sincos(0.5 * eta->theta, &st, &ct);
    qm_sincos(0.5 * eta->psi, &sp, &cp);
    /* q = q_z(psi) * q_y(theta) * q_x(phi), the order of eq. (7). */
    quat[0] = cf * ct * cp + sf * st * sp;
    quat[1] = sf * ct * cp - cf * st * sp;
    quat[2] = cf * st * cp + sf * ct * sp;
    quat[3] = cf * ct * sp - sf * st * cp;
}

PHYS_INLINE double phys_wrap_half_open(double a)
{
    /* qm_atan2 returns [-pi, pi]; the outputs use (-pi, pi]. */
    return a <= -QUAD_PI ? QUAD_PI : a;
}

/* The arguments of the Euler angles' atan2 (theta, phi, psi) from quat by eq. (7), as
 * phys_euler_from_quat takes them, both branches' chosen by selects; returns whether the
 * attitude is in gimbal lock (phi then 0). */
PHYS_INLINE int phys_euler_arguments(const double quat[4], double y[3], double x[3])
{
    double R[9], cos_theta;
    int locked;
    phys_rotation(quat, R);
    cos_theta = sqrt(R[0] * R[0] + R[3] * R[3]);
    locked = !(cos_theta > QUAD_GIMBAL_COS);
    y[0] = -R[6];
    x[0] = cos_theta;
    y[1] = R[7];
    x[1] = R[8];
    y[2] = locked ? -R[1] : R[3];
    x[2] = locked ? R[4] : R[0];
    return locked;
}

/* eta from the three atan2 of phys_euler_arguments. */
PHYS_INLINE void phys_euler_of(const double angle[3], int locked, QuadEuler *eta)
{
    eta->theta = angle[0];
    eta->phi = locked ? 0.0 : phys_wrap_half_open(angle[1]);
    eta->psi = phys_wrap_half_open(angle[2]);
}

/* The Euler angles of quat through qm_atan2_try, without a branch (a loop over lanes
 * vectorises); returns 0 if a rounding test did not decide, and then eta is to be discarded
 * for phys_euler_from_quat's. */
PHYS_INLINE int phys_euler_try(const double quat[4], QuadEuler *eta)
{
    double y[3], x[3], angle[3];
    const int locked = phys_euler_arguments(quat, y, x);
    int j, decided = 1;
    for (j = 0; j < 3; ++j) decided &= qm_atan2_try(y[j], x[j], &angle[j]);
    phys_euler_of(angle, locked, eta);
    return decided;
}

PHYS_INLINE void phys_euler_from_quat(const double quat[4], QuadEuler *eta)
{
    double R[9], cos_theta;
    if (phys_euler_try(quat, eta)) return; /* the same bits, when its tests decide */
    phys_rotation(quat, R);
    /* eq. (7): R31 = -sin(theta), R11 = cos(psi) cos(theta), R21 = sin(psi) cos(theta).
     * quad_math.h's atan2, correctly rounded on every platform (the C runtimes' differ). */
    cos_theta = sqrt(R[0] * R[0] + R[3] * R[3]);
    eta->theta = qm_atan2(-R[6], cos_theta);
    if (cos_theta > QUAD_GIMBAL_COS) {
        eta->phi = phys_wrap_half_open(qm_atan2(R[7], R[8]));
        eta->psi = phys_wrap_half_open(qm_atan2(R[3], R[0]));
    } else {
        /* Gimbal lock: with phi = 0, R12 = -sin(psi) and R22 = cos(psi) for theta = +-90. */
        eta->phi = 0.0;
        eta->psi = phys_wrap_half_open(qm_atan2(-R[1], R[4]));
    }
}

PHYS_INLINE void phys_state_from_pose(const QuadParams *par, QuadFormulation form,
                                      const double xi[3], const QuadEuler *eta,
                                      const double xi_dot[3], const double omega_B[3],
                                      const QuadControls *u, double x[QUAD_NX])
{
    int i;
    x[QUAD_SOC] = par->SoC_start;
    for (i = 0; i < 4; ++i) x[QUAD_N1 + i] = u->n_cmd[i];
    if (phys_features(par, u).motors) phys_settle_rotors(par, u, x);
    for (i = 0; i < 3; ++i) {
        x[QUAD_X + i] = xi[i];
        x[QUAD_P + i] = omega_B[i];
    }
    phys_quat_from_euler(eta, &x[QUAD_QW]);
    if (form == QUAD_HYBRID_FRAME) {
        for (i = 0; i < 3; ++i) x[QUAD_V1 + i] = xi_dot[i];
    } else {
        double R[9];
        phys_rotation(&x[QUAD_QW], R);
        /* v_B = R^T xi_dot (R is orthogonal, eq. 7). */
        for (i = 0; i < 3; ++i)
            x[QUAD_V1 + i] = R[i] * xi_dot[0] + R[3 + i] * xi_dot[1] + R[6 + i] * xi_dot[2];
    }
}

/* The true specific force f_B = R^T (xi_ddot - g_E) [m/s^2], g_E = [0 0 -g]: what an ideal
 * accelerometer at the centre of gravity reads (hover [0 0 +g], free fall [0 0 0]). xi_ddot
 * comes from the derivative the state is integrated with: eq. (27)'s rows directly, or in eq.
 * (24) from xi_ddot = R (v_B_dot + omega_B x v_B). A vehicle that the ground carries (at rest
 * on it, as phys_ground_contact leaves it) does not accelerate: f_B = R^T [0 0 g]. */
PHYS_INLINE void phys_specific_force_of(const QuadParams *par, QuadFormulation form,
                                        QuadFeatures f, const QuadControls *u,
                                        const double x[QUAD_NX], double f_B[3])
{
    QuadInverses inv;
    double dx[QUAD_NX], R[9], a[3];
    int i;
    phys_rotation(&x[QUAD_QW], R);
    if (f.ground && x[QUAD_Z] <= 0.0 && phys_ground_lift(par, f, u, x, R) <= 0.0) {
        for (i = 0; i < 3; ++i) f_B[i] = par->g * R[6 + i];
        return;
    }
    phys_inverses(par, &inv);
    phys_rates(par, &inv, form, f, u, x, dx);
    if (form == QUAD_HYBRID_FRAME) {
        /* R^T (xi_ddot + [0 0 g]) */
        a[0] = dx[QUAD_V1];
        a[1] = dx[QUAD_V2];
        a[2] = dx[QUAD_V3] + par->g;
        for (i = 0; i < 3; ++i) f_B[i] = R[i] * a[0] + R[3 + i] * a[1] + R[6 + i] * a[2];
    } else {
        /* v_B_dot + omega_B x v_B + R^T [0 0 g] */
        const double p = x[QUAD_P], q = x[QUAD_Q], r = x[QUAD_R];
        const double vu = x[QUAD_V1], vv = x[QUAD_V2], vw = x[QUAD_V3];
        f_B[0] = dx[QUAD_V1] + (q * vw - r * vv) + par->g * R[6];
        f_B[1] = dx[QUAD_V2] + (r * vu - p * vw) + par->g * R[7];
        f_B[2] = dx[QUAD_V3] + (p * vv - q * vu) + par->g * R[8];
    }
    /* A finite state can still have a thrust over a near-zero mass (1e-306 kg) that
     * overflows: the force is then reported at the end of the range, and an infinite thrust
     * times an axis it has no part along (0 * inf) as none, never as inf or NaN. */
    for (i = 0; i < 3; ++i) f_B[i] = isnan(f_B[i]) ? 0.0 : phys_capped(f_B[i]);
}

/* The same, f the features of par and u (phys_specific_force_of takes them as given, so that
 * a loop over lanes with constant features vectorises). */
PHYS_INLINE void phys_specific_force(const QuadParams *par, QuadFormulation form,
                                     const QuadControls *u, const double x[QUAD_NX],
                                     double f_B[3])
{
    phys_specific_force_of(par, form, phys_features(par, u), u, x, f_B);
}

/* The outputs that are the state's alone, X .. qz of QuadOutputs, with the Euler angles eta
 * of its quaternion (phys_euler_from_quat): what a trajectory of the pose needs. */
PHYS_INLINE void phys_state_outputs(QuadFormulation form, const double x[QUAD_NX],
                                    const QuadEuler *eta, QuadOutputs *out)
{
    double xi_dot[3], v_B[3];
    /* q and -q are the same attitude; report the one with qw >= 0. */
    const double sign = x[QUAD_QW] < 0.0 ? -1.0 : 1.0;
    phys_velocities(form, x, xi_dot, v_B);
    out->X = x[QUAD_X];
    out->Y = x[QUAD_Y];
    out->Z = x[QUAD_Z];
    out->phi = eta->phi;
    out->theta = eta->theta;
    out->psi = eta->psi;
    out->Xdot = xi_dot[0];
    out->Ydot = xi_dot[1];
    out->Zdot = xi_dot[2];
    out->p = x[QUAD_P];
    out->q = x[QUAD_Q];
    out->r = x[QUAD_R];
    out->u = v_B[0];
    out->v = v_B[1];
    out->w = v_B[2];
    out->qw = sign * x[QUAD_QW];
    out->qx = sign * x[QUAD_QX];
    out->qy = sign * x[QUAD_QY];
    out->qz = sign * x[QUAD_QZ];
}

/* The outputs of the controls acting, U1 .. n4_actual of QuadOutputs, and the specific force
 * ax_B .. az_B that they and the state give, for features f (phys_features(par, c)). */
PHYS_INLINE void phys_rotor_outputs_of(const QuadParams *par, QuadFormulation form,
                                       QuadFeatures f, const double x[QUAD_NX],
                                       const QuadControls *c, QuadOutputs *out)
{
    const QuadControls *commanded = c; /* c becomes the controls of the actual rotors */
    const int states = f.lagging || f.motors;
    QuadControls actual;
    /* What acts on the body: the controls of the actual rotor speeds. */
    c = phys_acting_controls(par, f, c, x, &actual);
    out->U1 = c->U1;
    out->U2 = c->U2;
    out->U3 = c->U3;
    out->U4 = c->U4;
    out->n1_actual = states ? x[QUAD_N1] : c->n_cmd[0];
    out->n2_actual = states ? x[QUAD_N2] : c->n_cmd[1];
    out->n3_actual = states ? x[QUAD_N3] : c->n_cmd[2];
    out->n4_actual = states ? x[QUAD_N4] : c->n_cmd[3];
    {
        double f_B[3];
        phys_specific_force_of(par, form, f, commanded, x, f_B);
        out->ax_B = f_B[0];
        out->ay_B = f_B[1];
        out->az_B = f_B[2];
    }
}

/* The pack of a vehicle without motors, which carries no load: it rests at its start. */
PHYS_INLINE void phys_pack_at_rest(int cells, double SoC, Electrics *e)
{
    int k;
    e->E = e->V = cells * phys_cell_ocv(SoC);
    e->I = 0.0;
    for (k = 0; k < 4; ++k) e->i[k] = 0.0;
}

/* i1 .. P_batt of QuadOutputs from the electrics e at state of charge SoC. */
PHYS_INLINE void phys_pack_outputs(const Electrics *e, double SoC, QuadOutputs *out)
{
    out->i1 = e->i[0];
    out->i2 = e->i[1];
    out->i3 = e->i[2];
    out->i4 = e->i[3];
    out->V_batt = e->V;
    out->I_batt = e->I;
    out->SoC = SoC;
    out->P_batt = e->V * e->I;
}

/* The pack's outputs, i1 .. P_batt of QuadOutputs, for features f (phys_features(par, c)):
 * apart, as the battery curve is a table looked up in a loop, which no loop over lanes
 * vectorises around. */
PHYS_INLINE void phys_pack_outputs_of(const QuadParams *par, QuadFeatures f,
                                      const double x[QUAD_NX], const QuadControls *c,
                                      QuadOutputs *out)
{
    QuadControls actual;
    Electrics e;
    if (f.motors)
        phys_electrics(par, phys_acting_controls(par, f, c, x, &actual), x, &e);
    else
        phys_pack_at_rest(par->cells, x[QUAD_SOC], &e);
    phys_pack_outputs(&e, x[QUAD_SOC], out);
}

/* The outputs of the controls acting and the pack, U1 .. P_batt of QuadOutputs, and the
 * specific force ax_B .. az_B that they and the state give. */
PHYS_INLINE void phys_drive_outputs(const QuadParams *par, QuadFormulation form,
                                    const double x[QUAD_NX], const QuadControls *c,
                                    QuadOutputs *out)
{
    const QuadFeatures f = phys_features(par, c);
    phys_rotor_outputs_of(par, form, f, x, c, out);
    phys_pack_outputs_of(par, f, x, c, out);
}

PHYS_INLINE void phys_outputs(const QuadParams *par, QuadFormulation form,
                              const double x[QUAD_NX], const QuadControls *c,
                              QuadOutputs *out)
{
    QuadEuler eta;
    phys_euler_from_quat(&x[QUAD_QW], &eta);
    phys_state_outputs(form, x, &eta, out);
    phys_drive_outputs(par, form, x, c, out);
}

PHYS_INLINE int phys_state_is_finite(const double x[QUAD_NX])
{
    int i;
    for (i = 0; i < QUAD_NX; ++i)
        if (!isfinite(x[i])) return 0;
    return 1;
}

#endif
