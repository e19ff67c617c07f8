/*
 * atan2, sin, cos, hypot, log and exp written out in IEEE double arithmetic (+, -, *, / and sqrt, each
 * correctly rounded by IEEE 754, plus fabs and signbit, which only move bits), so that every
 * platform, compiler and C runtime gives the same bits. The C runtimes do not: glibc's and
 * the UCRT's (wine's) differ in the last bit for some 3% of sines and cosines, 18% of atan2
 * and 14% of hypot (python tests/core/test_quad_math.py --libm), and the FMU's and the batch
 * library's outputs would differ with them.
 *
 * Each function carries its argument reduction and its leading terms in double-double (an
 * unevaluated sum hi + lo of two doubles, ~106 bits: Knuth's TwoSum, Dekker's exact product
 * by Veltkamp's splitting), takes the bulk of the value from a table of hi + lo constants
 * (computed with mpmath by tests/support/quad_math_tables.py) and a short Taylor polynomial in double
 * for the small rest, and rounds once at the end. Their error before that rounding is some
 * 2^-66 of the result, so the results are correctly rounded but in rare cases (measured by
 * tests/core/test_quad_math.py: below 0.5001 ulp).
 *
 * Compile without contraction (-ffp-contract=off): a fused multiply-add would change the
 * bits and break the error-free transformations below.
 */
#ifndef QUAD_MATH_H
#define QUAD_MATH_H

#include <math.h> /* fabs, signbit, sqrt, floor, frexp, ldexp, HUGE_VAL: exact on every
                   * C runtime */

typedef struct {
    double hi, lo;
} QmDD;

/* a + b = s.hi + s.lo exactly, for any a, b (Knuth). */
static inline QmDD qm_two_sum(double a, double b)
{
    const double s = a + b, bb = s - a;
    QmDD r;
    r.hi = s;
    r.lo = (a - (s - bb)) + (b - bb);
    return r;
}

/* The same when |a| >= |b| (or a == 0), in fewer operations (Dekker). */
static inline QmDD qm_fast_two_sum(double a, double b)
{
    const double s = a + b;
    QmDD r;
    r.hi = s;
    r.lo = b - (s - a);
    return r;
}

/* a = hi + lo with hi on 26 bits, lo on 26 (Veltkamp), |a| < 2^995. */
static inline void qm_split(double a, double *hi, double *lo)
{
    const double t = 134217729.0 * a; /* 2^27 + 1 */
    *hi = t - (t - a);
    *lo = a - *hi;
}

/* a * b = p.hi + p.lo exactly unless the partial products underflow (Dekker). */
static inline QmDD qm_two_prod(double a, double b)
{
    double ah, al, bh, bl;
    QmDD p;
    qm_split(a, &ah, &al);
    qm_split(b, &bh, &bl);
    p.hi = a * b;
    p.lo = ((ah * bh - p.hi) + ah * bl + al * bh) + al * bl;
    return p;
}

/* The same two doubles in two operations where the target fuses a multiply and an add (the
 * batch library's x86-64-v3 lane loops): fma(a, b, -hi) rounds once, and a * b - hi is a
 * double, so it is exact. Only for qm_atan2_try, whose rounding test decides its results
 * whatever its last bits: the FMUs' code keeps Dekker's product everywhere. */
static inline QmDD qm_two_prod_fused(double a, double b)
{
#if defined(__FMA__)
    QmDD p;
    p.hi = a * b;
    p.lo = fma(a, b, -p.hi);
    return p;
#else
    return qm_two_prod(a, b);
#endif
}

static inline QmDD qm_dd(double hi, double lo)
{
    QmDD r;
    r.hi = hi;
    r.lo = lo;
    return r;
}

static inline QmDD qm_neg(QmDD a) { return qm_dd(-a.hi, -a.lo); }

/* a + b to ~2^-104 relative, whatever the signs. */
static inline QmDD qm_add(QmDD a, QmDD b)
{
    QmDD s = qm_two_sum(a.hi, b.hi);
    const QmDD t = qm_two_sum(a.lo, b.lo);
    s = qm_fast_two_sum(s.hi, s.lo + t.hi);
    return qm_fast_two_sum(s.hi, s.lo + t.lo);
}

/* a + b when |a.hi| >= |b.hi| (or a = 0) and the sum is not much smaller than a: the
 * quadrant corrections, the table's point plus the rest, the sums of products below. */
static inline QmDD qm_add_fast(QmDD a, QmDD b)
{
    const QmDD s = qm_fast_two_sum(a.hi, b.hi);
    return qm_fast_two_sum(s.hi, s.lo + (a.lo + b.lo));
}

static inline QmDD qm_mul(QmDD a, QmDD b)
{
    const QmDD p = qm_two_prod(a.hi, b.hi);
    return qm_fast_two_sum(p.hi, p.lo + (a.hi * b.lo + a.lo * b.hi));
}

/* a / b; with `fused`, its exact product through qm_two_prod_fused. */
#define QM_DIV_BODY(prod) \
    const double q = a.hi / b.hi; \
    const QmDD p = prod(q, b.hi); \
    /* a - q b, of which a.hi - p.hi is exact (Sterbenz: p.hi is within an ulp of a.hi). */ \
    return qm_fast_two_sum(q, (((a.hi - p.hi) - p.lo) + (a.lo - q * b.lo)) / b.hi);

static inline QmDD qm_div(QmDD a, QmDD b) { QM_DIV_BODY(qm_two_prod) }

static inline QmDD qm_div_fused(QmDD a, QmDD b) { QM_DIV_BODY(qm_two_prod_fused) }

/* ---- atan2 -------------------------------------------------------------------------------- */

/* atan(k/64), k = 0..64, as hi + lo. */
static const double QM_ATAN[65][2] = {
    {0x0.0p+0, 0x0.0p+0},
    {0x1.fff555bbb729bp-7, -0x1.220c39d4dff50p-61},
    {0x1.ffd55bba97625p-6, -0x1.5ec431444912cp-60},
    {0x1.7fb818430da2ap-5, -0x1.86ef8f794f105p-63},
    {0x1.ff55bb72cfdeap-5, -0x1.c934d86d23f1dp-60},
    {0x1.3f59f0e7c559dp-4, 0x1.ac4ce285df847p-58},
    {0x1.7ee182602f10fp-4, -0x1.cfb654c0c3d98p-58},
    {0x1.be39ebe6f07c3p-4, 0x1.f7b8f29a05987p-58},
    {0x1.fd5ba9aac2f6ep-4, -0x1.cd37686760c17p-59},
    {0x1.1e1fafb043727p-3, -0x1.b485914dacf8cp-59},
    {0x1.3d6eee8c6626cp-3, 0x1.61a3b0ce9281bp-57},
    {0x1.5c9811e3ec26ap-3, -0x1.054ab2c010f3dp-58},
    {0x1.7b97b4bce5b02p-3, 0x1.347b0b4f881cap-58},
    {0x1.9a6a8e96c8626p-3, 0x1.cf601e7b4348ep-59},
    {0x1.b90d7529260a2p-3, 0x1.17b10d2e0e5abp-61},
    {0x1.d77d5df205736p-3, 0x1.c648d1534597ep-57},
    {0x1.f5b75f92c80ddp-3, 0x1.8ab6e3cf7afbdp-57},
    {0x1.09dc597d86362p-2, 0x1.62e47390cb865p-56},
    {0x1.18bf5a30bf178p-2, 0x1.30ca4748b1bf9p-57},
    {0x1.278372057ef46p-2, -0x1.077cdd36dfc81p-56},
    {0x1.362773707ebccp-2, -0x1.963a544b672d8p-57},
    {0x1.44aa436c2af0ap-2, -0x1.5d5e43c55b3bap-56},
    {0x1.530ad9951cd4ap-2, -0x1.2566480884082p-57},
    {0x1.614840309cfe2p-2, -0x1.a725715711f00p-56},
    {0x1.6f61941e4def1p-2, -0x1.c63aae6f6e918p-56},
    {0x1.7d5604b63b3f7p-2, 0x1.69c885c2b249ap-56},
    {0x1.8b24d394a1b25p-2, 0x1.b6d0ba3748fa8p-56},
    {0x1.98cd5454d6b18p-2, 0x1.9e6c988fd0a77p-56},
    {0x1.a64eec3cc23fdp-2, -0x1.24dec1b50b7ffp-56},
    {0x1.b3a911da65c6cp-2, 0x1.ae187b1ca5040p-56},
    {0x1.c0db4c94ec9f0p-2, -0x1.cc1ce70934c34p-56},
    {0x1.cde53432c1351p-2, -0x1.a2cfa4418f1adp-56},
    {0x1.dac670561bb4fp-2, 0x1.a2b7f222f65e2p-56},
    {0x1.e77eb7f175a34p-2, 0x1.0e53dc1bf3435p-56},
    {0x1.f40dd0b541418p-2, -0x1.a3992dc382a23p-57},
    {0x1.0039c73c1a40cp-1, -0x1.b32c949c9d593p-55},
    {0x1.0657e94db30d0p-1, -0x1.d5b495f6349e6p-56},
    {0x1.0c6145b5b43dap-1, 0x1.974fa13b5404fp-58},
    {0x1.1255d9bfbd2a9p-1, -0x1.2bdaee1c0ee35p-58},
    {0x1.1835a88be7c13p-1, 0x1.c621cec00c301p-55},
    {0x1.1e00babdefeb4p-1, -0x1.928df287a668fp-58},
    {0x1.23b71e2cc9e6ap-1, 0x1.c421c9f38224ep-57},
    {0x1.2958e59308e31p-1, -0x1.09e73b0c6c087p-56},
    {0x1.2ee628406cbcap-1, 0x1.c5d5e9ff0cf8dp-55},
    {0x1.345f01cce37bbp-1, 0x1.1021137c71102p-55},
    {0x1.39c391cd4171ap-1, -0x1.2304331d8bf46p-55},
    {0x1.3f13fb89e96f4p-1, 0x1.ecf8b492644f0p-56},
    {0x1.445065b795b56p-1, -0x1.f76d0163f79c8p-56},
    {0x1.4978fa3269ee1p-1, 0x1.2419a87f2a458p-56},
    {0x1.4e8de5bb6ec04p-1, 0x1.4a33dbeb3796cp-55},
    {0x1.538f57b89061fp-1, -0x1.1bb74abda520cp-55},
    {0x1.587d81f732fbbp-1, -0x1.5e5c9d8c5a950p-56},
    {0x1.5d58987169b18p-1, 0x1.0028e4bc5e7cap-57},
    {0x1.6220d115d7b8ep-1, -0x1.2b785350ee8c1p-57},
    {0x1.66d663923e087p-1, -0x1.6ea6febe8bbbap-56},
    {0x1.6b798920b3d99p-1, -0x1.a80386188c50ep-55},
    {0x1.700a7c5784634p-1, -0x1.8c34d25aadef6p-56},
    {0x1.748978fba8e0fp-1, 0x1.7b2a6165884a1p-59},
    {0x1.78f6bbd5d315ep-1, 0x1.406a089803740p-55},
    {0x1.7d528289fa093p-1, 0x1.560821e2f3aa9p-55},
    {0x1.819d0b7158a4dp-1, -0x1.bf76229d3b917p-56},
    {0x1.85d69576cc2c5p-1, 0x1.6b66e7fc8b8c3p-57},
    {0x1.89ff5ff57f1f8p-1, -0x1.55b9a5e177a1bp-55},
    {0x1.8e17aa99cc05ep-1, -0x1.ec182ab042f61p-56},
    {0x1.921fb54442d18p-1, 0x1.1a62633145c07p-55},
};

static const QmDD QM_PI = {0x1.921fb54442d18p+1, 0x1.1a62633145c07p-53};
static const QmDD QM_PI_2 = {0x1.921fb54442d18p+0, 0x1.1a62633145c07p-54};

/* atan(n/d) for 0 <= n <= d, d > 0 or both 0: atan(n/d) = atan(c) + atan(r), c = k/64 the
 * table point nearest n/d and r = (n - c d)/(d + c n), |r| <= 1/128, in double-double. The
 * series of atan(r) after r is below 2^-16 of r, so its rounding in double is ~2^-68 of the
 * result; its first dropped term (r^11/11) ~2^-73. */
static inline QmDD qm_atan_ratio(double n, double d)
{
    const double q = d > 0.0 ? n / d : 0.0;
    double s, c, r2, p;
    QmDD num, den, r;
    int k;
    /* atan q = q (1 - q^2/3 ...): below 2^-600 the q^2 term is 2^-1200 of q. q may be
     * subnormal here: n / d rounds it. */
    if (q < 0x1p-600) return qm_dd(q, 0.0);
    /* Scaled by a power of 2 (exactly) so that Dekker's partial products stay normal. */
    s = d > 0x1p500 ? 0x1p-600 : d < 0x1p-300 ? 0x1p800 : 1.0;
    n *= s;
    d *= s;
    /* k = round(64 q) from the exact floor(128 q): q * 64 + 0.5 would round up to 1 just
     * below 1/128, where c d is then more than twice n and n - c d not exact. */
    k = ((int)(q * 128.0) + 1) / 2;
    c = k * (1.0 / 64.0);
    /* n - c d exactly: c d as two doubles, n - its hi exact by Sterbenz (q/c is in [1/2, 2]). */
    num = qm_two_prod(c, d);
    num = qm_two_sum(n - num.hi, -num.lo);
    den = qm_two_prod(c, n); /* c n <= d */
    den = qm_add_fast(qm_dd(d, 0.0), den);
    r = qm_div(num, den);
    r2 = r.hi * r.hi;
    p = r2 * (-1.0 / 3.0 + r2 * (1.0 / 5.0 + r2 * (-1.0 / 7.0 + r2 * (1.0 / 9.0))));
    r = qm_fast_two_sum(r.hi, r.lo + r.hi * p);
    return qm_add_fast(qm_dd(QM_ATAN[k][0], QM_ATAN[k][1]), r); /* exact for k = 0 */
}

/* atan2(y, x) as C99 Annex F defines it, signed zeros, infinities and NaN included:
 * atan2(+-0, -0) = +-pi, atan2(+-0, +0) = +-0, atan2(+-y, -inf) = +-pi, ... */
static inline double qm_atan2(double y, double x)
{
    const int x_negative = signbit(x) != 0, y_negative = signbit(y) != 0;
    double ax = fabs(x), ay = fabs(y), r;
    QmDD a;
    if (x != x || y != y) return x + y;
    /* Infinities: the angle is that of (+-1, +-1), (+-1, 0) or (0, +-1). */
    if (ax == HUGE_VAL || ay == HUGE_VAL) {
        const int x_inf = ax == HUGE_VAL, y_inf = ay == HUGE_VAL;
        ax = x_inf ? 1.0 : y_inf ? 0.0 : ax;
        ay = y_inf ? 1.0 : 0.0;
        if (x_inf && y_inf) ax = ay = 1.0;
    }
    {
        /* The ratio below 1 keeps the series short: atan(y/x) = pi/2 - atan(x/y); x < 0
         * turns the angle a into pi - a. So the result is base +- a: 0 + a, pi/2 - a,
         * pi/2 + a (x < 0) or pi - a (x < 0), chosen by selects rather than branches, which
         * random quadrants would mispredict. */
        const int swap = ay > ax;
        const double sign_a = swap != x_negative ? -1.0 : 1.0;
        const QmDD base = qm_dd(swap ? QM_PI_2.hi : x_negative ? QM_PI.hi : 0.0,
                                swap ? QM_PI_2.lo : x_negative ? QM_PI.lo : 0.0);
        a = qm_atan_ratio(swap ? ax : ay, swap ? ay : ax);
        a = qm_add_fast(base, qm_dd(sign_a * a.hi, sign_a * a.lo));
    }
    r = a.hi + a.lo; /* the one rounding */
    return (y_negative ? -1.0 : 1.0) * r;
}

/* The bound, relative to the result, on how far qm_atan2_try's unrounded hi + lo and
 * qm_atan2's may each be from atan2 itself: 2^-66 each (the analysis above: the series'
 * rounding and its first dropped term, the table's hi + lo; for qm_atan2_try at most
 * 2^-65.7 measured against libquadmath's atan2q over 12 million arguments, table points and
 * halfway points between them included), so the two are within 2^-64.8 of each other; taken
 * 7 times over (2^-60, 56 times over, sent four times as many arguments to qm_atan2: 1 in 93
 * of a flight's rotation entries against 1 in 400). Where the interval this wide about
 * hi + lo holds no point halfway between two doubles, both round to the same double. */
#define QM_ATAN2_TRY_BOUND 0x1p-62

/* atan2(y, x) with qm_atan2's bits, fast: without its branches (a loop over a block's lanes
 * vectorises) and with cheaper exact products, then a rounding test. In two parts, so that a
 * loop over lanes may look the table up in a loop of its own (a gather, which GCC does not
 * vectorise beside the selects): qm_atan2_try_point, the table point k (as a double, which
 * the rest takes without a conversion); qm_atan2_try_at, the rest, given QM_ATAN[k].
 * qm_atan2_try is both. Returns 1 with the result in *out if the
 * test decides it; 0 if not, or if the arguments are not ordinary (zero both, infinite,
 * NaN, or so large or small that qm_atan2 scales them), and then *out is to be discarded
 * for qm_atan2(y, x). */
static inline double qm_atan2_try_point(double y, double x)
{
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double q = (swap ? ax : ay) / (swap ? ay : ax);
    /* 64 q rounded to an integer (adding 2^52 leaves no bits below the point; any rounding
     * will do, for |q - k/64| <= 1/128), of q in [0, 1], or of 0 when q is NaN (0 / 0, inf /
     * inf): the point stays in the table whatever the arguments. */
    return ((q <= 1.0 ? q : 0.0) * 64.0 + 0x1p52) - 0x1p52;
}

static inline int qm_atan2_try_at(double y, double x, double k, double atan_hi,
                                  double atan_lo, double *out)
{
    const int x_negative = copysign(1.0, x) < 0.0;
    const double ax = fabs(x), ay = fabs(y);
    const int swap = ay > ax;
    const double n = swap ? ax : ay, d = swap ? ay : ax;
    /* NaN fails every comparison, infinity the second; & rather than &&, which would be
     * branches. */
    const int ordinary = (d >= 0x1p-300) & (d <= 0x1p500) & ((n == 0.0) | (n >= 0x1p-400));
    const double c = k * (1.0 / 64.0);
    const double sign_a = swap != x_negative ? -1.0 : 1.0;
    double r_hi, r_lo, r2, p, lo, e;
    QmDD s, sum;
#if defined(__FMA__)
    {
        /* Fused, num = n - c d and den = d + c n exactly, in one and three operations. With
         * u = ulp(d): c d = k d / 64 is a multiple of u/64, and so is n where k >= 2 (n >=
         * 3d/128); |n - c d| <= (1/128 + 2^-53) d < 2^53 u/64, so n - c d is a double, which
         * the fused multiply-add returns unrounded. (k = 0: num = n; k = 1: c d = d/64 is a
         * double and n in [d/128, d/32], exact by Sterbenz.) den_hi rounds d + c n (in
         * [d, 2d]), d - den_hi is exact (Sterbenz), and the rest, a multiple of u/2^14 (n >=
         * d/128 where k > 0) below an ulp of den_hi, is a double. r = num / den through one
         * reciprocal: r_hi within a few ulps, then r_lo from the residual num - r_hi den (its
         * leading product exact in the fused multiply-add), to some 2^-103 of r. */
        const double num = fma(-c, d, n), den_hi = fma(c, n, d);
        const double den_lo = fma(c, n, d - den_hi), inv = 1.0 / den_hi;
        r_hi = num * inv;
        r_lo = fma(-r_hi, den_lo, fma(-r_hi, den_hi, num)) * inv;
        r2 = r_hi * r_hi;
        p = r2 * fma(r2, fma(r2, fma(r2, 1.0 / 9.0, -1.0 / 7.0), 1.0 / 5.0), -1.0 / 3.0);
        r_lo = fma(r_hi, p, r_lo);
    }
#else
    {
        /* c has at most 7 significant bits (k <= 64): c times the upper 46 bits of d
         * (Veltkamp's split at 2^7 + 1) is exact, and so is c times the lower 7. So n - c d
         * and d + c n are double-doubles exact but for one rounding of 2^-99 d, where
         * qm_atan_ratio splits both factors in full. */
        const double td = 129.0 * d, dh = td - (td - d), dl = d - dh;
        const double tn = 129.0 * n, nh = tn - (tn - n), nl = n - nh;
        QmDD num = qm_two_sum(n, -c * dh), den = qm_two_sum(d, c * nh), r;
        num = qm_fast_two_sum(num.hi, num.lo - c * dl);
        den = qm_fast_two_sum(den.hi, den.lo + c * nl);
        r = qm_div(num, den);
        r_hi = r.hi;
        r2 = r_hi * r_hi;
        p = r2 * (-1.0 / 3.0 + r2 * (1.0 / 5.0 + r2 * (-1.0 / 7.0 + r2 * (1.0 / 9.0))));
        r_lo = r.lo + r_hi * p;
    }
#endif
    /* atan r = r_hi + r_lo now (the series' r p in r_lo: p is below 2^-15). The result
     * before y's sign is base + sign_a (atan c + atan r), summed as three terms at once:
     * base + sign_a atan_hi and that plus sign_a r_hi exactly (Dekker: base is 0 or at least
     * pi/2 >= atan c, and that sum 0, at least atan(1/64), or pi/4, at least |r| <= 1/128),
     * then the small rest, whose roundings are some 2^-53 of 2^-15 r. The sum is not
     * normalised: sum.hi + lo rounds to the result, and the test brackets lo. */
    s = qm_fast_two_sum(swap ? QM_PI_2.hi : x_negative ? QM_PI.hi : 0.0, sign_a * atan_hi);
    sum = qm_fast_two_sum(s.hi, sign_a * r_hi);
    lo = (s.lo + sum.lo) + ((swap ? QM_PI_2.lo : x_negative ? QM_PI.lo : 0.0) +
                            sign_a * (atan_lo + r_lo));
    /* The rounding test: the ends of the interval round alike. */
    e = QM_ATAN2_TRY_BOUND * fabs(sum.hi);
    /* sum.hi + lo is at least +0: y's sign makes it atan2's, signed zeros included. */
    *out = copysign(sum.hi + lo, y);
    return ordinary & (sum.hi + (lo - e) == sum.hi + (lo + e));
}

static inline int qm_atan2_try(double y, double x, double *out)
{
    const double k = qm_atan2_try_point(y, x);
    return qm_atan2_try_at(y, x, k, QM_ATAN[(int)k][0], QM_ATAN[(int)k][1], out);
}

/* ---- sin, cos -------------------------------------------------------------------------- */

/* sin(j/64) hi, lo, cos(j/64) hi, lo for j = 0..51. */
static const double QM_SINCOS[52][4] = {
    {0x0.0p+0, 0x0.0p+0, 0x1.0000000000000p+0, 0x0.0p+0},
    {0x1.fffaaaaeeeed5p-7, -0x1.2ab639a9f0776p-63, 0x1.fff000155549fp-1, 0x1.28a28a03a5ef3p-55},
    {0x1.ffeaaaeeee86fp-6, -0x1.cd406fb224ae2p-60, 0x1.ffc00155527d3p-1, -0x1.3b54492d89b5bp-55},
    {0x1.7fdc01032fba9p-5, -0x1.599bdf46e997ap-59, 0x1.ff7006bfdf99fp-1, -0x1.8b3b560648d5fp-56},
    {0x1.ffaaaeeed4edbp-5, -0x1.2d16d32684b69p-59, 0x1.ff0015549f4d3p-1, 0x1.328387b99426fp-55},
    {0x1.3facb12d1755bp-4, -0x1.921915299468bp-58, 0x1.fe7034129ef6fp-1, -0x1.cbf4337c96f97p-57},
    {0x1.7f701032550e4p-4, 0x1.afc2d1800501ap-60, 0x1.fdc06bf7e6b9bp-1, 0x1.31902b535f8dbp-55},
    {0x1.bf1b78568391dp-4, 0x1.e91841dea4cc8p-58, 0x1.fcf0c800e99b1p-1, 0x1.ea3d786d186acp-57},
    {0x1.feaaeee86ee36p-4, -0x1.afcb2bcc6f03bp-59, 0x1.fc015527d5bd3p-1, 0x1.b68f35094efb8p-55},
    {0x1.1f0d3d7afceafp-3, -0x1.6ef95099769a5p-57, 0x1.faf22263c4bd3p-1, -0x1.52ace133a2769p-58},
    {0x1.3eb312c5d66cbp-3, 0x1.47d666b66cb91p-57, 0x1.f9c340a7cc428p-1, 0x1.c5b6b063b7462p-55},
    {0x1.5e44fcfa126f3p-3, -0x1.6f443063f89b6p-57, 0x1.f874c2e1eecf6p-1, -0x1.c6514e1332b16p-55},
    {0x1.7dc102fbaf2b5p-3, 0x1.5ab50e23c97c3p-59, 0x1.f706bdf9ece1cp-1, -0x1.698c80c36dcb4p-55},
    {0x1.9d252d0cec312p-3, 0x1.9c43d80b1137dp-58, 0x1.f57948cff6797p-1, 0x1.e3a0d3e03b1d4p-57},
    {0x1.bc6f84edc6199p-3, 0x1.9c1a56a7b0cabp-57, 0x1.f3cc7c3b3d16ep-1, -0x1.21a3ad28a3494p-57},
    {0x1.db9e15fb5a5d0p-3, -0x1.32e20d6cc6fc2p-57, 0x1.f20073086649fp-1, 0x1.b940416c1984bp-56},
    {0x1.faaeed4f31577p-3, -0x1.15d88508e32b8p-57, 0x1.f01549f7deea1p-1, 0x1.d3c1e99e5cafdp-55},
    {0x1.0cd00cef36436p-2, -0x1.9fb0a0c93e2b4p-56, 0x1.ee0b1fbc0f11cp-1, -0x1.bfd2380bbc3b1p-59},
    {0x1.1c37d64c6b876p-2, 0x1.46076fe0dcff4p-56, 0x1.ebe214f76efa8p-1, -0x1.02f9f12ba543ep-55},
    {0x1.2b8ddc43eb49fp-2, 0x1.1553899f2d807p-57, 0x1.e99a4c3a7cd83p-1, -0x1.2264b1bc53ce8p-55},
    {0x1.3ad129769d3d8p-2, 0x1.03d550487839ap-63, 0x1.e733ea0193d40p-1, -0x1.6428b3546ce13p-55},
    {0x1.4a00c9b0f3d20p-2, 0x1.823ba6bb08eadp-56, 0x1.e4af14b2a449cp-1, -0x1.68ca02e8a6833p-55},
    {0x1.591bc9fa2f597p-2, 0x1.7c74bac3fe0cbp-57, 0x1.e20bf49acd6c1p-1, -0x1.660aec7ef636bp-58},
    {0x1.682138a38d7f7p-2, -0x1.d889202444aadp-56, 0x1.df4ab3ebd875ep-1, -0x1.e2d8a7e6736c4p-55},
    {0x1.7710255764214p-2, -0x1.6ead7314bb6cep-57, 0x1.dc6b7eb995912p-1, 0x1.4b364776dcd35p-58},
    {0x1.85e7a12826949p-2, 0x1.8a40e9b5face0p-56, 0x1.d96e82f71a9dcp-1, 0x1.ff61bd5d2039dp-55},
    {0x1.94a6be9f546c5p-2, -0x1.69ce13e683f58p-56, 0x1.d653f073e4040p-1, -0x1.76236434bec37p-55},
    {0x1.a34c91cc50ccap-2, -0x1.a310e3b50cecdp-58, 0x1.d31bf8d8d7c06p-1, 0x1.e60dd3089cbddp-56},
    {0x1.b1d8305321617p-2, -0x1.ae242cb99f519p-56, 0x1.cfc6cfa52ad9fp-1, 0x1.8b5b5508f2a0dp-55},
    {0x1.c048b17b140a3p-2, 0x1.19fe6757e9fa7p-57, 0x1.cc54aa2b2972ep-1, 0x1.4ee162ba83a98p-57},
    {0x1.ce9d2e3d4a51fp-2, -0x1.2fc8a12dae298p-57, 0x1.c8c5bf8ce1a84p-1, 0x1.ab3d1a1590123p-56},
    {0x1.dcd4c15329c9ap-2, 0x1.0d4c6e171fd9ap-56, 0x1.c51a48b8b175ep-1, -0x1.1bbb43b9aa880p-57},
    {0x1.eaee8744b05f0p-2, -0x1.789b43c9b027dp-58, 0x1.c1528065b7d50p-1, -0x1.892111312e828p-55},
    {0x1.f8e99e76abc97p-2, 0x1.9d950af2d00a3p-58, 0x1.bd6ea310294f5p-1, 0x1.31bbcc88c109dp-56},
    {0x1.0362939c69955p-1, -0x1.2d8cd78397b01p-55, 0x1.b96eeef58840ep-1, 0x1.45a3cc78fade0p-58},
    {0x1.0a4021e9e1001p-1, -0x1.6f643a13914f6p-55, 0x1.b553a410c104ep-1, 0x1.8ff7947027a15p-58},
    {0x1.110d0c4b69c3bp-1, 0x1.d918998809981p-55, 0x1.b11d04162a4c6p-1, 0x1.1dd561efbc0c2p-56},
    {0x1.17c8e5f2eedb0p-1, 0x1.35e57102e2488p-57, 0x1.accb526f69de5p-1, 0x1.8fb6a8dd6b6ccp-55},
    {0x1.1e7343236574cp-1, 0x1.22a3fa4f41d5ap-56, 0x1.a85ed4373e02dp-1, 0x1.9be06385ec792p-57},
    {0x1.250bb93788bbbp-1, 0x1.ea3d02457bccep-56, 0x1.a3d7d0352bdcfp-1, -0x1.68dbaeca19669p-55},
    {0x1.2b91dea88421ep-1, -0x1.fa371db216ab0p-55, 0x1.9f368ed912f85p-1, -0x1.1d200c5791606p-55},
    {0x1.32054b148bc4fp-1, 0x1.f6b42095a135bp-55, 0x1.9a7b5a36a6514p-1, 0x1.722cfcc9fa7a9p-55},
    {0x1.386597456282bp-1, -0x1.10fada93b07a8p-56, 0x1.95a67e00cb1fdp-1, -0x1.0befda21f862dp-55},
    {0x1.3eb25d36cd53ap-1, -0x1.be570e1570fc0p-58, 0x1.90b84784ddaf7p-1, -0x1.0feb10ab93b87p-56},
    {0x1.44eb381cf386bp-1, -0x1.3ed6c1e6a5505p-55, 0x1.8bb105a5dc900p-1, 0x1.863e03e9474c1p-55},
    {0x1.4b0fc46aab761p-1, 0x1.0da05738cc59cp-61, 0x1.869108d77a6c6p-1, 0x1.338ffe2bfe9ddp-56},
    {0x1.511f9fd7b351cp-1, -0x1.5c0e861c48831p-55, 0x1.8158a31916d5dp-1, -0x1.de8b90b8228dep-57},
    {0x1.571a6966d59b3p-1, 0x1.c843b4d0fb197p-58, 0x1.7c0827f09e54fp-1, -0x1.c73d6d72aee68p-57},
    {0x1.5cffc16bf8f0dp-1, 0x1.96cb370eb578ap-55, 0x1.769fec655211fp-1, -0x1.827d5cf8c68c5p-57},
    {0x1.62cf49921ac79p-1, -0x1.edd9855b6241ap-55, 0x1.712046fa77678p-1, 0x1.425b0a5029c81p-55},
    {0x1.6888a4e134b2fp-1, -0x1.6b7d37644d5e6p-55, 0x1.6b898fa9efb5dp-1, 0x1.15ac786ccf4b2p-56},
    {0x1.6e2b77c40bde1p-1, -0x1.0e729857fad53p-56, 0x1.65dc1fdeb8cbap-1, -0x1.97c1b47337c77p-58},
};

/* pi/2 = P1 + P2 + P3 + P4 to 2^-138, the first three on 27 bits so that k * Pi is exact
 * for k < 2^26. */
#define QM_PIO2_1 0x1.921fb54000000p+0
#define QM_PIO2_2 0x1.10b4610000000p-30
#define QM_PIO2_3 0x1.a626330000000p-58
#define QM_PIO2_4 0x1.45c06e0e68948p-86
#define QM_2_PI 0x1.45f306dc9c883p-1
#define QM_2PI 0x1.921fb54442d18p+2 /* the double nearest 2 pi */

/* x = k pi/2 + r, |r| <= pi/4 (and a rounding), r as hi + lo; returns k mod 4. Exact to
 * ~2^-130 for |x| < 2^26 (k * P1 - x is exact by Sterbenz's lemma, the products k * P1..3
 * are exact). Larger |x| are first reduced exactly modulo QM_2PI, which is 2.4e-16 off
 * 2 pi: deterministic still, but no longer accurate (at 1e8 rad: some 1e-8). */
static inline int qm_reduce(double x, QmDD *r)
{
    double k, t;
    if (!(fabs(x) < 0x1p26)) {
        /* Binary long division: each step subtracts QM_2PI 2^i exactly (Sterbenz). */
        double a = fabs(x), p = QM_2PI;
        while (p <= 0.5 * a) p *= 2.0;
        for (; p >= QM_2PI; p *= 0.5)
            if (a >= p) a -= p;
        x = x < 0.0 ? -a : a;
    }
    k = (x * QM_2_PI + 0x1.8p52) - 0x1.8p52; /* the nearest integer (round to even) */
    t = x - k * QM_PIO2_1;
    *r = qm_two_sum(t, -k * QM_PIO2_2);
    *r = qm_add(*r, qm_dd(-k * QM_PIO2_3, -k * QM_PIO2_4));
    return (int)((unsigned long)(long)k & 3u);
}

/* sin r and cos r, |r| <= pi/4 + a rounding: r = a + b, a = j/64 the nearest table point,
 * |b| <= 1/128; sin r = sin a cos b + cos a sin b, cos r = cos a cos b - sin a sin b. The
 * series of sin b after b and of cos b after 1 - b^2/2 are below 2^-16 of the result, so
 * their rounding in double is ~2^-69 of it. */
static inline void qm_sincos_reduced(QmDD r, QmDD *s, QmDD *c)
{
    const int negative = r.hi < 0.0;
    const double ar = negative ? -r.hi : r.hi;
    const int j = ((int)(ar * 128.0) + 1) / 2; /* round(64 ar), exactly: see qm_atan_dd */
    QmDD b = qm_two_sum(ar - j * (1.0 / 64.0), negative ? -r.lo : r.lo); /* exact, Sterbenz */
    QmDD b2 = qm_two_prod(b.hi, b.hi), sb, cb;
    double tail;
    b2 = qm_fast_two_sum(b2.hi, b2.lo + 2.0 * b.hi * b.lo);
    tail = b2.hi * (-1.0 / 6.0 + b2.hi * (1.0 / 120.0 + b2.hi * (-1.0 / 5040.0)));
    sb = qm_fast_two_sum(b.hi, b.lo + b.hi * tail);
    tail = b2.hi * b2.hi *
           (1.0 / 24.0 + b2.hi * (-1.0 / 720.0 + b2.hi * (1.0 / 40320.0)));
    cb = qm_two_sum(1.0, -0.5 * b2.hi);
    cb = qm_fast_two_sum(cb.hi, cb.lo + (-0.5 * b2.lo + tail));
    if (j == 0) {
        *s = sb;
        *c = cb;
    } else {
        const QmDD sa = qm_dd(QM_SINCOS[j][0], QM_SINCOS[j][1]);
        const QmDD ca = qm_dd(QM_SINCOS[j][2], QM_SINCOS[j][3]);
        *s = qm_add_fast(qm_mul(sa, cb), qm_mul(ca, sb));
        *c = qm_add_fast(qm_mul(ca, cb), qm_neg(qm_mul(sa, sb)));
    }
    if (negative) *s = qm_neg(*s);
}

/* sin x and cos x for any double x, from one reduction. Below 2^-27, sin x rounds to x and
 * cos x to 1 (x^3/6 and x^2/2 are under half an ulp), which also keeps sin(-0) = -0. */
static inline void qm_sincos(double x, double *sin_x, double *cos_x)
{
    QmDD r, s, c;
    int quadrant;
    if (x != x || fabs(x) == HUGE_VAL) {
        *sin_x = *cos_x = x - x; /* NaN */
        return;
    }
    if (fabs(x) < 0x1p-27) {
        *sin_x = x;
        *cos_x = 1.0;
        return;
    }
    quadrant = qm_reduce(x, &r);
    qm_sincos_reduced(r, &s, &c);
    /* (sin, cos) of k pi/2 + r for k = 0..3: (s, c), (c, -s), (-s, -c), (-c, s). */
    if (quadrant & 1) {
        const QmDD t = s;
        s = c;
        c = qm_neg(t);
    }
    if (quadrant & 2) {
        s = qm_neg(s);
        c = qm_neg(c);
    }
    *sin_x = s.hi + s.lo; /* the one rounding */
    *cos_x = c.hi + c.lo;
}

static inline double qm_sin(double x)
{
    double s, c;
    qm_sincos(x, &s, &c);
    return s;
}

static inline double qm_cos(double x)
{
    double s, c;
    qm_sincos(x, &s, &c);
    return c;
}

/* ---- hypot ------------------------------------------------------------------------------ */

/* sqrt(x^2 + y^2) without overflow or underflow on the way: the sum of squares in
 * double-double, its root by one Newton step from sqrt's. Correctly rounded but in rare
 * cases (and when the result is subnormal, where it is rounded twice). */
static inline double qm_hypot(double x, double y)
{
    double ax = fabs(x), ay = fabs(y), s, h;
    QmDD sum, hh;
    if (ax == HUGE_VAL || ay == HUGE_VAL) return HUGE_VAL; /* even with a NaN (C99 F.9.4.3) */
    if (x != x || y != y) return x + y;
    if (ay > ax) {
        const double t = ax;
        ax = ay;
        ay = t;
    }
    /* (ay/ax)^2 / 2 < 2^-121: the root rounds to ax. */
    if (ay <= ax * 0x1p-61) return ax;
    s = ax > 0x1p500 ? 0x1p-600 : ax < 0x1p-500 ? 0x1p600 : 1.0; /* exact scaling */
    ax *= s;
    ay *= s;
    sum = qm_add_fast(qm_two_prod(ax, ax), qm_two_prod(ay, ay));
    h = sqrt(sum.hi);
    hh = qm_two_prod(h, h);
    /* sqrt(S) = h + (S - h^2) / (2 h) to ~2^-106; S - h^2 is small and exact enough. */
    h = h + (((sum.hi - hh.hi) - hh.lo) + sum.lo) / (2.0 * h);
    return h * (1.0 / s);
}

/* ---- log, exp --------------------------------------------------------------------------- */

/* ln 2 = QM_LN2_HI + QM_LN2_LO, QM_LN2_HI on 32 bits so that k * QM_LN2_HI is exact for
 * |k| < 2^21. */
#define QM_LN2_HI 0x1.62e42fee00000p-1
#define QM_LN2_LO 0x1.a39ef35793c76p-33
#define QM_INV_LN2 0x1.71547652b82fep+0

/* Natural logarithm of x > 0 (log(0) = -inf, log(+inf) = +inf, NaN or x < 0: NaN). Not from
 * a table as the functions above: x = 2^k m with m in [sqrt(1/2), sqrt(2)), f = m - 1
 * (exact), s = f / (2 + f), log m = 2 atanh(s) = f - f^2/2 + s (f^2/2 + R(s^2)) with R the
 * atanh series to s^22 (truncated below 2^-62 of the result). Within an ulp or so, not
 * always correctly rounded; the same bits on every platform, which is what the sensors'
 * noise needs. */
static inline double qm_log(double x)
{
    double m, f, s, z, hf2, R, dk;
    int k = 0, n;
    if (!(x > 0.0)) return x == 0.0 ? -HUGE_VAL : (x - x) / (x - x);
    if (x == HUGE_VAL) return x;
    if (x < 0x1p-1022) {
        x *= 0x1p54; /* subnormal: exact scaling into the normal range */
        k = -54;
    }
    m = frexp(x, &n); /* exact: m in [1/2, 1) */
    k += n;
    if (m < 0x1.6a09e667f3bcdp-1) {
        m *= 2.0;
        k -= 1;
    }
    f = m - 1.0;
    s = f / (2.0 + f);
    z = s * s;
    R = 2.0 / 23.0;
    for (n = 10; n >= 1; --n) R = 2.0 / (2.0 * n + 1.0) + z * R;
    R *= z;
    hf2 = 0.5 * f * f;
    dk = (double)k;
    return dk * QM_LN2_HI - ((hf2 - (s * (hf2 + R) + dk * QM_LN2_LO)) - f);
}

/* e^x: x = k ln 2 + r, |r| <= ln(2)/2 (Cody and Waite's two-part ln 2), e^r by its Taylor
 * polynomial to r^14, times 2^k (ldexp, exact). Within an ulp or so; the same bits on every
 * platform. Overflows to +inf above ~709.78, underflows to 0 below ~-745. */
static inline double qm_exp(double x)
{
    double k, r, p;
    int n;
    if (x != x) return x;
    if (x > 709.8) return HUGE_VAL;
    if (x < -745.2) return 0.0;
    k = floor(x * QM_INV_LN2 + 0.5);
    r = (x - k * QM_LN2_HI) - k * QM_LN2_LO;
    p = 1.0;
    for (n = 14; n >= 1; --n) p = 1.0 + p * r / (double)n;
    return ldexp(p, (int)k);
}

#endif
