/*
 * The controllers of ctrl_core.h: the LQR's design (the hover linearisation and its Riccati
 * equation), the two control laws and the mixer. docs/control.md derives each; the names and
 * the order of operations follow quadfmu.control so that the two agree to rounding.
 */
#include <math.h>
#include <string.h>

#include "ctrl_core.h"
#include "quad_math.h" /* sin, cos, atan2, hypot: the same bits on every C runtime */

#define CTRL_PI 3.14159265358979323846
#define RPM_PER_RAD_S (30.0 / CTRL_PI)

/* The Hamiltonian of the 12-state Riccati equation is 24 x 24. */
#define NH (2 * CTRL_NX)

double ctrl_wrap_angle(double a)
{
    double r;
    if (a > -CTRL_PI && a <= CTRL_PI) return a;
    r = fmod(CTRL_PI - a, 2.0 * CTRL_PI);
    if (r != 0.0 && r < 0.0) r += 2.0 * CTRL_PI;
    return CTRL_PI - r;
}

/* ---- the hover linearisation ---------------------------------------------------------- */

/* ω0 with m·g = 4·b·ω0² (eq. 16), rad/s. */
static double hover_omega(const CtrlParams *p) { return sqrt(p->m * p->g / (4.0 * p->b)); }

double ctrl_hover_rpm(const CtrlParams *p) { return hover_omega(p) * RPM_PER_RAD_S; }

double ctrl_max_rpm(const CtrlParams *p)
{
    return sqrt(p->thrust_to_weight) * ctrl_hover_rpm(p);
}

void ctrl_hover_model(const CtrlParams *p, double psi, double A[CTRL_NX][CTRL_NX],
                      double B[CTRL_NX][CTRL_NU], double u0[CTRL_NU])
{
    /* The hover controls from the hover rotor speeds, as eqs. (16), (18)-(20) give them. */
    const double w = ctrl_hover_rpm(p) * CTRL_PI / 30.0, w2 = w * w;
    const double gU = p->b * (w2 + w2 + w2 + w2) / p->m; /* U1/m at hover: g to rounding */
    double c, s;
    int i;
    qm_sincos(psi, &s, &c);
    memset(A, 0, sizeof(double) * CTRL_NX * CTRL_NX);
    memset(B, 0, sizeof(double) * CTRL_NX * CTRL_NU);
    u0[0] = p->b * (w2 + w2 + w2 + w2);
    u0[1] = p->b * p->l * (w2 - w2);
    u0[2] = p->b * p->l * (w2 - w2);
    u0[3] = p->d * (-w2 + w2 - w2 + w2);
    /* ξ' = ξ̇ and, level, η' = T·ω = ω (eq. 8). */
    for (i = 0; i < 3; ++i) {
        A[CX_X + i][CX_XDOT + i] = 1.0;
        A[CX_PHI + i][CX_P + i] = 1.0;
    }
    /* ξ̈ = R·e3·U1/m − g·e3 (eq. 27): tilting by φ and θ turns the thrust, the yaw ψ says
     * towards which E-frame axis. */
    A[CX_XDOT][CX_PHI] = gU * s;
    A[CX_XDOT][CX_THETA] = gU * c;
    A[CX_YDOT][CX_PHI] = -gU * c;
    A[CX_YDOT][CX_THETA] = gU * s;
    /* Z̈ = δU1/m, ṗ = δU2/Ixx, q̇ = δU3/Iyy, ṙ = δU4/Izz (eqs. 24, 27; the gyroscopic and
     * Coriolis terms are products of rates, zero at hover). */
    B[CX_ZDOT][0] = 1.0 / p->m;
    B[CX_P][1] = 1.0 / p->Ixx;
    B[CX_Q][2] = 1.0 / p->Iyy;
    B[CX_R][3] = 1.0 / p->Izz;
}

/* ---- dense linear algebra for the Riccati equation ----------------------------------------- */

/* LU decomposition with partial pivoting of the n x n matrix a (row stride NH), in place.
 * Returns 0, or 1 if a is singular; *log2det gets log2|det a| to within 0.09: |det a| =
 * f 2^e (frexp, exact), f in [0.5, 1), log2 f taken as 2 (f - 1). Not log(): the C runtimes'
 * log and exp differ in the last bit, and the scaling it serves needs no more. */
static int lu_decompose(double a[NH][NH], int n, int piv[NH], double *log2det)
{
    int i, j, k;
    long e = 0;
    double frac = 1.0;
    for (k = 0; k < n; ++k) {
        int best = k;
        for (i = k + 1; i < n; ++i)
            if (fabs(a[i][k]) > fabs(a[best][k])) best = i;
        piv[k] = best;
        if (a[best][k] == 0.0) return 1;
        if (best != k)
            for (j = 0; j < n; ++j) {
                const double t = a[k][j];
                a[k][j] = a[best][j];
                a[best][j] = t;
            }
        {
            int ek, ef;
            frac = frexp(frac * fabs(frexp(a[k][k], &ek)), &ef);
            e += ek + ef;
        }
        for (i = k + 1; i < n; ++i) {
            const double f = a[i][k] / a[k][k];
            a[i][k] = f;
            for (j = k + 1; j < n; ++j) a[i][j] -= f * a[k][j];
        }
    }
    *log2det = (double)e + 2.0 * (frac - 1.0);
    return 0;
}

/* Solves a·x = b for one right-hand side with the factors of lu_decompose. */
static void lu_solve(double lu[NH][NH], int n, const int piv[NH], double x[NH])
{
    int i, j;
    for (i = 0; i < n; ++i) {
        const double t = x[piv[i]];
        x[piv[i]] = x[i];
        x[i] = t;
    }
    for (i = 0; i < n; ++i)
        for (j = 0; j < i; ++j) x[i] -= lu[i][j] * x[j];
    for (i = n - 1; i >= 0; --i) {
        for (j = i + 1; j < n; ++j) x[i] -= lu[i][j] * x[j];
        x[i] /= lu[i][i];
    }
}

/* inv = a⁻¹ (n x n, a unchanged); returns non-zero if a is singular. *log2det: as lu_decompose. */
static int invert(double a[NH][NH], int n, double inv[NH][NH], double *log2det)
{
    double lu[NH][NH], col[NH];
    int piv[NH], i, j;
    memcpy(lu, a, sizeof lu);
    if (lu_decompose(lu, n, piv, log2det)) return 1;
    for (j = 0; j < n; ++j) {
        for (i = 0; i < n; ++i) col[i] = i == j ? 1.0 : 0.0;
        lu_solve(lu, n, piv, col);
        for (i = 0; i < n; ++i) inv[i][j] = col[i];
    }
    return 0;
}

/* The matrix sign function of the Hamiltonian by Newton's iteration with determinant
 * scaling, Z ← (c·Z + (c·Z)⁻¹)/2, c = |det Z|^(−1/n) to the nearest power of 2 (exact to
 * multiply by, and the same on every C runtime; scaling needs only the order of magnitude).
 * Returns 0 once converged. */
static int matrix_sign(double Z[NH][NH])
{
    double inv[NH][NH], log2det, last = HUGE_VAL;
    int it, i, j, scaled = 1;
    for (it = 0; it < 100; ++it) {
        double c, diff = 0.0, size = 0.0;
        if (invert(Z, NH, inv, &log2det)) return 1;
        /* Scaling speeds up the first iterations; near convergence it only adds rounding. */
        c = scaled ? ldexp(1.0, (int)floor(0.5 - (double)log2det / NH)) : 1.0;
        for (i = 0; i < NH; ++i)
            for (j = 0; j < NH; ++j) {
                const double z = 0.5 * (c * Z[i][j] + inv[i][j] / c);
                diff = fmax(diff, fabs(z - Z[i][j]));
                size = fmax(size, fabs(z));
                Z[i][j] = z;
            }
        if (!isfinite(diff)) return 1;
        if (!scaled && (diff <= 1e-13 * size || diff >= last)) return 0;
        if (diff <= 1e-3 * size) scaled = 0; /* quadratic convergence from here */
        last = scaled ? HUGE_VAL : diff;
    }
    return 1;
}

int ctrl_design_lqr(const CtrlParams *p, double psi, CtrlGain *gain)
{
    double A[CTRL_NX][CTRL_NX], B[CTRL_NX][CTRL_NU], u0[CTRL_NU], Rinv[CTRL_NU];
    double H[NH][NH], M[NH][NH], N[CTRL_NX][CTRL_NX], S[CTRL_NX][CTRL_NX];
    double log2det;
    int piv[NH], i, j, k;
    const double scale_u[CTRL_NU] = {p->m, p->Ixx, p->Iyy, p->Izz};

    ctrl_hover_model(p, psi, A, B, u0);
    for (k = 0; k < CTRL_NU; ++k) {
        /* R = diag(1/(a_k·mass_k)²): the controls weighted by the accelerations they cause. */
        const double r = p->dev_u[k] * scale_u[k];
        Rinv[k] = r * r;
    }
    /* H = [[A, −B·R⁻¹·Bᵀ], [−Q, −Aᵀ]], Q = diag(1/dev_x²). */
    memset(H, 0, sizeof H);
    for (i = 0; i < CTRL_NX; ++i)
        for (j = 0; j < CTRL_NX; ++j) {
            double g = 0.0;
            for (k = 0; k < CTRL_NU; ++k) g += B[i][k] * Rinv[k] * B[j][k];
            H[i][j] = A[i][j];
            H[i][CTRL_NX + j] = -g;
            H[CTRL_NX + i][CTRL_NX + j] = -A[j][i];
        }
    for (i = 0; i < CTRL_NX; ++i)
        H[CTRL_NX + i][i] = -1.0 / (p->dev_x[i] * p->dev_x[i]);
    if (matrix_sign(H)) return 1;

    /* The stable invariant subspace is the range of [I; S] = null(W + I), W = sign(H):
     * [W12; W22 + I]·S = −[W11 + I; W21], solved in the least-squares sense through the
     * normal equations (the 24 x 12 system has full column rank). */
    memset(M, 0, sizeof M);
    for (i = 0; i < CTRL_NX; ++i)
        for (j = 0; j < CTRL_NX; ++j) {
            double mm = 0.0, mn = 0.0;
            for (k = 0; k < NH; ++k) {
                const double ai = H[k][CTRL_NX + i] + (k == CTRL_NX + i ? 1.0 : 0.0);
                const double aj = H[k][CTRL_NX + j] + (k == CTRL_NX + j ? 1.0 : 0.0);
                const double bj = H[k][j] + (k == j ? 1.0 : 0.0);
                mm += ai * aj;
                mn -= ai * bj;
            }
            M[i][j] = mm;
            N[i][j] = mn;
        }
    if (lu_decompose(M, CTRL_NX, piv, &log2det)) return 1;
    for (j = 0; j < CTRL_NX; ++j) {
        double col[NH];
        for (i = 0; i < CTRL_NX; ++i) col[i] = N[i][j];
        lu_solve(M, CTRL_NX, piv, col);
        for (i = 0; i < CTRL_NX; ++i) S[i][j] = col[i];
    }
    /* K = R⁻¹·Bᵀ·S with S symmetrised. */
    for (k = 0; k < CTRL_NU; ++k)
        for (j = 0; j < CTRL_NX; ++j) {
            double v = 0.0;
            for (i = 0; i < CTRL_NX; ++i) v += B[i][k] * 0.5 * (S[i][j] + S[j][i]);
            if (!isfinite(v)) return 1;
            gain->K[k][j] = Rinv[k] * v;
        }
    memcpy(gain->u0, u0, sizeof u0);
    gain->psi = psi;
    return 0;
}

/* ---- the mixer -------------------------------------------------------------------------- */

/* ω1²..ω4² that give U (eqs. 16, 18-20 solved for ω²), before any limit. */
static void omega_squared(const CtrlParams *p, const double U[4], double w2[4])
{
    const double b = p->b, bl = p->b * p->l, d = p->d;
    w2[0] = U[0] / (4 * b) - U[2] / (2 * bl) - U[3] / (4 * d);
    w2[1] = U[0] / (4 * b) - U[1] / (2 * bl) + U[3] / (4 * d);
    w2[2] = U[0] / (4 * b) + U[2] / (2 * bl) - U[3] / (4 * d);
    w2[3] = U[0] / (4 * b) + U[1] / (2 * bl) + U[3] / (4 * d);
}

static double clip(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

/* Yaw gives way first: U4 cut back until every ω² lies in [0, top] (quadfmu.control.limit_yaw). */
static void limit_yaw(const CtrlParams *p, double U[4], double top)
{
    static const double sign[4] = {-1.0, 1.0, -1.0, 1.0};
    const double U0[4] = {U[0], U[1], U[2], 0.0};
    double base[4], low = -HUGE_VAL, high = HUGE_VAL, y;
    int i;
    omega_squared(p, U0, base);
    for (i = 0; i < 4; ++i) {
        low = fmax(low, sign[i] > 0 ? -base[i] : base[i] - top);
        high = fmin(high, sign[i] > 0 ? top - base[i] : base[i]);
    }
    y = U[3] / (4.0 * p->d);
    if (low > high)
        U[3] = 0.0;
    else if (y < low || y > high)
        U[3] = 4.0 * p->d * clip(y, low, high);
}

/* ---- the control laws ------------------------------------------------------------------- */

/* (x, y) turned by the angle whose cosine and sine are c and s. */
static void rotate(double *x, double *y, double c, double s)
{
    const double x0 = *x, y0 = *y;
    *x = c * x0 - s * y0;
    *y = s * x0 + c * y0;
}

/* The error x − x_s as the LQR sees it (docs/control.md, "Any setpoint"): the yaw error
 * wrapped; the horizontal position and velocity errors turned by ψ_s − ψ, from the E-frame
 * into the frame the gain was designed in at the setpoint's yaw, so that the gain tilts the
 * vehicle about the axes it has now; and the position error cut back where the velocity it
 * asks for, v_ref = −K_v⁻¹·K_p·e (K_p, K_v: the gain's position and velocity columns of the
 * rows that act on them), would exceed the cruise speeds. Near the setpoint it is x − x_s. */
static void lqr_error(const CtrlParams *p, const CtrlGain *gain, const double x[CTRL_NX],
                      const double ref[4], double e[CTRL_NX])
{
    const double(*K)[CTRL_NX] = gain->K;
    double c, s, a0, a1, det, v0, v1, speed, vz;
    int i;
    for (i = 0; i < CTRL_NX; ++i) e[i] = x[i];
    for (i = 0; i < 3; ++i) e[i] = x[i] - ref[i];
    e[CX_PSI] = ctrl_wrap_angle(x[CX_PSI] - ref[3]);
    qm_sincos(-e[CX_PSI], &s, &c);
    rotate(&e[CX_X], &e[CX_Y], c, s);
    rotate(&e[CX_XDOT], &e[CX_YDOT], c, s);
    /* Horizontal: rows U2, U3; the velocity the position error asks for, and its size. */
    a0 = K[1][CX_X] * e[CX_X] + K[1][CX_Y] * e[CX_Y];
    a1 = K[2][CX_X] * e[CX_X] + K[2][CX_Y] * e[CX_Y];
    det = K[1][CX_XDOT] * K[2][CX_YDOT] - K[1][CX_YDOT] * K[2][CX_XDOT];
    v0 = -(K[2][CX_YDOT] * a0 - K[1][CX_YDOT] * a1) / det;
    v1 = -(K[1][CX_XDOT] * a1 - K[2][CX_XDOT] * a0) / det;
    speed = qm_hypot(v0, v1);
    if (speed > p->cruise_xy) {
        e[CX_X] *= p->cruise_xy / speed;
        e[CX_Y] *= p->cruise_xy / speed;
    }
    /* Vertical: row U1. */
    vz = fabs(K[0][CX_Z] * e[CX_Z] / K[0][CX_ZDOT]);
    if (vz > p->cruise_z) e[CX_Z] *= p->cruise_z / vz;
}

static void lqr_law(const CtrlParams *p, const CtrlGain *gain, const double x[CTRL_NX],
                    const double ref[4], double U[4])
{
    double e[CTRL_NX];
    int i, k;
    lqr_error(p, gain, x, ref, e);
    for (k = 0; k < CTRL_NU; ++k) {
        double v = 0.0;
        for (i = 0; i < CTRL_NX; ++i) v += gain->K[k][i] * e[i];
        U[k] = gain->u0[k] - v;
    }
}

static void pid_law(const CtrlParams *p, const CtrlMemory *memory, double t,
                    const double x[CTRL_NX], const double ref[4], double U[4], CtrlMemory *next)
{
    const CtrlLoop *loops[3] = {&p->horizontal, &p->horizontal, &p->vertical};
    const double phi = x[CX_PHI], theta = x[CX_THETA], psi = x[CX_PSI];
    double dt, a[3], fz, cp, sp, fx, fy, theta_s, phi_s;
    int i;
    *next = *memory;
    dt = memory->has_t_last ? fmax(t - memory->t_last, 0.0) : 0.0;
    next->t_last = t;
    next->has_t_last = 1;
    for (i = 0; i < 3; ++i) {
        const CtrlLoop *L = loops[i];
        const double error = ref[i] - x[CX_X + i];
        double integral = 0.0;
        if (L->ki != 0.0) {
            const double limit = L->integral_limit / L->ki;
            if (fabs(error) < L->integral_zone) next->integral[i] += error * dt;
            next->integral[i] = clip(next->integral[i], -limit, limit);
            integral = L->ki * next->integral[i];
        }
        a[i] = L->kp * error + integral - L->kd * x[CX_XDOT + i];
    }
    /* Thrust direction in the yaw frame, then the attitude that points e3 along it (eq. 7). */
    fz = fmax(p->g + a[2], 0.1 * p->g); /* never ask to point the thrust downwards */
    qm_sincos(psi, &sp, &cp);
    fx = cp * a[0] + sp * a[1];
    fy = -sp * a[0] + cp * a[1];
    theta_s = clip(qm_atan2(fx, fz), -p->max_tilt, p->max_tilt);
    phi_s = clip(qm_atan2(-fy, qm_hypot(fx, fz)), -p->max_tilt, p->max_tilt);
    U[0] = p->m * fz / fmax(qm_cos(phi) * qm_cos(theta), 0.5);
    U[1] = p->Ixx * (p->attitude.kp * (phi_s - phi) - p->attitude.kd * x[CX_P]);
    U[2] = p->Iyy * (p->attitude.kp * (theta_s - theta) - p->attitude.kd * x[CX_Q]);
    U[3] = p->Izz * (p->yaw.kp * ctrl_wrap_angle(ref[3] - psi) - p->yaw.kd * x[CX_R]);
}

int ctrl_evaluate(const CtrlParams *p, const CtrlGain *gain, const CtrlMemory *memory,
                  double t, const double x[CTRL_NX], const double ref[4], double n[4],
                  double U_out[4], CtrlMemory *next)
{
    const double omega_max = ctrl_max_rpm(p) / RPM_PER_RAD_S, top = omega_max * omega_max;
    double U[4], asked[4], w2[4];
    int i, saturated;
    if (p->mode == CTRL_MODE_LQR) {
        *next = *memory;
        next->t_last = t;
        next->has_t_last = 1;
        lqr_law(p, gain, x, ref, U);
    } else {
        pid_law(p, memory, t, x, ref, U, next);
    }
    memcpy(asked, U, sizeof asked);
    limit_yaw(p, U, top);
    omega_squared(p, U, w2);
    saturated = U[3] != asked[3];
    for (i = 0; i < 4; ++i) {
        if (w2[i] < 0.0 || w2[i] > top) saturated = 1;
        n[i] = sqrt(clip(w2[i], 0.0, top)) * RPM_PER_RAD_S;
    }
    if (U_out != NULL) memcpy(U_out, asked, sizeof asked);
    return saturated;
}
