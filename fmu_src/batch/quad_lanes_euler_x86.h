/*
 * The Euler angles of a lane block with AVX2 and FMA, four lanes to a vector: the same
 * arguments (phys_euler_arguments'), the same qm_atan2_try_at and rounding test, and
 * qm_atan2 where the test does not decide, written with intrinsics. GCC's vectorisation of
 * the C loops (quad_lanes_euler.c) carried each test's ints from vector to vector and looked
 * the table up through scalar loads and stores: 1,100 instructions a block, 17.1 ns a vehicle
 * in a stand-alone loop on the development machine; these take 12 to 13.5 ns (the spread is
 * the code's placement and GCC's inlining, not the arithmetic). For float32 records a second
 * kind, x86_atan2_near, does without the double-double: 10.5 ns. Included by
 * quad_lanes_euler.c in the builds whose target has both (x86-64-v3 and up); the results are
 * the C loops' bits (and for float32, their roundings).
 */
#ifndef QUAD_LANES_EULER_X86_H
#define QUAD_LANES_EULER_X86_H

#include <immintrin.h>

#include "quad_physics.h"

/* How many atan2 of four lanes x86_atan2_try takes at once: the three angles of four lanes.
 * Taken one at a time, each waited on its own chain of dependent operations (two divisions,
 * the table, the sums): 14.9 ns a vehicle; three at once, phase by phase, the processor
 * overlaps them: 12.0 ns; six at once (both halves of a block) spilled more than it
 * overlapped, 13.5 ns. */
enum { X86_ATAN2_AT_ONCE = 3 };

/* The lanes whose rounding test did not decide (bit 4 j + l of `undecided`), through
 * qm_atan2: out of line and cold, as in quad_lanes_euler.c; called after all three atan2, not
 * between them (a call there would have every vector they keep saved and restored around it:
 * the ABI's vector registers are all the caller's). */
#if defined(__GNUC__)
__attribute__((noinline, cold))
#endif
static void x86_atan2_exact(const __m256d *y, const __m256d *x, __m256d *angle, int undecided)
{
    int j, l;
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j) {
        double ys[4], xs[4], as[4];
        _mm256_storeu_pd(ys, y[j]);
        _mm256_storeu_pd(xs, x[j]);
        _mm256_storeu_pd(as, angle[j]);
        for (l = 0; l < 4; ++l)
            if (undecided & (1 << (4 * j + l))) as[l] = qm_atan2(ys[l], xs[l]);
        angle[j] = _mm256_loadu_pd(as);
    }
}

static inline __m256d x86_select(__m256d mask, __m256d if_set, __m256d if_clear)
{
    return _mm256_blendv_pd(if_clear, if_set, mask);
}

/* qm_atan2_try_point of four lanes: n and d (|x| and |y|, the smaller first), where |y| >
 * |x| (swap), and the table point k (a NaN ratio taking 0). */
static inline void x86_reduce(__m256d y, __m256d x, __m256d *swap, __m256d *n, __m256d *d,
                              __m256d *k)
{
    const __m256d sign = _mm256_set1_pd(-0.0), big = _mm256_set1_pd(0x1p52);
    const __m256d ax = _mm256_andnot_pd(sign, x), ay = _mm256_andnot_pd(sign, y);
    __m256d q;
    *swap = _mm256_cmp_pd(ay, ax, _CMP_GT_OQ);
    *n = x86_select(*swap, ax, ay);
    *d = x86_select(*swap, ay, ax);
    q = _mm256_div_pd(*n, *d);
    q = _mm256_and_pd(_mm256_cmp_pd(q, _mm256_set1_pd(1.0), _CMP_LE_OQ), q);
    *k = _mm256_sub_pd(_mm256_fmadd_pd(q, _mm256_set1_pd(64.0), big), big);
}

/* The lanes whose arguments qm_atan2_try_at takes: d in [2^-300, 2^500], n zero or at least
 * 2^-400. */
static inline __m256d x86_ordinary(__m256d n, __m256d d)
{
    return _mm256_and_pd(
        _mm256_and_pd(_mm256_cmp_pd(d, _mm256_set1_pd(0x1p-300), _CMP_GE_OQ),
                      _mm256_cmp_pd(d, _mm256_set1_pd(0x1p500), _CMP_LE_OQ)),
        _mm256_or_pd(_mm256_cmp_pd(n, _mm256_setzero_pd(), _CMP_EQ_OQ),
                     _mm256_cmp_pd(n, _mm256_set1_pd(0x1p-400), _CMP_GE_OQ)));
}

/* qm_atan2_try_at's sign_a, -1 where swap differs from x's sign, as the sign bit to flip:
 * exact, as the product by +-1 is. */
static inline __m256d x86_flip(__m256d swap, __m256d x)
{
    const __m256d sign = _mm256_set1_pd(-0.0);
    return _mm256_xor_pd(_mm256_and_pd(swap, sign), _mm256_and_pd(x, sign));
}

/* QM_ATAN[k] of four lanes, its two columns: a row is two doubles, loaded as one. */
static inline void x86_atan_table(__m256d k, __m256d *hi, __m256d *lo)
{
    const __m128i row = _mm256_cvttpd_epi32(k);
    const __m256d r02 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(QM_ATAN[_mm_cvtsi128_si32(row)])),
        _mm_loadu_pd(QM_ATAN[_mm_extract_epi32(row, 2)]), 1);
    const __m256d r13 = _mm256_insertf128_pd(
        _mm256_castpd128_pd256(_mm_loadu_pd(QM_ATAN[_mm_extract_epi32(row, 1)])),
        _mm_loadu_pd(QM_ATAN[_mm_extract_epi32(row, 3)]), 1);
    *hi = _mm256_unpacklo_pd(r02, r13);
    *lo = _mm256_unpackhi_pd(r02, r13);
}


/* qm_atan2_try_point then qm_atan2_try_at, operation for operation, for y[j], x[j], j <
 * X86_ATAN2_AT_ONCE, into angle[j]; returns the lanes whose rounding test did not decide,
 * four bits per j (bit 4 j + l). */
static inline int x86_atan2_try(const __m256d *y, const __m256d *x, __m256d *angle)
{
    const __m256d sign = _mm256_set1_pd(-0.0), zero = _mm256_setzero_pd();
    const __m256d one = _mm256_set1_pd(1.0);
    __m256d swap[X86_ATAN2_AT_ONCE], n[X86_ATAN2_AT_ONCE], d[X86_ATAN2_AT_ONCE];
    __m256d k[X86_ATAN2_AT_ONCE], r_hi[X86_ATAN2_AT_ONCE], r_lo[X86_ATAN2_AT_ONCE];
    int undecided = 0, j;
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j)
        x86_reduce(y[j], x[j], &swap[j], &n[j], &d[j], &k[j]);
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j) {
        const __m256d c = _mm256_mul_pd(k[j], _mm256_set1_pd(1.0 / 64.0));
        const __m256d num = _mm256_fnmadd_pd(c, d[j], n[j]);
        const __m256d den_hi = _mm256_fmadd_pd(c, n[j], d[j]);
        const __m256d den_lo = _mm256_fmadd_pd(c, n[j], _mm256_sub_pd(d[j], den_hi));
        const __m256d inv = _mm256_div_pd(one, den_hi);
        __m256d r2, p;
        r_hi[j] = _mm256_mul_pd(num, inv);
        r_lo[j] = _mm256_mul_pd(
            _mm256_fnmadd_pd(r_hi[j], den_lo, _mm256_fnmadd_pd(r_hi[j], den_hi, num)), inv);
        r2 = _mm256_mul_pd(r_hi[j], r_hi[j]);
        p = _mm256_fmadd_pd(r2, _mm256_set1_pd(1.0 / 9.0), _mm256_set1_pd(-1.0 / 7.0));
        p = _mm256_fmadd_pd(r2, p, _mm256_set1_pd(1.0 / 5.0));
        p = _mm256_mul_pd(r2, _mm256_fmadd_pd(r2, p, _mm256_set1_pd(-1.0 / 3.0)));
        r_lo[j] = _mm256_fmadd_pd(r_hi[j], p, r_lo[j]);
    }
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j) {
        const __m256d ordinary = x86_ordinary(n[j], d[j]);
        /* x's own sign bit selects the quadrant's base (blendv reads it). */
        const __m256d flip = x86_flip(swap[j], x[j]);
        const __m256d base_hi = x86_select(swap[j], _mm256_set1_pd(QM_PI_2.hi),
                                           _mm256_blendv_pd(zero, _mm256_set1_pd(QM_PI.hi), x[j]));
        const __m256d base_lo = x86_select(swap[j], _mm256_set1_pd(QM_PI_2.lo),
                                           _mm256_blendv_pd(zero, _mm256_set1_pd(QM_PI.lo), x[j]));
        __m256d atan_hi, atan_lo, b1, b2, s_hi, s_lo, sum_hi, sum_lo, lo, e, test;
        x86_atan_table(k[j], &atan_hi, &atan_lo);
        /* qm_atan2_try_at's three-term sum and its rounding test. */
        b1 = _mm256_xor_pd(atan_hi, flip);
        b2 = _mm256_xor_pd(r_hi[j], flip);
        s_hi = _mm256_add_pd(base_hi, b1);
        s_lo = _mm256_sub_pd(b1, _mm256_sub_pd(s_hi, base_hi));
        sum_hi = _mm256_add_pd(s_hi, b2);
        sum_lo = _mm256_sub_pd(b2, _mm256_sub_pd(sum_hi, s_hi));
        lo = _mm256_add_pd(_mm256_add_pd(s_lo, sum_lo),
                           _mm256_add_pd(base_lo,
                                         _mm256_xor_pd(_mm256_add_pd(atan_lo, r_lo[j]), flip)));
        e = _mm256_mul_pd(_mm256_set1_pd(QM_ATAN2_TRY_BOUND), _mm256_andnot_pd(sign, sum_hi));
        test = _mm256_cmp_pd(_mm256_add_pd(sum_hi, _mm256_sub_pd(lo, e)),
                             _mm256_add_pd(sum_hi, _mm256_add_pd(lo, e)), _CMP_EQ_OQ);
        undecided |= (15 & ~_mm256_movemask_pd(_mm256_and_pd(test, ordinary))) << (4 * j);
        /* copysign(sum.hi + lo, y) */
        angle[j] = _mm256_or_pd(_mm256_andnot_pd(sign, _mm256_add_pd(sum_hi, lo)),
                                _mm256_and_pd(sign, y[j]));
    }
    return undecided;
}

/* For records in float32: atan2(y[j], x[j]) in plain double, A, whose float32 rounding is
 * that of qm_atan2's double D (what the records would hold rounded once), decided by a
 * rounding test at float32's precision. The same argument reduction (n - c d exact, as
 * above), then each step rounded once: the table's atan c, d + c n, the quotient, the
 * series' fused multiply-add, atan c + atan r, the base and the sum. Each rounding is at most
 * 2^-53 of a value at most 2.3 times the angle (the base is 0 or at least pi/2 against an
 * angle of at least pi/4; with base 0, atan c and |r| against an angle of at least
 * atan(1/128)): together below 2^-50 of the angle, and D is within 2^-53 of atan2.
 * Where the interval of 2^-47 of A about it rounds to one float32, so does D (rounding is
 * monotone), and A is returned; elsewhere (some 2^-23 of arguments, the range
 * qm_atan2_try_at declines, and angles within 2^-40 of -pi, whose D phys_wrap_half_open may
 * turn into +pi) the lane is undecided, as in x86_atan2_try. */
static inline int x86_atan2_near(const __m256d *y, const __m256d *x, __m256d *angle)
{
    const __m256d sign = _mm256_set1_pd(-0.0), zero = _mm256_setzero_pd();
    __m256d swap[X86_ATAN2_AT_ONCE], n[X86_ATAN2_AT_ONCE], d[X86_ATAN2_AT_ONCE];
    __m256d k[X86_ATAN2_AT_ONCE], atan_r[X86_ATAN2_AT_ONCE];
    int undecided = 0, j;
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j)
        x86_reduce(y[j], x[j], &swap[j], &n[j], &d[j], &k[j]);
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j) {
        const __m256d c = _mm256_mul_pd(k[j], _mm256_set1_pd(1.0 / 64.0));
        const __m256d r = _mm256_div_pd(_mm256_fnmadd_pd(c, d[j], n[j]),
                                        _mm256_fmadd_pd(c, n[j], d[j]));
        const __m256d r2 = _mm256_mul_pd(r, r);
        __m256d p = _mm256_fmadd_pd(r2, _mm256_set1_pd(1.0 / 9.0), _mm256_set1_pd(-1.0 / 7.0));
        p = _mm256_fmadd_pd(r2, p, _mm256_set1_pd(1.0 / 5.0));
        p = _mm256_mul_pd(r2, _mm256_fmadd_pd(r2, p, _mm256_set1_pd(-1.0 / 3.0)));
        atan_r[j] = _mm256_fmadd_pd(r, p, r);
    }
    for (j = 0; j < X86_ATAN2_AT_ONCE; ++j) {
        const __m256d ordinary = x86_ordinary(n[j], d[j]);
        const __m256d flip = x86_flip(swap[j], x[j]);
        const __m256d base = x86_select(swap[j], _mm256_set1_pd(QM_PI_2.hi),
                                        _mm256_blendv_pd(zero, _mm256_set1_pd(QM_PI.hi), x[j]));
        const __m128i row = _mm256_cvttpd_epi32(k[j]);
        const __m256d atan_c = _mm256_set_m128d(
            _mm_loadh_pd(_mm_load_sd(&QM_ATAN[_mm_extract_epi32(row, 2)][0]),
                         &QM_ATAN[_mm_extract_epi32(row, 3)][0]),
            _mm_loadh_pd(_mm_load_sd(&QM_ATAN[_mm_cvtsi128_si32(row)][0]),
                         &QM_ATAN[_mm_extract_epi32(row, 1)][0]));
        const __m256d a = _mm256_add_pd(
            base, _mm256_xor_pd(_mm256_add_pd(atan_c, atan_r[j]), flip));
        const __m256d e = _mm256_mul_pd(_mm256_set1_pd(0x1p-47), a); /* a >= 0 */
        const __m128 low = _mm256_cvtpd_ps(_mm256_sub_pd(a, e));
        const __m128 high = _mm256_cvtpd_ps(_mm256_add_pd(a, e));
        const __m256d angle_j =
            _mm256_or_pd(_mm256_andnot_pd(sign, a), _mm256_and_pd(sign, y[j]));
        const __m256d near_minus_pi =
            _mm256_cmp_pd(angle_j, _mm256_set1_pd(-(QUAD_PI - 0x1p-40)), _CMP_LE_OQ);
        const int same = _mm_movemask_ps(_mm_cmpeq_ps(low, high));
        undecided |= (15 & ~(same & _mm256_movemask_pd(_mm256_andnot_pd(near_minus_pi, ordinary))))
                     << (4 * j);
        angle[j] = angle_j;
    }
    return undecided;
}

/* phys_wrap_half_open of four lanes. */
static inline __m256d x86_wrap_half_open(__m256d a)
{
    const __m256d pi = _mm256_set1_pd(QUAD_PI);
    return x86_select(_mm256_cmp_pd(a, _mm256_xor_pd(pi, _mm256_set1_pd(-0.0)), _CMP_LE_OQ),
                      pi, a);
}

/* phys_euler_arguments of lanes [at, at + 4) (phys_rotation's entries as it computes them):
 * the three atan2's arguments, theta's, phi's, psi's; returns where the attitude is not in
 * gimbal lock. */
static inline __m256d x86_euler_arguments(const double (*quat)[QUAD_LANES], int at, __m256d *y,
                                          __m256d *x_arg)
{
    const __m256d sign = _mm256_set1_pd(-0.0), one = _mm256_set1_pd(1.0);
    const __m256d w = _mm256_loadu_pd(&quat[0][at]), x = _mm256_loadu_pd(&quat[1][at]);
    const __m256d yq = _mm256_loadu_pd(&quat[2][at]), z = _mm256_loadu_pd(&quat[3][at]);
    const __m256d x2 = _mm256_add_pd(x, x), y2 = _mm256_add_pd(yq, yq), z2 = _mm256_add_pd(z, z);
    const __m256d xx = _mm256_mul_pd(x, x2), yy = _mm256_mul_pd(yq, y2);
    const __m256d zz = _mm256_mul_pd(z, z2), xy = _mm256_mul_pd(x, y2);
    const __m256d xz = _mm256_mul_pd(x, z2), yz = _mm256_mul_pd(yq, z2);
    const __m256d wx = _mm256_mul_pd(w, x2), wy = _mm256_mul_pd(w, y2);
    const __m256d wz = _mm256_mul_pd(w, z2);
    const __m256d R0 = _mm256_sub_pd(one, _mm256_add_pd(yy, zz));
    const __m256d R1 = _mm256_sub_pd(xy, wz), R3 = _mm256_add_pd(xy, wz);
    const __m256d R4 = _mm256_sub_pd(one, _mm256_add_pd(xx, zz));
    const __m256d R6 = _mm256_sub_pd(xz, wy), R7 = _mm256_add_pd(yz, wx);
    const __m256d R8 = _mm256_sub_pd(one, _mm256_add_pd(xx, yy));
    const __m256d cos_theta =
        _mm256_sqrt_pd(_mm256_add_pd(_mm256_mul_pd(R0, R0), _mm256_mul_pd(R3, R3)));
    /* locked = !(cos_theta > QUAD_GIMBAL_COS); this is its complement. */
    const __m256d free = _mm256_cmp_pd(cos_theta, _mm256_set1_pd(QUAD_GIMBAL_COS), _CMP_GT_OQ);
    y[0] = _mm256_xor_pd(R6, sign);
    x_arg[0] = cos_theta;
    y[1] = R7;
    x_arg[1] = R8;
    y[2] = x86_select(free, R3, _mm256_xor_pd(R1, sign));
    x_arg[2] = x86_select(free, R0, R4);
    return free;
}

/* The Euler angles of lanes [at, at + 4): phys_euler_arguments, the three atan2 at once
 * (qm_atan2's bits, or with `near` values that round to their float32), phys_euler_of. */
PHYS_INLINE void x86_euler_four(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                                  int at, int near)
{
    __m256d y[X86_ATAN2_AT_ONCE], x[X86_ATAN2_AT_ONCE], angle[X86_ATAN2_AT_ONCE];
    const __m256d free = x86_euler_arguments(quat, at, y, x);
    const int undecided = near ? x86_atan2_near(y, x, angle) : x86_atan2_try(y, x, angle);
    if (undecided) x86_atan2_exact(y, x, angle, undecided);
    _mm256_storeu_pd(&eta[0][at], _mm256_and_pd(free, x86_wrap_half_open(angle[1])));
    _mm256_storeu_pd(&eta[1][at], angle[0]);
    _mm256_storeu_pd(&eta[2][at], x86_wrap_half_open(angle[2]));
}

/* Each kind in a copy of its own, `near` a constant. */
static void x86_euler_four_bits(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                                int at)
{
    x86_euler_four(quat, eta, at, 0);
}

static void x86_euler_four_float32(const double (*quat)[QUAD_LANES],
                                   double eta[3][QUAD_LANES], int at)
{
    x86_euler_four(quat, eta, at, 1);
}

/* A block (QUAD_LANES = 8) of each kind, each a function of its own (both in line in one
 * function ran slower: 16.2 ns a vehicle, not 12.1, for the bits). */
#if defined(__GNUC__)
__attribute__((noinline))
#endif
static void x86_euler_bits(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES])
{
    int at;
    for (at = 0; at < QUAD_LANES; at += 4) x86_euler_four_bits(quat, eta, at);
}

#if defined(__GNUC__)
__attribute__((noinline))
#endif
static void x86_euler_float32(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES])
{
    int at;
    for (at = 0; at < QUAD_LANES; at += 4) x86_euler_four_float32(quat, eta, at);
}

#endif
