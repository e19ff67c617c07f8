/* fmu_src/core/quad_math.h's functions as a shared library, for tests/core/test_quad_math.py (ctypes),
 * built with the FMU's arithmetic flags. */
#include "quad_math.h"

#if defined(_WIN32)
#define QM_EXPORT __declspec(dllexport)
#else
#define QM_EXPORT __attribute__((visibility("default")))
#endif

QM_EXPORT double quad_math_atan2(double y, double x) { return qm_atan2(y, x); }
QM_EXPORT double quad_math_sin(double x) { return qm_sin(x); }
QM_EXPORT double quad_math_cos(double x) { return qm_cos(x); }
QM_EXPORT double quad_math_hypot(double x, double y) { return qm_hypot(x, y); }

/* n values at once, so that a test can feed a million arguments from numpy: the same loop
 * for each function of one argument and of two. */
#define EACH_OF_ONE(name, f)                                                                 \
    QM_EXPORT void name(const double *x, double *out, long n)                                \
    {                                                                                        \
        long i;                                                                              \
        for (i = 0; i < n; ++i) out[i] = f(x[i]);                                            \
    }
#define EACH_OF_TWO(name, f)                                                                 \
    QM_EXPORT void name(const double *a, const double *b, double *out, long n)               \
    {                                                                                        \
        long i;                                                                              \
        for (i = 0; i < n; ++i) out[i] = f(a[i], b[i]);                                      \
    }

EACH_OF_TWO(quad_math_atan2_n, qm_atan2) /* (y, x) */
EACH_OF_ONE(quad_math_sin_n, qm_sin)
EACH_OF_ONE(quad_math_cos_n, qm_cos)
EACH_OF_TWO(quad_math_hypot_n, qm_hypot) /* (x, y) */
EACH_OF_ONE(quad_math_log_n, qm_log)
EACH_OF_ONE(quad_math_exp_n, qm_exp)

/* qm_atan2_try of n pairs: its results, and whether its rounding test decided each. */
QM_EXPORT void quad_math_atan2_try_n(const double *y, const double *x, double *out,
                                     double *decided, long n)
{
    long i;
    for (i = 0; i < n; ++i) decided[i] = qm_atan2_try(y[i], x[i], &out[i]);
}
