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

/* n values at once, so that a test can feed a million arguments from numpy. */
QM_EXPORT void quad_math_atan2_n(const double *y, const double *x, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_atan2(y[i], x[i]);
}

QM_EXPORT void quad_math_sin_n(const double *x, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_sin(x[i]);
}

QM_EXPORT void quad_math_cos_n(const double *x, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_cos(x[i]);
}

QM_EXPORT void quad_math_hypot_n(const double *x, const double *y, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_hypot(x[i], y[i]);
}

QM_EXPORT void quad_math_log_n(const double *x, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_log(x[i]);
}

QM_EXPORT void quad_math_exp_n(const double *x, double *out, long n)
{
    long i;
    for (i = 0; i < n; ++i) out[i] = qm_exp(x[i]);
}

/* qm_atan2_try of n pairs: its results, and whether its rounding test decided each. */
QM_EXPORT void quad_math_atan2_try_n(const double *y, const double *x, double *out,
                                     double *decided, long n)
{
    long i;
    for (i = 0; i < n; ++i) decided[i] = qm_atan2_try(y[i], x[i], &out[i]);
}
