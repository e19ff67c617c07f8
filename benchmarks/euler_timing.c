/*
 * The Euler angles of a pose record (quad_lanes_euler, AVX2), timed side by side with the
 * same angles through glibc's vector atan2 (libmvec's _ZGVdN4vv_atan2, four lanes, not
 * correctly rounded): how far the bits' cost is from a vector libm's. Built and run by
 * bench_euler.py; prints one line of numbers for it.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "quad_lanes_euler.c"

#if !defined(__AVX2__) || !defined(__FMA__)
#error "the comparison is of the AVX2 kernel: compile with -march=x86-64-v3"
#endif

__m256d _ZGVdN4vv_atan2(__m256d y, __m256d x);

/* 256 blocks: their quaternions and angles (112 kB) in the L2 cache, as a record's are. */
enum { BLOCKS = 256, REPEATS = 9 };
static int passes = 320;

typedef void Euler(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES], int float32);

/* x86_euler_four's arguments and ends, glibc's atan2 for the three angles. */
static void euler_libmvec(const double (*quat)[QUAD_LANES], double eta[3][QUAD_LANES],
                          int float32)
{
    int at, j;
    (void)float32;
    for (at = 0; at < QUAD_LANES; at += 4) {
        __m256d y[3], x[3], angle[3];
        const __m256d free = x86_euler_arguments(quat, at, y, x);
        for (j = 0; j < 3; ++j) angle[j] = _ZGVdN4vv_atan2(y[j], x[j]);
        _mm256_storeu_pd(&eta[0][at], _mm256_and_pd(free, x86_wrap_half_open(angle[1])));
        _mm256_storeu_pd(&eta[1][at], angle[0]);
        _mm256_storeu_pd(&eta[2][at], x86_wrap_half_open(angle[2]));
    }
}

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* A uniform double in [0, 1): a fixed sequence, so that every run times the same angles. */
static double uniform(unsigned long long *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return (double)(*s >> 11) * 0x1p-53;
}

static double (*quat)[4][QUAD_LANES];
static double (*eta)[3][QUAD_LANES];

/* Seconds a vehicle for one pass of `euler` over every block. */
static double pass(Euler *euler)
{
    int p, i;
    const double t = now();
    for (p = 0; p < passes; ++p)
        for (i = 0; i < BLOCKS; ++i)
            euler((const double (*)[QUAD_LANES])quat[i], eta[i], 0);
    return (now() - t) / ((double)passes * BLOCKS * QUAD_LANES);
}

/* How many of the angles `euler` gives differ from phys_euler_from_quat's bits. */
static long differing(Euler *euler)
{
    long n = 0;
    int i, l;
    for (i = 0; i < BLOCKS; ++i) {
        euler((const double (*)[QUAD_LANES])quat[i], eta[i], 0);
        for (l = 0; l < QUAD_LANES; ++l) {
            const double q[4] = {quat[i][0][l], quat[i][1][l], quat[i][2][l], quat[i][3][l]};
            QuadEuler e;
            phys_euler_from_quat(q, &e);
            n += memcmp(&e.phi, &eta[i][0][l], sizeof(double)) != 0;
            n += memcmp(&e.theta, &eta[i][1][l], sizeof(double)) != 0;
            n += memcmp(&e.psi, &eta[i][2][l], sizeof(double)) != 0;
        }
    }
    return n;
}

static int by_value(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Arguments: "level" for the benchmark's attitudes (phi near 0.05, theta near 0, psi near
 * 0.3, as its pose record flies) or "any" for attitudes uniform in every angle; then,
 * optionally, the passes over the blocks a repeat takes (320). Prints the
 * best ns a vehicle of each, the median of their ratios within a repeat, and the angles of
 * each that differ from the bits, of how many. */
int main(int argc, char **argv)
{
    static double q_rows[BLOCKS][4][QUAD_LANES], eta_rows[BLOCKS][3][QUAD_LANES];
    const int level = argc < 2 || strcmp(argv[1], "any") != 0;
    double best_bits = 1.0, best_libm = 1.0, ratios[REPEATS];
    unsigned long long s = 1;
    int i, l, r;
    if (argc > 2 && atoi(argv[2]) > 0) passes = atoi(argv[2]);
    quat = q_rows;
    eta = eta_rows;
    for (i = 0; i < BLOCKS; ++i)
        for (l = 0; l < QUAD_LANES; ++l) {
            QuadEuler e;
            double q[4];
            int k;
            if (level) {
                e.phi = 0.05 + 1e-3 * uniform(&s);
                e.theta = 1e-3 * (uniform(&s) - 0.5);
                e.psi = 0.3 + 1e-3 * uniform(&s);
            } else {
                e.phi = QUAD_PI * (2.0 * uniform(&s) - 1.0);
                e.theta = 0.5 * QUAD_PI * (2.0 * uniform(&s) - 1.0);
                e.psi = QUAD_PI * (2.0 * uniform(&s) - 1.0);
            }
            phys_quat_from_euler(&e, q);
            for (k = 0; k < 4; ++k) quat[i][k][l] = q[k];
        }
    pass(quad_lanes_euler_avx2); /* warm */
    pass(euler_libmvec);
    for (r = 0; r < REPEATS; ++r) {
        const double bits = pass(quad_lanes_euler_avx2), libm = pass(euler_libmvec);
        best_bits = bits < best_bits ? bits : best_bits;
        best_libm = libm < best_libm ? libm : best_libm;
        ratios[r] = bits / libm;
    }
    qsort(ratios, REPEATS, sizeof ratios[0], by_value);
    printf("%.3f %.3f %.4f %ld %ld %d\n", best_bits * 1e9, best_libm * 1e9, ratios[REPEATS / 2],
           differing(quad_lanes_euler_avx2), differing(euler_libmvec), 3 * BLOCKS * QUAD_LANES);
    return 0;
}
