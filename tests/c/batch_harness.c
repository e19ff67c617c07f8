/*
 * Runs the batch library (libquadbatch.so / .dll) as quadfmu.batch does, from C, so that the
 * Windows wheel's DLL can be run under wine and compared with the Linux wheel's library.
 *
 *   batch_harness LIBRARY INPUT OUTPUT
 *
 * INPUT (little-endian, written by tests/packaging/test_wheels.py): int64 n, n_rows, n_steps, hold;
 * double step, internal_step; then params[n][n_params], int32 formulation[n],
 * initial[n][n_initial], inputs[n][n_rows][n_inputs], limits[7] (doubles unless said).
 * For each lane integrator the CPU runs, OUTPUT gets int32 isa, then final[n][n_outputs]
 * (doubles), int64 stop_step[n] and int32 stop_reason[n]. The vehicles fly in the order of
 * quad_batch_keys, as quadfmu.batch sorts them (stable). Exit status 0 on success.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library lib, const char *name)
{
    return (void *)(uintptr_t)GetProcAddress(lib, name);
}
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW); }
static void *symbol(Library lib, const char *name) { return dlsym(lib, name); }
#endif

typedef int (*LayoutFn)(int *, int *, int *, int *);
typedef int (*IsaCountFn)(void);
typedef int (*IsaSupportedFn)(int);
typedef void (*KeysFn)(long, const double *, const int *, const double *, long, int, long *);
typedef void (*RunFn)(const long *, const long *, long, long, double, double, const double *,
                      const int *, const double *, const double *, long, int, long,
                      const double *, long, const int *, int, int, void *, double *, long *,
                      int *, int);

static void *read_exactly(FILE *f, size_t size)
{
    void *p = malloc(size > 0 ? size : 1);
    if (p == NULL || fread(p, 1, size, f) != size) {
        fprintf(stderr, "short input\n");
        exit(2);
    }
    return p;
}

static void *must(Library lib, const char *name)
{
    void *p = symbol(lib, name);
    if (p == NULL) {
        fprintf(stderr, "the library has no %s\n", name);
        exit(2);
    }
    return p;
}

int main(int argc, char **argv)
{
    Library lib;
    LayoutFn layout;
    IsaCountFn isa_count;
    IsaSupportedFn isa_supported;
    KeysFn keys_fn;
    RunFn run;
    int n_params, n_initial, n_outputs, n_inputs, isa;
    int64_t header[4];
    double steps[2];
    long n, n_rows, i, j;
    double *params, *initial, *inputs, *limits, *final;
    int32_t *form32;
    int *formulation, *stop_reason;
    long *keys, *order, *stop_step;
    FILE *in, *out;

    if (argc != 4) {
        fprintf(stderr, "usage: batch_harness LIBRARY INPUT OUTPUT\n");
        return 2;
    }
    lib = open_library(argv[1]);
    if (lib == NULL) {
        fprintf(stderr, "cannot load %s\n", argv[1]);
        return 2;
    }
    layout = (LayoutFn)(uintptr_t)must(lib, "quad_batch_layout");
    isa_count = (IsaCountFn)(uintptr_t)must(lib, "quad_batch_isa_count");
    isa_supported = (IsaSupportedFn)(uintptr_t)must(lib, "quad_batch_isa_supported");
    keys_fn = (KeysFn)(uintptr_t)must(lib, "quad_batch_keys");
    run = (RunFn)(uintptr_t)must(lib, "quad_batch_run");
    layout(&n_params, &n_initial, &n_outputs, &n_inputs);

    in = fopen(argv[2], "rb");
    if (in == NULL) {
        fprintf(stderr, "cannot open %s\n", argv[2]);
        return 2;
    }
    if (fread(header, sizeof header, 1, in) != 1 || fread(steps, sizeof steps, 1, in) != 1) {
        fprintf(stderr, "short input\n");
        return 2;
    }
    n = (long)header[0];
    n_rows = (long)header[1];
    params = read_exactly(in, sizeof(double) * (size_t)(n * n_params));
    form32 = read_exactly(in, sizeof(int32_t) * (size_t)n);
    initial = read_exactly(in, sizeof(double) * (size_t)(n * n_initial));
    inputs = read_exactly(in, sizeof(double) * (size_t)(n * n_rows * n_inputs));
    limits = read_exactly(in, sizeof(double) * 7);
    fclose(in);

    formulation = malloc(sizeof(int) * (size_t)n);
    keys = malloc(sizeof(long) * (size_t)n);
    order = malloc(sizeof(long) * (size_t)n);
    stop_step = malloc(sizeof(long) * (size_t)n);
    stop_reason = malloc(sizeof(int) * (size_t)n);
    final = malloc(sizeof(double) * (size_t)(n * n_outputs));
    if (!formulation || !keys || !order || !stop_step || !stop_reason || !final) return 2;
    for (i = 0; i < n; ++i) formulation[i] = (int)form32[i];
    keys_fn(n, params, formulation, inputs, n_rows, 0, keys); /* 0: rows per vehicle */
    /* A stable insertion sort by key: numpy's argsort(kind="stable"). */
    for (i = 0; i < n; ++i) {
        const long v = i;
        for (j = i; j > 0 && keys[order[j - 1]] > keys[v]; --j) order[j] = order[j - 1];
        order[j] = v;
    }

    out = fopen(argv[3], "wb");
    if (out == NULL) {
        fprintf(stderr, "cannot open %s\n", argv[3]);
        return 2;
    }
    for (isa = 0; isa < isa_count(); ++isa) {
        int32_t isa32 = isa;
        if (!isa_supported(isa)) continue;
        run(order, keys, n, (long)header[2], steps[0], steps[1], params, formulation, initial,
            inputs, n_rows, 0, (long)header[3], limits, 0, NULL, 0, 0, NULL, final, stop_step,
            stop_reason, isa); /* record_every 0: no records, only the final outputs */
        fwrite(&isa32, sizeof isa32, 1, out);
        fwrite(final, sizeof(double), (size_t)(n * n_outputs), out);
        for (i = 0; i < n; ++i) {
            const int64_t s = stop_step[i];
            const int32_t r = stop_reason[i];
            fwrite(&s, sizeof s, 1, out);
            fwrite(&r, sizeof r, 1, out);
        }
    }
    fclose(out);
    printf("ok\n");
    return 0;
}
