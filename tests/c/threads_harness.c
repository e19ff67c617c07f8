/*
 * Instances of one FMU must not share anything: the importer that runs them from several
 * threads, or interleaves their calls from one, sees each fly its own flight, bit for bit.
 *
 *     threads_harness BINARY TOKEN RESOURCES cs|me NX H INPUTS OUTPUTS [ITERATIONS ROUNDS]
 *
 * RESOURCES is the resource location as the standard wants it (FMI 2.0: a file URI, FMI 3.0:
 * a path ending in a separator), NX the number of continuous states (Model Exchange).
 * INPUTS is "vr:base:amplitude,..." (input k of instance i at iteration j is base +
 * amplitude sin(0.1 j + 0.7 i + k)), OUTPUTS is "vr,...". Built with -DFMI3 for an FMI 3.0
 * binary, else for FMI 2.0. Each of N_INSTANCES instances records its outputs in
 * initialization mode after its first inputs, then iterates: in co-simulation doStep(H), set
 * the inputs, read the outputs (their direct feedthrough included); in Model Exchange set the
 * inputs, the time and the states, read the derivatives and the outputs, and take an Euler
 * step of H.
 *
 * 1. reference: each instance alone, one after the other;
 * 2. lockstep, in this thread: each stage of an iteration for every instance before the next
 *    stage: a flag or buffer shared between instances ("the outputs are up to date") hands
 *    one instance's answer to another, every time;
 * 3. threads: one thread per instance, repeated until calls of the same function have
 *    overlapped MIN_OVERLAPS times (counted around each call) or MAX_ROUNDS rounds: a static
 *    buffer inside a call gives wrong bits when the calls meet in it.
 * Every recorded value must be the reference's, bit for bit. With ITERATIONS and ROUNDS given
 * the run is short and counts nothing, for a race detector (valgrind's helgrind), which sees
 * two threads touch the same memory unordered whether or not their calls met. Prints the
 * overlaps and "N passed, N failed"; exit status 0 only if every check passed. Driver:
 * tests/fmu/test_fmu_threads.py.
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <dlfcn.h>

#ifdef FMI3
#include "fmi3Functions.h"
typedef fmi3Instance Instance;
typedef fmi3ValueReference Vr;
#else
#include "fmi2Functions.h"
typedef fmi2Component Instance;
typedef fmi2ValueReference Vr;
#endif

#define N_INSTANCES 8
#define N_ITERATIONS 150 /* at most; the ITERATIONS argument may ask for fewer */
#define MAX_IO 256
#define MAX_NX 64
#define MIN_OVERLAPS 200
#define MAX_ROUNDS 20

static int passed = 0, failed = 0;
static int model_exchange;
static double H;
static size_t n_in, n_out, nx;
static Vr in_vr[MAX_IO], out_vr[MAX_IO];
static double in_base[MAX_IO], in_amp[MAX_IO];
static int n_iterations = N_ITERATIONS, max_rounds = MAX_ROUNDS;
static const char *token;
static char resources[4096];

/* What one instance records per iteration: its outputs, and its derivatives (ME). */
#define RECORD (MAX_IO + MAX_NX)
static double reference[N_INSTANCES][N_ITERATIONS][RECORD];

#define FUNCTIONS3(X)                                                                      \
    X(InstantiateCoSimulation) X(InstantiateModelExchange) X(FreeInstance)                 \
    X(EnterInitializationMode) X(ExitInitializationMode) X(UpdateDiscreteStates)           \
    X(EnterContinuousTimeMode) X(DoStep) X(SetFloat64) X(GetFloat64) X(SetTime)           \
    X(SetContinuousStates) X(GetContinuousStates) X(GetContinuousStateDerivatives)
#define FUNCTIONS2(X)                                                                      \
    X(Instantiate) X(FreeInstance) X(SetupExperiment) X(EnterInitializationMode)           \
    X(ExitInitializationMode) X(NewDiscreteStates) X(EnterContinuousTimeMode) X(DoStep)   \
    X(SetReal) X(GetReal) X(SetTime) X(SetContinuousStates) X(GetContinuousStates)         \
    X(GetDerivatives)

#ifdef FMI3
#define FUNCTIONS FUNCTIONS3
#define PREFIX "fmi3"
#define FIELD(name) fmi3##name##TYPE *name;
#else
#define FUNCTIONS FUNCTIONS2
#define PREFIX "fmi2"
#define FIELD(name) fmi2##name##TYPE *name;
#endif
static struct { FUNCTIONS(FIELD) } api;
#undef FIELD

static int load(const char *path)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL), *address;
    int missing = 0;
    if (lib == NULL) {
        printf("FAIL dlopen %s: %s\n", path, dlerror());
        return 1;
    }
#define RESOLVE(name)                                                                      \
    address = dlsym(lib, PREFIX #name);                                                    \
    memcpy(&api.name, &address, sizeof address);                                           \
    if (address == NULL) {                                                                 \
        printf("FAIL missing " PREFIX #name "\n");                                         \
        ++missing;                                                                         \
    }
    FUNCTIONS(RESOLVE)
#undef RESOLVE
    return missing;
}

/* ---- the overlap counter: calls of one function in progress in several threads ---------- */

enum { CALL_STEP, CALL_DERIVATIVES, CALL_GET, N_CALLS };
static pthread_mutex_t counter_lock = PTHREAD_MUTEX_INITIALIZER;
static int in_progress[N_CALLS];
static long overlaps[N_CALLS];

/* Off under a race detector (helgrind): the counter's lock would order the calls it
 * brackets, and the detector would see no race between them. */
static int counting = 1;

static void enter(int call)
{
    if (!counting) return;
    pthread_mutex_lock(&counter_lock);
    if (in_progress[call]++ > 0) ++overlaps[call];
    pthread_mutex_unlock(&counter_lock);
}

static void leave(int call)
{
    if (!counting) return;
    pthread_mutex_lock(&counter_lock);
    --in_progress[call];
    pthread_mutex_unlock(&counter_lock);
}

/* ---- one instance ---------------------------------------------------------------------- */

#ifdef FMI3
static void log_message(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                        fmi3String message)
{
    (void)env; (void)category;
    if (status >= fmi3Error) printf("log: %s\n", message);
}
#else
static void log_message(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                        fmi2String category, fmi2String message, ...)
{
    (void)env; (void)name; (void)category;
    if (status >= fmi2Error) printf("log: %s\n", message);
}
static const fmi2CallbackFunctions CALLBACKS = {log_message, calloc, free, NULL, NULL};
#endif

typedef struct {
    int index;
    Instance c;
    double t, x[MAX_NX];
    double (*record)[RECORD];
} Run;

static int ok(int status, const char *what)
{
    if (status == 0) return 1;
    printf("FAIL %s returned %d\n", what, status);
    return 0;
}

/* Instantiated and in initialization mode. */
static int create(Run *r, int index)
{
    char name[32];
    snprintf(name, sizeof name, "inst%d", index);
    r->index = index;
    r->t = 0.0;
#ifdef FMI3
    r->c = model_exchange
               ? api.InstantiateModelExchange(name, token, resources, fmi3False, fmi3False,
                                              NULL, log_message)
               : api.InstantiateCoSimulation(name, token, resources, fmi3False, fmi3False,
                                             fmi3False, fmi3False, NULL, 0, NULL, log_message,
                                             NULL);
    if (r->c == NULL) return ok(1, "instantiate");
    return ok(api.EnterInitializationMode(r->c, fmi3False, 0.0, 0.0, fmi3False, 0.0), "enter");
#else
    r->c = api.Instantiate(name, model_exchange ? fmi2ModelExchange : fmi2CoSimulation, token,
                           resources, &CALLBACKS, fmi2False, fmi2False);
    if (r->c == NULL) return ok(1, "instantiate");
    return ok(api.SetupExperiment(r->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "setup") &&
           ok(api.EnterInitializationMode(r->c), "enter");
#endif
}

/* Out of initialization mode; Model Exchange on to continuous-time mode. */
static int finish_initialization(Run *r)
{
#ifdef FMI3
    if (!ok(api.ExitInitializationMode(r->c), "exit")) return 0;
    if (model_exchange) {
        fmi3Boolean b1, b2, b3, b4, b5;
        fmi3Float64 next;
        if (!ok(api.UpdateDiscreteStates(r->c, &b1, &b2, &b3, &b4, &b5, &next), "update") ||
            !ok(api.EnterContinuousTimeMode(r->c), "continuous") ||
            !ok(api.GetContinuousStates(r->c, r->x, nx), "states"))
            return 0;
    }
#else
    if (!ok(api.ExitInitializationMode(r->c), "exit")) return 0;
    if (model_exchange) {
        fmi2EventInfo info;
        if (!ok(api.NewDiscreteStates(r->c, &info), "new discrete states") ||
            !ok(api.EnterContinuousTimeMode(r->c), "continuous") ||
            !ok(api.GetContinuousStates(r->c, r->x, nx), "states"))
            return 0;
    }
#endif
    return 1;
}

static int set_inputs(Run *r, int j)
{
    double u[MAX_IO];
    size_t k;
    for (k = 0; k < n_in; ++k)
        u[k] = in_base[k] + in_amp[k] * sin(0.1 * j + 0.7 * r->index + (double)k);
#ifdef FMI3
    return ok(api.SetFloat64(r->c, in_vr, n_in, u, n_in), "set inputs");
#else
    return ok(api.SetReal(r->c, in_vr, n_in, u), "set inputs");
#endif
}

/* Co-simulation: the step; Model Exchange: the time and the states. */
static int advance(Run *r)
{
    int status;
    if (!model_exchange) {
        enter(CALL_STEP);
#ifdef FMI3
        {
            fmi3Boolean event, terminate, early;
            fmi3Float64 last;
            status = api.DoStep(r->c, r->t, H, fmi3True, &event, &terminate, &early, &last);
        }
#else
        status = api.DoStep(r->c, r->t, H, fmi2True);
#endif
        leave(CALL_STEP);
        r->t += H;
        return ok(status, "doStep");
    }
    return ok(api.SetTime(r->c, r->t), "setTime") &&
           ok(api.SetContinuousStates(r->c, r->x, nx), "setContinuousStates");
}

static int read_outputs(Run *r, int j)
{
    int status;
    enter(CALL_GET);
#ifdef FMI3
    status = api.GetFloat64(r->c, out_vr, n_out, r->record[j], n_out);
#else
    status = api.GetReal(r->c, out_vr, n_out, r->record[j]);
#endif
    leave(CALL_GET);
    return ok(status, "get outputs");
}

/* The outputs (and derivatives, with an Euler step) into record[j]. */
static int read_back(Run *r, int j)
{
    double *rec = r->record[j];
    int status;
    size_t k;
    if (model_exchange) {
        enter(CALL_DERIVATIVES);
#ifdef FMI3
        status = api.GetContinuousStateDerivatives(r->c, rec + n_out, nx);
#else
        status = api.GetDerivatives(r->c, rec + n_out, nx);
#endif
        leave(CALL_DERIVATIVES);
        if (!ok(status, "derivatives")) return 0;
        for (k = 0; k < nx; ++k) r->x[k] += H * rec[n_out + k];
        r->t += H;
    }
    return read_outputs(r, j);
}

/* One iteration j >= 1. Co-simulation sets the inputs after the step, so that the outputs
 * read show their direct feedthrough (a shared "up to date" flag then serves stale ones);
 * Model Exchange sets them before the states. */
static int iterate(Run *r, int j)
{
    if (model_exchange) return set_inputs(r, j) && advance(r) && read_back(r, j);
    return advance(r) && set_inputs(r, j) && read_back(r, j);
}

static void destroy(Run *r) { api.FreeInstance(r->c); }

/* Record 0: the outputs in initialization mode after the first inputs (and start values). */
static int fly_alone(Run *r)
{
    int j;
    if (!set_inputs(r, 0) || !read_outputs(r, 0) || !finish_initialization(r)) return 0;
    for (j = 1; j < n_iterations; ++j)
        if (!iterate(r, j)) return 0;
    return 1;
}

static void *thread_main(void *arg)
{
    Run *r = (Run *)arg;
    if (!fly_alone(r)) r->index = -1;
    return NULL;
}

/* Whether every record is the reference's, bit for bit; counts one check per instance. */
static void compare(const char *phase, Run runs[], double (*records)[N_ITERATIONS][RECORD])
{
    const size_t width = n_out + (model_exchange ? nx : 0);
    int i;
    for (i = 0; i < N_INSTANCES; ++i) {
        if (runs[i].index < 0 || memcmp(records[i], reference[i],
                                        sizeof(double) * RECORD * N_ITERATIONS) != 0) {
            int j = 0;
            size_t k = 0;
            for (j = 0; j < n_iterations && runs[i].index >= 0; ++j)
                for (k = 0; k < width; ++k)
                    if (memcmp(&records[i][j][k], &reference[i][j][k], sizeof(double)) != 0)
                        goto found;
        found:
            ++failed;
            printf("FAIL %s: instance %d differs from its flight alone (iteration %d, value "
                   "%lu)\n", phase, i, j, (unsigned long)k);
        } else {
            ++passed;
        }
    }
}

static double records[N_INSTANCES][N_ITERATIONS][RECORD];

static int parse(const char *inputs, const char *outputs)
{
    const char *p = inputs;
    char *end;
    while (*p && n_in < MAX_IO) {
        in_vr[n_in] = (Vr)strtoul(p, &end, 10);
        in_base[n_in] = strtod(end + 1, &end);
        in_amp[n_in] = strtod(end + 1, &end);
        ++n_in;
        p = *end == ',' ? end + 1 : end;
    }
    p = outputs;
    while (*p && n_out < MAX_IO) {
        out_vr[n_out++] = (Vr)strtoul(p, &end, 10);
        p = *end == ',' ? end + 1 : end;
    }
    return n_out > 0;
}

int main(int argc, char **argv)
{
    static Run runs[N_INSTANCES];
    pthread_t threads[N_INSTANCES];
    int i, j, round;
    if (argc != 9 && argc != 11) {
        fprintf(stderr, "usage: %s BINARY TOKEN RESOURCES cs|me NX H INPUTS OUTPUTS "
                "[ITERATIONS ROUNDS]\n", argv[0]);
        return 2;
    }
    if (argc == 11) { /* a run under a race detector: short, and nothing orders the calls */
        counting = 0;
        n_iterations = atoi(argv[9]);
        max_rounds = atoi(argv[10]);
        if (n_iterations < 2 || n_iterations > N_ITERATIONS || max_rounds < 1) return 2;
    }
    token = argv[2];
    snprintf(resources, sizeof resources, "%s", argv[3]);
    model_exchange = strcmp(argv[4], "me") == 0;
    nx = (size_t)atoi(argv[5]);
    H = atof(argv[6]);
    if (nx > MAX_NX || !parse(argv[7], argv[8]) || load(argv[1]) != 0) return 1;

    /* 1. Each instance alone. */
    for (i = 0; i < N_INSTANCES; ++i) {
        runs[i].record = reference[i];
        if (!create(&runs[i], i)) return 1;
        if (!fly_alone(&runs[i])) return 1;
        destroy(&runs[i]);
    }

    /* 2. All instances in lockstep, in this thread. */
    memset(records, 0, sizeof records);
    for (i = 0; i < N_INSTANCES; ++i) {
        runs[i].record = records[i];
        if (!create(&runs[i], i)) return 1;
    }
    for (i = 0; i < N_INSTANCES; ++i) set_inputs(&runs[i], 0);
    for (i = 0; i < N_INSTANCES; ++i) read_outputs(&runs[i], 0);
    for (i = 0; i < N_INSTANCES; ++i) finish_initialization(&runs[i]);
    for (j = 1; j < n_iterations; ++j) {
        for (i = 0; i < N_INSTANCES; ++i) {
            if (model_exchange) set_inputs(&runs[i], j); else advance(&runs[i]);
        }
        for (i = 0; i < N_INSTANCES; ++i) {
            if (model_exchange) advance(&runs[i]); else set_inputs(&runs[i], j);
        }
        for (i = 0; i < N_INSTANCES; ++i) read_back(&runs[i], j);
    }
    compare("lockstep", runs, records);
    for (i = 0; i < N_INSTANCES; ++i) destroy(&runs[i]);

    /* 3. One thread per instance, until the calls have overlapped often enough. */
    for (round = 0; round < max_rounds; ++round) {
        const int call = model_exchange ? CALL_DERIVATIVES : CALL_STEP;
        memset(records, 0, sizeof records);
        for (i = 0; i < N_INSTANCES; ++i) {
            runs[i].record = records[i];
            if (!create(&runs[i], i)) return 1;
        }
        for (i = 0; i < N_INSTANCES; ++i)
            if (pthread_create(&threads[i], NULL, thread_main, &runs[i]) != 0) return 1;
        for (i = 0; i < N_INSTANCES; ++i) pthread_join(threads[i], NULL);
        compare("threads", runs, records);
        for (i = 0; i < N_INSTANCES; ++i) destroy(&runs[i]);
        if (overlaps[call] >= MIN_OVERLAPS && overlaps[CALL_GET] >= MIN_OVERLAPS) break;
    }
    printf("overlaps: doStep %ld, derivatives %ld, get %ld in %d rounds\n", overlaps[CALL_STEP],
           overlaps[CALL_DERIVATIVES], overlaps[CALL_GET], round < max_rounds ? round + 1 : round);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 && passed > 0 ? 0 : 1;
}
