/*
 * One ArduPilot JSON SITL frame in one call (quadfmu.sitl, docs/sitl.md): the servo packet
 * read, the PWM turned into the model's four inputs, the loaded Quadcopter FMU stepped by
 * 1 / frame_rate through its own fmi2SetReal/fmi2DoStep/fmi2GetReal (or FMI 3.0's), the row
 * recorded, the packet and reply logged and the reply written, with no Python between them
 * and no allocation but the recording's, which grows by doubling.
 *
 * Python keeps the socket, the FMU's loading and reset, and every rare case: a packet this
 * code does not serve (malformed, or a frame count that went back) comes back as a code and
 * Python says why or resets the vehicle, then calls again. The conversions are those of
 * quadfmu/sitl/frames.py (its docstring derives them) and the reply's fields those of
 * protocol.state_line; tests/sitl/test_sitl.py checks the two agree.
 */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200112L /* recvfrom, sendto, clock_gettime */
#endif
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#define QUAD_SITL_EXPORT __declspec(dllexport)
#elif defined(__GNUC__)
#define QUAD_SITL_EXPORT __attribute__((visibility("default")))
#else
#define QUAD_SITL_EXPORT
#endif

/* What quad_sitl_frame returns besides a reply's length (> 0). */
enum {
    SITL_SHORT = -1,        /* shorter than the header */
    SITL_MAGIC = -2,        /* neither magic */
    SITL_LENGTH = -3,       /* not the length of its magic */
    SITL_RATE_ZERO = -4,    /* frame_rate 0 */
    SITL_WENT_BACK = -5,    /* frame count below the last: reset, then call again */
    SITL_SET_FAILED = -6,   /* the FMU's SetReal/DoStep/GetReal said Discard or worse */
    SITL_STEP_FAILED = -7,
    SITL_GET_FAILED = -8,
    SITL_NOT_FINITE = -9,   /* a value read is NaN or infinite */
    SITL_NO_MEMORY = -10,
    SITL_TIMEOUT = -11,     /* quad_sitl_loop: no packet for the socket's timeout */
    SITL_SOCKET = -12,      /* quad_sitl_loop: the socket failed (errno says why) */
    SITL_NO_LOOP = -13      /* quad_sitl_loop: not on this platform (Python loops) */
};

/* The counts Python reads (quadfmu.sitl.bridge.Counters), in this order. */
enum { N_FRAMES, N_REPEATED, N_RESETS, N_DROPPED, N_COUNTS };

/* The values read each step start with quadfmu.sitl.plant.STATE, in its order. */
enum { V_X = 0, V_XDOT = 3, V_P = 9, V_Q0 = 12, V_N = 16, V_F = 20, N_STATE = 23 };

enum { MAGIC_16 = 18458, MAGIC_32 = 29569, HEADER = 8, REPLY_CAP = 1024 };

/* The FMU's functions come in as one generic function pointer type (C converts between
 * function pointer types, never between them and void *) and are called as their own. */
typedef void (*FmuFunction)(void);
typedef int (*Fmi2Set)(void *, const unsigned *, size_t, const double *);
typedef int (*Fmi2DoStep)(void *, double, double, int);
typedef int (*Fmi3Set)(void *, const unsigned *, size_t, const double *, size_t);
typedef int (*Fmi3DoStep)(void *, double, double, bool, bool *, bool *, bool *, double *);

typedef struct {
    void *component;
    int fmi3;
    FmuFunction set, do_step, get;
    const unsigned *input_refs, *read_refs;
    size_t n_read;
    double *values, *inputs; /* Python's arrays: n_read and 4 */
    double *clock;           /* time reached, base, k, h (Python's array of 4) */
    long long *counts;       /* N_COUNTS, Python's */
    int servo_of_rotor[4], rotor_of_motor[4];
    double pwm_min, pwm_max, max_rpm; /* max_rpm 0: throttles */
    int rpm_field, rangefinder;
    const long *record_at;  /* outputs recorded: indices into values */
    size_t n_record;
    double *rows;           /* time, inputs, recorded outputs: width doubles a row */
    size_t n_rows, row_cap;
    FILE *log;
    long long last_count;   /* -1: none yet */
    unsigned char source[128]; /* the address the last packet came from */
    unsigned source_len;
    int reply_len;
    char reply[REPLY_CAP];
} QuadSitl;

/* The plant (quadfmu.sitl.plant.Plant): the loaded FMU's functions and instance, the value
 * references of its four inputs and of what is read each step, and Python's arrays they go
 * to and come from. NULL when out of memory. */
QUAD_SITL_EXPORT void *quad_sitl_new(void *component, int fmi3, FmuFunction set,
                                     FmuFunction do_step, FmuFunction get,
                                     const unsigned *input_refs, const unsigned *read_refs,
                                     size_t n_read, double *values, double *inputs,
                                     double *clock)
{
    QuadSitl *s = calloc(1, sizeof *s);
    if (s == NULL)
        return NULL;
    s->component = component;
    s->fmi3 = fmi3;
    s->set = set;
    s->do_step = do_step;
    s->get = get;
    s->input_refs = input_refs;
    s->read_refs = read_refs;
    s->n_read = n_read;
    s->values = values;
    s->inputs = inputs;
    s->clock = clock;
    s->last_count = -1;
    return s;
}

/* The bridge (quadfmu.sitl.bridge.Bridge) over the plant: its counts, the servo of each
 * rotor and the motor order (frames.py), the PWM range, rpm = throttle * max_rpm (0: the
 * throttles themselves), the optional fields, the outputs recorded. Starts a new recording. */
QUAD_SITL_EXPORT void quad_sitl_serve(void *sitl, long long *counts, const int *servo_of_rotor,
                                      const int *rotor_of_motor, double pwm_min,
                                      double pwm_max, double max_rpm, int rpm_field,
                                      int rangefinder, const long *record_at, size_t n_record)
{
    QuadSitl *s = sitl;
    s->counts = counts;
    for (int k = 0; k < 4; k++) {
        s->servo_of_rotor[k] = servo_of_rotor[k];
        s->rotor_of_motor[k] = rotor_of_motor[k];
    }
    s->pwm_min = pwm_min;
    s->pwm_max = pwm_max;
    s->max_rpm = max_rpm;
    s->rpm_field = rpm_field;
    s->rangefinder = rangefinder;
    s->record_at = record_at;
    s->n_record = n_record;
    free(s->rows); /* its rows had the last bridge's width */
    s->rows = NULL;
    s->n_rows = s->row_cap = 0;
    s->last_count = -1;
}

QUAD_SITL_EXPORT void quad_sitl_free(void *sitl)
{
    QuadSitl *s = sitl;
    if (s == NULL)
        return;
    if (s->log != NULL)
        fclose(s->log);
    free(s->rows);
    free(s);
}

static int set_reals(QuadSitl *s, const unsigned *refs, size_t n, const double *v)
{
    return s->fmi3 ? ((Fmi3Set)s->set)(s->component, refs, n, v, n)
                   : ((Fmi2Set)s->set)(s->component, refs, n, v);
}

static int get_reals(QuadSitl *s)
{
    /* fmi2GetReal and fmi3GetFloat64 take the same arguments as their setters */
    double *v = s->values;
    return s->fmi3 ? ((Fmi3Set)s->get)(s->component, s->read_refs, s->n_read, v, s->n_read)
                   : ((Fmi2Set)s->get)(s->component, s->read_refs, s->n_read, v);
}

/* Reads every value at the time reached (after a reset too): 0 or a code. */
QUAD_SITL_EXPORT int quad_sitl_read(void *sitl)
{
    QuadSitl *s = sitl;
    if (get_reals(s) > 1)
        return SITL_GET_FAILED;
    for (size_t i = 0; i < s->n_read; i++)
        if (!isfinite(s->values[i]))
            return SITL_NOT_FINITE;
    return 0;
}

/* Holds the inputs for h from the time reached, t = base + k h (never accumulated; a new h
 * starts a new base at the time reached), and reads every value: 0 or a code. */
QUAD_SITL_EXPORT int quad_sitl_step(void *sitl, double h)
{
    QuadSitl *s = sitl;
    double *c = s->clock;
    if (h != c[3]) {
        c[1] = c[0];
        c[2] = 0.0;
        c[3] = h;
    }
    if (set_reals(s, s->input_refs, 4, s->inputs) > 1)
        return SITL_SET_FAILED;
    int status;
    if (s->fmi3) {
        bool event = false, terminate = false, early = false;
        double last = 0.0;
        status = ((Fmi3DoStep)s->do_step)(s->component, c[0], h, true, &event, &terminate, &early,
                                          &last);
    } else {
        status = ((Fmi2DoStep)s->do_step)(s->component, c[0], h, 1);
    }
    if (status > 1)
        return SITL_STEP_FAILED;
    c[2] += 1.0;
    c[0] = c[1] + c[2] * h;
    return quad_sitl_read(s);
}

/* Appends the row of the time reached: time, the four inputs, the recorded outputs. */
QUAD_SITL_EXPORT int quad_sitl_record(void *sitl)
{
    QuadSitl *s = sitl;
    size_t width = 5 + s->n_record;
    if (s->n_rows == s->row_cap) {
        size_t cap = s->row_cap ? 2 * s->row_cap : 4096;
        double *grown = realloc(s->rows, cap * width * sizeof *grown);
        if (grown == NULL)
            return SITL_NO_MEMORY;
        s->rows = grown;
        s->row_cap = cap;
    }
    double *row = s->rows + s->n_rows * width;
    row[0] = s->clock[0];
    memcpy(row + 1, s->inputs, 4 * sizeof *row);
    for (size_t j = 0; j < s->n_record; j++)
        row[5 + j] = s->values[s->record_at[j]];
    s->n_rows++;
    return 0;
}

/* The recording so far (n_rows rows of 5 + n_record doubles); quad_sitl_restart empties it
 * and forgets the last frame count (after Python reset the vehicle). */
QUAD_SITL_EXPORT const double *quad_sitl_rows(void *sitl, size_t *n_rows)
{
    QuadSitl *s = sitl;
    *n_rows = s->n_rows;
    return s->rows;
}

QUAD_SITL_EXPORT void quad_sitl_restart(void *sitl)
{
    QuadSitl *s = sitl;
    s->n_rows = 0;
    s->last_count = -1;
}

/* The frame log (quadfmu.sitl.bridge.read_frame_log): uint16 packet and reply lengths, then
 * both. NULL closes it. 0, or -1 when the file does not open or a write to the one closed
 * failed (a full disk: the log is short). */
QUAD_SITL_EXPORT int quad_sitl_log(void *sitl, const char *path)
{
    QuadSitl *s = sitl;
    int failed = 0;
    if (s->log != NULL) {
        failed = ferror(s->log) != 0;
        failed |= fclose(s->log) != 0;
        s->log = NULL;
    }
    if (path == NULL)
        return failed ? -1 : 0;
    s->log = fopen(path, "wb");
    return s->log == NULL ? -1 : 0;
}

static unsigned read_u16(const unsigned char *p)
{
    return (unsigned)p[0] | (unsigned)p[1] << 8;
}

static void log_frame(QuadSitl *s, const unsigned char *packet, size_t n)
{
    unsigned char lengths[4] = {(unsigned char)(n & 0xff), (unsigned char)(n >> 8),
                                (unsigned char)(s->reply_len & 0xff),
                                (unsigned char)(s->reply_len >> 8)};
    fwrite(lengths, 1, 4, s->log);
    fwrite(packet, 1, n, s->log);
    fwrite(s->reply, 1, (size_t)s->reply_len, s->log);
}

/* Numbers as ArduPilot reads them (SIM_JSON.cpp): the timestamp and the position into
 * doubles, by printf's %.17g (17 significant digits give the double back), the rest into
 * floats, written here with 9 (which give the float back) at a tenth of printf's cost, the
 * reply's largest part. No spaces: ArduPilot's sscanf patterns have none between numbers. */
static char *put(char *at, const char *text)
{
    size_t n = strlen(text);
    memcpy(at, text, n);
    return at + n;
}

static char *put_double(char *at, double v)
{
    return at + sprintf(at, "%.17g", v == 0.0 ? 0.0 : v); /* -0 as 0 */
}

/* 10^k, k in [0, 22]: exact doubles, so v * 10^k and v / 10^k round once. */
static const double POW10[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                 1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* v with 9 significant digits, d.dddddddde-XX without trailing zeros (no exponent for
 * 1 <= |v| < 10): what sscanf's %f reads into the float nearest v. Magnitudes beyond
 * 1e-14 .. 1e14 (none in a flight) go through printf. */
static char *put_float(char *at, double v)
{
    if (v == 0.0) {
        *at++ = '0';
        return at;
    }
    double a = fabs(v);
    if (!(a >= 1e-14 && a < 1e14))
        return at + sprintf(at, "%.9g", v);
    int e = (int)floor(log10(a));
    double scaled = 8 - e >= 0 ? a * POW10[8 - e] : a / POW10[e - 8];
    long long digits = llround(scaled);
    if (digits >= 1000000000LL) { /* log10 or the rounding went up a decade */
        e++;
        digits = llround(8 - e >= 0 ? a * POW10[8 - e] : a / POW10[e - 8]);
    } else if (digits < 100000000LL) {
        e--;
        digits = llround(8 - e >= 0 ? a * POW10[8 - e] : a / POW10[e - 8]);
    }
    char text[9];
    for (int i = 8; i >= 0; i--, digits /= 10)
        text[i] = (char)('0' + digits % 10);
    int last = 8;
    while (last > 0 && text[last] == '0')
        last--;
    if (v < 0.0)
        *at++ = '-';
    *at++ = text[0];
    if (last > 0) {
        *at++ = '.';
        memcpy(at, text + 1, (size_t)last);
        at += last;
    }
    if (e != 0) {
        int m = e < 0 ? -e : e;
        *at++ = 'e';
        *at++ = e < 0 ? '-' : '+';
        *at++ = (char)('0' + m / 10);
        *at++ = (char)('0' + m % 10);
    }
    return at;
}

static char *put_vector(char *at, const double *v, int n, int doubles)
{
    *at++ = '[';
    for (int i = 0; i < n; i++) {
        if (i > 0)
            *at++ = ',';
        at = doubles ? put_double(at, v[i]) : put_float(at, v[i]);
    }
    *at++ = ']';
    return at;
}

/* The reply of protocol.state_line from the values at the time reached, NED and FRD. */
static void write_reply(QuadSitl *s)
{
    const double *v = s->values;
    const double half_sqrt2 = sqrt(0.5);
    double gyro[3] = {v[V_P], -v[V_P + 1], -v[V_P + 2]};
    double accel[3] = {v[V_F], -v[V_F + 1], -v[V_F + 2]};
    double position[3] = {v[V_X + 1], v[V_X], -v[V_X + 2]};
    double velocity[3] = {v[V_XDOT + 1], v[V_XDOT], -v[V_XDOT + 2]};
    double w = v[V_Q0], x = v[V_Q0 + 1], y = v[V_Q0 + 2], z = v[V_Q0 + 3];
    double quaternion[4] = {half_sqrt2 * (w + z), half_sqrt2 * (x + y), half_sqrt2 * (x - y),
                            half_sqrt2 * (w - z)};
    char *at = s->reply;
    at = put(at, "\n{\"timestamp\":");
    at = put_double(at, s->clock[0]);
    at = put(at, ",\"imu\":{\"gyro\":");
    at = put_vector(at, gyro, 3, 0);
    at = put(at, ",\"accel_body\":");
    at = put_vector(at, accel, 3, 0);
    at = put(at, "},\"position\":");
    at = put_vector(at, position, 3, 1);
    at = put(at, ",\"velocity\":");
    at = put_vector(at, velocity, 3, 0);
    at = put(at, ",\"quaternion\":");
    at = put_vector(at, quaternion, 4, 0);
    if (s->rpm_field) {
        double rpm[4];
        for (int k = 0; k < 4; k++)
            rpm[k] = v[V_N + s->rotor_of_motor[k]];
        at = put(at, ",\"motor\":{\"rpm\":");
        at = put_vector(at, rpm, 4, 0);
        at = put(at, "}");
    }
    if (s->rangefinder) {
        at = put(at, ",\"rng_1\":");
        at = put_float(at, v[V_X + 2] > 0.0 ? v[V_X + 2] : 0.0);
    }
    at = put(at, "}\n");
    s->reply_len = (int)(at - s->reply);
}

/* One datagram: the reply's length (the reply is quad_sitl_reply), or a code (the enum). */
QUAD_SITL_EXPORT int quad_sitl_frame(void *sitl, const unsigned char *packet, size_t n)
{
    QuadSitl *s = sitl;
    if (n < HEADER)
        return SITL_SHORT;
    unsigned magic = read_u16(packet), frame_rate = read_u16(packet + 2);
    if (magic != MAGIC_16 && magic != MAGIC_32)
        return SITL_MAGIC;
    if (n != HEADER + 2 * (magic == MAGIC_16 ? 16u : 32u))
        return SITL_LENGTH;
    if (frame_rate == 0)
        return SITL_RATE_ZERO;
    long long count = (long long)(read_u16(packet + 4) | (uint32_t)read_u16(packet + 6) << 16);
    if (count == s->last_count) { /* answered again, not logged: the log holds the steps */
        s->counts[N_REPEATED]++;
        return s->reply_len;
    }
    if (s->last_count >= 0 && count < s->last_count)
        return SITL_WENT_BACK;
    s->last_count = count;
    for (int k = 0; k < 4; k++) {
        double pwm = read_u16(packet + HEADER + 2 * s->servo_of_rotor[k]);
        double throttle = (pwm - s->pwm_min) / (s->pwm_max - s->pwm_min);
        throttle = throttle < 0.0 ? 0.0 : throttle > 1.0 ? 1.0 : throttle;
        s->inputs[k] = s->max_rpm > 0.0 ? throttle * s->max_rpm : throttle;
    }
    int status = quad_sitl_step(s, 1.0 / frame_rate);
    if (status != 0)
        return status;
    s->counts[N_FRAMES]++;
    status = quad_sitl_record(s);
    if (status != 0)
        return status;
    write_reply(s);
    if (s->log != NULL)
        log_frame(s, packet, n);
    return s->reply_len;
}

QUAD_SITL_EXPORT const char *quad_sitl_reply(void *sitl)
{
    return ((QuadSitl *)sitl)->reply;
}

/* The UDP loop for POSIX systems: datagrams from the socket fd (blocking, with a receive
 * timeout) answered to where each came from, until one this code does not serve. Returns
 * that one's code (it is in the packet buffer, its address kept: quad_sitl_send answers
 * it), SITL_TIMEOUT when the timeout passed without a packet (Python then looks at its stop
 * flag and its signals) or SITL_SOCKET. seen[0] and seen[1] get the monotonic clock of the
 * first and the last packet (seen[0] only while it is 0), s, and seen[2] the last one's
 * length, bytes. */
#if defined(_WIN32)
QUAD_SITL_EXPORT int quad_sitl_loop(void *sitl, int fd, unsigned char *packet, size_t cap,
                                    double *seen)
{
    (void)sitl, (void)fd, (void)packet, (void)cap, (void)seen;
    return SITL_NO_LOOP;
}

QUAD_SITL_EXPORT int quad_sitl_send(void *sitl, int fd, int length)
{
    (void)sitl, (void)fd, (void)length;
    return SITL_NO_LOOP;
}
#else
#include <errno.h>
#include <sys/socket.h>
#include <time.h>

static double monotonic(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
}

QUAD_SITL_EXPORT int quad_sitl_send(void *sitl, int fd, int length)
{
    QuadSitl *s = sitl;
    ssize_t sent = sendto(fd, s->reply, (size_t)length, 0, (struct sockaddr *)s->source,
                          (socklen_t)s->source_len);
    return sent == length ? 0 : SITL_SOCKET;
}

QUAD_SITL_EXPORT int quad_sitl_loop(void *sitl, int fd, unsigned char *packet, size_t cap,
                                    double *seen)
{
    QuadSitl *s = sitl;
    for (;;) {
        socklen_t source_len = sizeof s->source;
        ssize_t n = recvfrom(fd, packet, cap, 0, (struct sockaddr *)s->source, &source_len);
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR)
                return SITL_TIMEOUT; /* EINTR: a signal for Python to handle */
            return SITL_SOCKET;
        }
        s->source_len = (unsigned)source_len;
        seen[1] = monotonic();
        if (seen[0] == 0.0)
            seen[0] = seen[1];
        seen[2] = (double)n;
        int code = quad_sitl_frame(s, packet, (size_t)n);
        if (code <= 0)
            return code;
        if (quad_sitl_send(s, fd, code) != 0)
            return SITL_SOCKET;
    }
}
#endif
