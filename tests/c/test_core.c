/* The model core alone, without FMI: built and run by tests/core/test_core.py.
 * Prints one line per check and exits non-zero if any fails. */
#include <math.h>
#include <stdio.h>

#include "quad_model.h"

static int failures = 0;

#define CHECK(cond, ...)                                                                    \
    do {                                                                                    \
        if (cond) {                                                                         \
            printf("ok   ");                                                                \
        } else {                                                                            \
            printf("FAIL ");                                                                \
            ++failures;                                                                     \
        }                                                                                   \
        printf(__VA_ARGS__);                                                                \
        printf("\n");                                                                       \
    } while (0)

static const double PI = 3.14159265358979323846;

static QuadParams paper_like(void)
{
    QuadParams p;
    const double w = 3760.0 * PI / 30.0;
    quad_params_defaults(&p); /* the extensions beyond the paper off */
    p.m = 1.0; p.g = 9.81; p.l = 0.25;
    p.Ixx = 0.015; p.Iyy = 0.015; p.Izz = 0.03;
    p.b = p.m * p.g / (4.0 * w * w);
    p.d = 7e-7; p.Jtp = 3e-5;
    return p;
}

static void test_controls_follow_eqs_16_to_20(void)
{
    const QuadParams p = paper_like();
    const double n[4] = {3759.0, 3761.0, 3762.0, 3758.0};
    const double k = PI / 30.0;
    QuadControls u;
    double w[4];
    int i;
    for (i = 0; i < 4; ++i) w[i] = n[i] * k;
    quad_controls(&p, n, &u);
    /* Rounding of a handful of products: a few ulps. */
    CHECK(fabs(u.U1 - p.b * (w[0]*w[0] + w[1]*w[1] + w[2]*w[2] + w[3]*w[3])) < 1e-14, "U1 eq. 16");
    CHECK(fabs(u.U2 - p.b * p.l * (w[3]*w[3] - w[1]*w[1])) < 1e-16, "U2 eq. 18");
    CHECK(fabs(u.U3 - p.b * p.l * (w[2]*w[2] - w[0]*w[0])) < 1e-16, "U3 eq. 19");
    CHECK(fabs(u.U4 - p.d * (-w[0]*w[0] + w[1]*w[1] - w[2]*w[2] + w[3]*w[3])) < 1e-16, "U4 eq. 20");
    CHECK(fabs(u.Omega - (-w[0] + w[1] - w[2] + w[3])) < 1e-12, "Omega eq. 14");
}

static void test_hover_has_zero_derivative(void)
{
    const QuadParams p = paper_like();
    const double n[4] = {3760.0, 3760.0, 3760.0, 3760.0};
    const double zero[3] = {0.0, 0.0, 0.0};
    QuadControls u;
    QuadEuler eta = {0.0, 0.0, 0.0};
    double x[QUAD_NX], dx[QUAD_NX], worst = 0.0;
    int i, form;
    quad_controls(&p, n, &u);
    for (form = QUAD_BODY_FRAME; form <= QUAD_HYBRID_FRAME; ++form) {
        quad_state_from_pose(&p, (QuadFormulation)form, zero, &eta, zero, zero, &u, x);
        quad_derivatives(&p, (QuadFormulation)form, &u, x, dx);
        for (i = 0; i < QUAD_NX; ++i) worst = fmax(worst, fabs(dx[i]));
    }
    /* m g = 4 b w^2 holds to rounding: the vertical acceleration is a few ulps of g. */
    CHECK(worst < 1e-14, "hover derivative is zero (max |dx| = %g)", worst);
}

static void test_euler_quaternion_round_trip(void)
{
    double worst = 0.0;
    int i, j, k;
    for (i = -3; i <= 3; ++i)
        for (j = -3; j <= 3; ++j)
            for (k = -3; k <= 3; ++k) {
                QuadEuler in = {i * 0.9, j * 0.45, k * 0.9}, out;
                double q[4];
                quad_quat_from_euler(&in, q);
                quad_euler_from_quat(q, &out);
                worst = fmax(worst, fabs(out.phi - in.phi));
                worst = fmax(worst, fabs(out.theta - in.theta));
                worst = fmax(worst, fabs(out.psi - in.psi));
            }
    /* atan2 of products of rounded trig values: ~1e-15 rad. */
    CHECK(worst < 1e-12, "Euler -> quaternion -> Euler round trip (max err %g rad)", worst);
}

static void test_rotation_matrix_is_eq_7(void)
{
    const QuadEuler eta = {0.3, -0.4, 1.1};
    const double cf = cos(eta.phi), sf = sin(eta.phi), ct = cos(eta.theta), st = sin(eta.theta);
    const double cp = cos(eta.psi), sp = sin(eta.psi);
    const double R7[9] = {
        cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf,
        sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf,
        -st, ct * sf, ct * cf};
    double q[4], R[9], worst = 0.0;
    int i;
    quad_quat_from_euler(&eta, q);
    quad_rotation_matrix(q, R);
    for (i = 0; i < 9; ++i) worst = fmax(worst, fabs(R[i] - R7[i]));
    CHECK(worst < 1e-15, "quaternion rotation matrix equals eq. (7) (max err %g)", worst);
}

static void test_gimbal_lock_outputs_are_defined(void)
{
    const QuadEuler eta = {0.0, PI / 2.0, 0.7};
    QuadEuler out;
    double q[4];
    quad_quat_from_euler(&eta, q);
    quad_euler_from_quat(q, &out);
    CHECK(isfinite(out.phi) && isfinite(out.theta) && isfinite(out.psi),
          "Euler angles at theta = 90 deg are finite");
    CHECK(fabs(out.theta - PI / 2.0) < 1e-7 && out.phi == 0.0 && fabs(out.psi - 0.7) < 1e-7,
          "at theta = 90 deg phi = 0 and psi carries the yaw (%g %g %g)", out.phi, out.theta,
          out.psi);
}

static void test_substep_count(void)
{
    CHECK(quad_substep_count(0.003, 0.001) == 3, "0.003 / 0.001 -> 3 sub-steps");
    CHECK(quad_substep_count(0.01, 0.001) == 10, "0.01 / 0.001 -> 10 sub-steps");
    CHECK(quad_substep_count(0.0015, 0.001) == 2, "0.0015 / 0.001 -> 2 sub-steps");
    CHECK(quad_substep_count(1e-6, 0.001) == 1, "a short step is one sub-step");
    CHECK(quad_substep_count(0.7, 0.1) == 7, "0.7 / 0.1 -> 7 sub-steps");
}

static void test_rk4_roll_is_quadratic_in_time(void)
{
    /* Constant U2 from rest: p = U2/Ixx t, phi = U2/(2 Ixx) t^2, exactly representable
     * by RK4 (a polynomial of degree <= 4), up to the quaternion's nonlinearity in
     * phi, which is exact too since rotation about a fixed axis composes linearly. */
    const QuadParams p = paper_like();
    const double n[4] = {3760.0, 3759.0, 3760.0, 3761.0};
    const double zero[3] = {0.0, 0.0, 0.0};
    QuadControls u;
    QuadEuler eta = {0.0, 0.0, 0.0}, out;
    double x[QUAD_NX];
    quad_controls(&p, n, &u);
    u.U4 = 0.0; /* isolate the roll */
    quad_state_from_pose(&p, QUAD_BODY_FRAME, zero, &eta, zero, zero, &u, x);
    quad_integrate(&p, QUAD_BODY_FRAME, &u, x, 2.0, 1e-3);
    quad_euler_from_quat(&x[QUAD_QW], &out);
    CHECK(fabs(out.phi - 0.5 * u.U2 / p.Ixx * 4.0) < 1e-12,
          "phi(2 s) = U2/(2 Ixx) t^2 (err %g rad)", out.phi - 0.5 * u.U2 / p.Ixx * 4.0);
}

static void test_any_norm_derivative_sees_only_the_attitude(void)
{
    const QuadParams p = paper_like();
    const double n[4] = {3770.0, 3750.0, 3761.0, 3758.0};
    const double xi[3] = {1.0, -2.0, 3.0}, xi_dot[3] = {0.4, -0.2, 0.1}, w[3] = {0.3, -0.5, 0.7};
    QuadEuler eta = {0.3, -0.4, 2.0};
    QuadControls u;
    double x[QUAD_NX], xs[QUAD_NX], d_unit[QUAD_NX], d_any[QUAD_NX], d_scaled[QUAD_NX];
    double worst = 0.0, radial = 0.0;
    int i;
    quad_controls(&p, n, &u);
    quad_state_from_pose(&p, QUAD_BODY_FRAME, xi, &eta, xi_dot, w, &u, x);
    quad_derivatives(&p, QUAD_BODY_FRAME, &u, x, d_unit);
    quad_derivatives_any_norm(&p, QUAD_BODY_FRAME, &u, x, d_any);
    for (i = 0; i < QUAD_NX; ++i) worst = fmax(worst, fabs(d_any[i] - d_unit[i]));
    /* On a unit quaternion only the rounding of |q| = 1 +- ulp separates the two. */
    CHECK(worst < 1e-15, "any-norm derivative = quad_derivatives on |q| = 1 (diff %g)", worst);
    for (i = 0; i < QUAD_NX; ++i) xs[i] = i >= QUAD_QW && i <= QUAD_QZ ? -3.0 * x[i] : x[i];
    quad_derivatives_any_norm(&p, QUAD_BODY_FRAME, &u, xs, d_scaled);
    worst = 0.0;
    for (i = 0; i < QUAD_QW; ++i) worst = fmax(worst, fabs(d_scaled[i] - d_unit[i]));
    /* q -> -3q is the same attitude: the physics rows agree to rounding. */
    CHECK(worst < 1e-14, "physics rows see q/|q| (diff %g)", worst);
    for (i = QUAD_QW; i <= QUAD_QZ; ++i) radial += xs[i] * d_scaled[i];
    /* q . q_dot = (1 - |q|^2) |q|^2 * gain = (1 - 9) * 9 for |q| = 3. */
    CHECK(fabs(radial - QUAD_NORM_GAIN * (1.0 - 9.0) * 9.0) < 1e-12,
          "the norm is pulled back to 1 (q.q_dot = %g)", radial);
}

/* Total angular momentum of body and rotors in the E-frame, R (I omega_B + h e_z), with
 * h = Jtp (w1 - w2 + w3 - w4) for the spins of eq. (20) (docs/conventions.md). */
static void angular_momentum_E(const QuadParams *p, const QuadControls *u,
                               const double x[QUAD_NX], double L[3])
{
    const double h = -p->Jtp * u->Omega;
    const double L_B[3] = {p->Ixx * x[QUAD_P], p->Iyy * x[QUAD_Q], p->Izz * x[QUAD_R] + h};
    double R[9];
    int i;
    quad_rotation_matrix(&x[QUAD_QW], R);
    for (i = 0; i < 3; ++i) L[i] = R[3 * i] * L_B[0] + R[3 * i + 1] * L_B[1] + R[3 * i + 2] * L_B[2];
}

/* Torque-free (b = d = g = 0) with unequal rotor speeds (Omega != 0) and a tumbling body
 * (p, q, r != 0): only the consistent gyroscopic sign conserves the angular momentum. */
static double angular_momentum_drift(QuadGyroForm form)
{
    QuadParams p = paper_like();
    const double n[4] = {3760.0, 3000.0, 3760.0, 3000.0};
    const double zero[3] = {0.0, 0.0, 0.0}, w[3] = {0.9, -0.6, 0.4};
    const QuadEuler eta = {0.2, -0.1, 0.5};
    QuadControls u;
    double x[QUAD_NX], L0[3], L[3], drift = 0.0, size;
    int k, i;
    p.b = 0.0; p.d = 0.0; p.g = 0.0;
    p.Izz = 0.025; /* an asymmetric body tumbles */
    p.gyro_form = form;
    quad_controls(&p, n, &u);
    quad_state_from_pose(&p, QUAD_BODY_FRAME, zero, &eta, zero, w, &u, x);
    angular_momentum_E(&p, &u, x, L0);
    size = sqrt(L0[0] * L0[0] + L0[1] * L0[1] + L0[2] * L0[2]);
    for (k = 0; k < 1000; ++k) {
        quad_integrate(&p, QUAD_BODY_FRAME, &u, x, 0.01, 1e-3);
        angular_momentum_E(&p, &u, x, L);
        for (i = 0; i < 3; ++i) drift = fmax(drift, fabs(L[i] - L0[i]) / size);
    }
    return drift;
}

static void test_gyroscopic_torque_conserves_angular_momentum(void)
{
    const double consistent = angular_momentum_drift(QUAD_GYRO_CONSISTENT);
    const double printed = angular_momentum_drift(QUAD_GYRO_PRINTED);
    /* RK4 at 1 ms on rates of about 1 rad/s: ~1e-13 of |L| over 10 s; 1e-9 leaves room. */
    CHECK(consistent < 1e-9, "gyro_form 1 conserves R (I w + h e_z) over 10 s (drift %g)",
          consistent);
    /* The printed sign adds 2 Jtp Omega |w| ~ 1e-2 N m s per s to a |L| of ~0.02. */
    CHECK(printed > 1e-3, "gyro_form 2 (eq. 14 as printed) does not (drift %g)", printed);
}

static void test_gyroscopic_rows_follow_the_rotor_spins(void)
{
    /* With Omega != 0 and p, q != 0 the angular rows carry +Jtp (omega_B x e_z) Omega. */
    QuadParams p = paper_like();
    const double n[4] = {3770.0, 3750.0, 3761.0, 3758.0};
    const double zero[3] = {0.0, 0.0, 0.0}, w[3] = {0.3, -0.5, 0.7};
    const QuadEuler eta = {0.0, 0.0, 0.0};
    QuadControls u;
    double x[QUAD_NX], dx[QUAD_NX], ep, eq;
    quad_controls(&p, n, &u);
    quad_state_from_pose(&p, QUAD_BODY_FRAME, zero, &eta, zero, w, &u, x);
    quad_derivatives(&p, QUAD_BODY_FRAME, &u, x, dx);
    ep = ((p.Iyy - p.Izz) * w[1] * w[2] + p.Jtp * w[1] * u.Omega + u.U2) / p.Ixx;
    eq = ((p.Izz - p.Ixx) * w[0] * w[2] - p.Jtp * w[0] * u.Omega + u.U3) / p.Iyy;
    /* A few products of order 1e-2 rad/s^2: rounding at 1e-17; the gyroscopic term itself
     * is Jtp q Omega / Ixx ~ 2e-5, so a flipped sign misses by far more than 1e-12. */
    CHECK(fabs(dx[QUAD_P] - ep) < 1e-12 && fabs(dx[QUAD_Q] - eq) < 1e-12,
          "p_dot, q_dot carry +Jtp (w_B x e_z) Omega (err %g, %g)", dx[QUAD_P] - ep,
          dx[QUAD_Q] - eq);
    p.gyro_form = QUAD_GYRO_PRINTED;
    quad_derivatives(&p, QUAD_BODY_FRAME, &u, x, dx);
    ep = ((p.Iyy - p.Izz) * w[1] * w[2] - p.Jtp * w[1] * u.Omega + u.U2) / p.Ixx;
    eq = ((p.Izz - p.Ixx) * w[0] * w[2] + p.Jtp * w[0] * u.Omega + u.U3) / p.Iyy;
    CHECK(fabs(dx[QUAD_P] - ep) < 1e-12 && fabs(dx[QUAD_Q] - eq) < 1e-12,
          "gyro_form 2: p_dot, q_dot carry eq. (14) as printed (err %g, %g)", dx[QUAD_P] - ep,
          dx[QUAD_Q] - eq);
}

static void test_rk4_step_keeps_a_unit_quaternion(void)
{
    /* A tumble in long steps: RK4 alone would change |q|^2 by ~(w h / 2)^6 / 72 ~ 1e-10 per
     * step here; the step renormalises every component, so |q| = 1 to a few ulps. */
    const QuadParams p = paper_like();
    const double n[4] = {3760.0, 3760.0, 3760.0, 3760.0};
    const double zero[3] = {0.0, 0.0, 0.0}, w[3] = {2.0, -1.5, 1.0};
    QuadEuler eta = {0.4, -0.3, 2.5};
    QuadControls u;
    double x[QUAD_NX], worst = 0.0;
    int k;
    quad_controls(&p, n, &u);
    quad_state_from_pose(&p, QUAD_BODY_FRAME, zero, &eta, zero, w, &u, x);
    for (k = 0; k < 100; ++k) {
        quad_rk4_step(&p, QUAD_BODY_FRAME, &u, x, 0.05);
        worst = fmax(worst, fabs(x[QUAD_QW] * x[QUAD_QW] + x[QUAD_QX] * x[QUAD_QX] +
                                 x[QUAD_QY] * x[QUAD_QY] + x[QUAD_QZ] * x[QUAD_QZ] - 1.0));
    }
    CHECK(worst < 1e-15, "RK4 steps of 50 ms keep |q|^2 = 1 (worst %g)", worst);
}

/* Motors (input_mode 2) with no thrust, drag or gravity: the motors' reaction to speeding
 * rotors 1 and 3 up is all the body feels, so body and rotors keep their angular momentum
 * about Z_B, Izz r + Jtp (w1 - w2 + w3 - w4). */
static void test_motor_spin_up_reaction_conserves_yaw_momentum(void)
{
    QuadParams p = paper_like();
    const double start[4] = {0.3, 0.3, 0.3, 0.3}, step[4] = {0.6, 0.3, 0.6, 0.3};
    const double zero[3] = {0.0, 0.0, 0.0};
    const QuadEuler eta = {0.0, 0.0, 0.0};
    QuadControls u;
    double x[QUAD_NX], dx[QUAD_NX], L0, L, w[4], scale, drift = 0.0, settled = 0.0;
    int k, i;
    p.b = 0.0; p.d = 0.0; p.g = 0.0;
    p.input_mode = QUAD_THROTTLE_INPUT;
    quad_controls(&p, start, &u);
    quad_state_from_pose(&p, QUAD_BODY_FRAME, zero, &eta, zero, zero, &u, x);
    quad_derivatives(&p, QUAD_BODY_FRAME, &u, x, dx);
    for (i = 0; i < 4; ++i) settled = fmax(settled, fabs(dx[QUAD_N1 + i]));
    /* The start is the torque balance's root to the last bits: rpm/s of rounding. */
    CHECK(settled < 1e-6 && x[QUAD_N1] > 1000.0,
          "input_mode 2 starts settled (n1 = %g rpm, max |n_dot| = %g rpm/s)", x[QUAD_N1],
          settled);
    quad_controls(&p, step, &u);
    for (i = 0; i < 4; ++i) w[i] = quad_rad_per_s(x[QUAD_N1 + i]);
    L0 = p.Izz * x[QUAD_R] + p.Jtp * (w[0] - w[1] + w[2] - w[3]);
    for (k = 0; k < 100; ++k) {
        quad_integrate(&p, QUAD_BODY_FRAME, &u, x, 0.01, 1e-3);
        for (i = 0; i < 4; ++i) w[i] = quad_rad_per_s(x[QUAD_N1 + i]);
        L = p.Izz * x[QUAD_R] + p.Jtp * (w[0] - w[1] + w[2] - w[3]);
        drift = fmax(drift, fabs(L - L0));
    }
    scale = p.Jtp * (w[0] + w[2]); /* the momentum rotors 1 and 3 carry after the step */
    /* RK4 at 1 ms on the motors' ~0.3 s spin-up: ~1e-12 of the exchanged momentum. */
    CHECK(drift < 1e-9 * scale && fabs(x[QUAD_R]) > 1e-2,
          "the motors' reaction yaws the body: Izz r + Jtp sum s w kept (r = %g rad/s, "
          "drift %g of %g)", x[QUAD_R], drift, scale);
}

int main(void)
{
    test_controls_follow_eqs_16_to_20();
    test_hover_has_zero_derivative();
    test_euler_quaternion_round_trip();
    test_rotation_matrix_is_eq_7();
    test_gimbal_lock_outputs_are_defined();
    test_substep_count();
    test_rk4_roll_is_quadratic_in_time();
    test_any_norm_derivative_sees_only_the_attitude();
    test_gyroscopic_torque_conserves_angular_momentum();
    test_gyroscopic_rows_follow_the_rotor_spins();
    test_rk4_step_keeps_a_unit_quaternion();
    test_motor_spin_up_reaction_conserves_yaw_momentum();
    printf("%d failed\n", failures);
    return failures == 0 ? 0 : 1;
}
