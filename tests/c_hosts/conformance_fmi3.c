/*
 * conformance_fmi3: an FMI 3.0 co-simulation host in C that calls what the standard forbids.
 *
 *   conformance_fmi3 check K FMU...
 *   conformance_fmi3 threads ROUNDS FMU1 FMU2
 *
 * FMU: "DIR,ID,TOKEN,STEP,IN,OUT,FIXED": an extracted FMU, its modelIdentifier, its
 * instantiationToken, and the value references of a Real input, a Real output and a Real fixed
 * parameter (-1: the FMU has none); STEP: its communication step. "check" runs "illegal" and
 * "states" below on each FMU in turn, in this one process.
 *
 * illegal: every call of the state machine that is illegal in the state reached (and setting an
 *   output, or a fixed parameter after initialisation) must return fmi3Error and log one line
 *   naming the call and the state; a refused set must leave the value as it was;
 *   fmi3FreeFMUState with a NULL state is ignored (fmi3OK, nothing logged).
 * states: K steps; after each, the state is got (twice) into the SAME slot, serialised, deserialised
 *   (into one reused slot) and set into a second instance, whose output must then be the
 *   first's, bit for bit; both instances then step on to the same output bits.
 * threads: ROUNDS times, two threads instantiate the two FMUs at the same moment, run 3 steps
 *   and free them.
 * Prints "ok ..." and exits 0, or prints what failed and exits 1.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#if defined(__aarch64__)
#define PLATFORM "aarch64-linux"
#else
#define PLATFORM "x86_64-linux"
#endif

typedef struct {
    void *lib;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init_;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3EnterStepModeTYPE *enter_step_mode;
    fmi3TerminateTYPE *terminate;
    fmi3ResetTYPE *reset;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetFloat64TYPE *set_float64;
    fmi3DoStepTYPE *do_step_;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *state_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
    char path[8192], token[256];
    double h; /* the communication step */
} Fmu;

/* The last message logged at Error by each instance's logger, and how many there were. */
typedef struct {
    int errors;
    char last[4096];
} Log;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    Log *log = (Log *)env;
    (void)category;
    if (log == NULL || status < fmi3Error) return;
    log->errors++;
    snprintf(log->last, sizeof log->last, "%s", message ? message : "");
}

static int failures;

static void fail(const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stdout, fmt, ap);
    va_end(ap);
    fputc('\n', stdout);
    failures++;
}

static int load(Fmu *f, const char *dir, const char *id, const char *guid) {
    char path[8192];
    snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s.so", dir, id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL); /* as hosts do: each FMU's symbols its own */
    if (f->lib == NULL) return fprintf(stdout, "cannot load %s: %s\n", path, dlerror()), -1;
#define SYM(field, name)                                                                       \
    if ((*(void **)&f->field = dlsym(f->lib, name)) == NULL)                                   \
        return fprintf(stdout, "%s is missing\n", name), -1;
    SYM(instantiate, "fmi3InstantiateCoSimulation")
    SYM(free_instance, "fmi3FreeInstance")
    SYM(enter_init_, "fmi3EnterInitializationMode")
    SYM(exit_init, "fmi3ExitInitializationMode")
    SYM(enter_step_mode, "fmi3EnterStepMode")
    SYM(terminate, "fmi3Terminate")
    SYM(reset, "fmi3Reset")
    SYM(get_float64, "fmi3GetFloat64")
    SYM(set_float64, "fmi3SetFloat64")
    SYM(do_step_, "fmi3DoStep")
    SYM(get_state, "fmi3GetFMUState")
    SYM(set_state, "fmi3SetFMUState")
    SYM(free_state, "fmi3FreeFMUState")
    SYM(state_size, "fmi3SerializedFMUStateSize")
    SYM(serialize, "fmi3SerializeFMUState")
    SYM(deserialize, "fmi3DeserializeFMUState")
    snprintf(f->path, sizeof f->path, "%s/resources/", dir);
    snprintf(f->token, sizeof f->token, "%s", guid);
    return 0;
}

static fmi3Instance instantiate(Fmu *f, const char *name, Log *log) {
    return f->instantiate(name, f->token, f->path, fmi3False, fmi3False, fmi3False, fmi3False,
                          NULL, 0, log, logger, NULL);
}

/* The FMI 2.0-shaped calls this host makes, on FMI 3.0. */
static fmi3Status enter_init(Fmu *f, fmi3Instance c) {
    return f->enter_init_(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
}
static fmi3Status do_step(Fmu *f, fmi3Instance c, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return f->do_step_(c, t, h, fmi3True, &event, &terminate, &early, &last);
}
static fmi3Status get_real(Fmu *f, fmi3Instance c, const fmi3ValueReference *vr, double *v) {
    return f->get_float64(c, vr, 1, v, 1);
}
static fmi3Status set_real(Fmu *f, fmi3Instance c, const fmi3ValueReference *vr, double *v) {
    return f->set_float64(c, vr, 1, v, 1);
}

static int start(Fmu *f, fmi3Instance c) {
    return enter_init(f, c) > fmi3Warning || f->exit_init(c) > fmi3Warning;
}

/* The call returned Error and logged one more line that names `call` and `state`. */
static void expect_refused(Log *log, int errors_before, fmi3Status status, const char *what,
                           const char *call, const char *state) {
    if (status != fmi3Error) {
        fail("%s: returned %d, not fmi3Error", what, (int)status);
    } else if (log->errors != errors_before + 1) {
        fail("%s: logged %d error lines, not 1", what, log->errors - errors_before);
    } else if (strstr(log->last, call) == NULL || (state && strstr(log->last, state) == NULL)) {
        fail("%s: the logged line does not name %s%s%s: %s", what, call, state ? " and " : "",
             state ? state : "", log->last);
    }
}

#define ILLEGAL(call_text, state, expr)                                                        \
    do {                                                                                       \
        int before_ = log.errors;                                                              \
        fmi3Status st_ = (expr);                                                               \
        expect_refused(&log, before_, st_, call_text " in " state, call_text, state);          \
        checks++;                                                                              \
    } while (0)

static int run_illegal(Fmu *f, double h, long in, long out, long fixed) {
    Log log = {0, ""};
    fmi3Instance c = instantiate(f, "conformance", &log);
    fmi3FMUState none = NULL;
    fmi3ValueReference vin = (fmi3ValueReference)in, vout = (fmi3ValueReference)out;
    fmi3ValueReference vfix = (fmi3ValueReference)fixed;
    double x = 0.25, before = 0.0, after = 0.0;
    int checks = 0, errors;
    if (c == NULL) return fail("fmi3Instantiate failed: %s", log.last), 1;

    /* Instantiated */
    ILLEGAL("fmi3ExitInitializationMode", "Instantiated", f->exit_init(c));
    ILLEGAL("fmi3DoStep", "Instantiated", do_step(f, c, 0.0, h));
    ILLEGAL("fmi3Terminate", "Instantiated", f->terminate(c));
    if (out >= 0) ILLEGAL("fmi3SetFloat64", "output", set_real(f, c, &vout, &x));
    errors = log.errors;
    if (f->free_state(c, &none) != fmi3OK || log.errors != errors)
        fail("fmi3FreeFMUState(c, &NULL) is not ignored");
    if (f->free_state(c, NULL) != fmi3OK || log.errors != errors)
        fail("fmi3FreeFMUState(c, NULL) is not ignored");
    checks += 2;

    /* InitializationMode */
    if (enter_init(f, c) > fmi3Warning) return fail("initialization failed: %s", log.last), 1;
    ILLEGAL("fmi3EnterInitializationMode", "InitializationMode", enter_init(f, c));
    ILLEGAL("fmi3DoStep", "InitializationMode", do_step(f, c, 0.0, h));
    ILLEGAL("fmi3Terminate", "InitializationMode", f->terminate(c));

    /* StepMode */
    if (f->exit_init(c) > fmi3Warning) return fail("exitInitializationMode failed: %s", log.last), 1;
    ILLEGAL("fmi3EnterStepMode", "StepMode", f->enter_step_mode(c));
    ILLEGAL("fmi3EnterInitializationMode", "StepMode", enter_init(f, c));
    ILLEGAL("fmi3ExitInitializationMode", "StepMode", f->exit_init(c));
    for (int k = 0; k < 3; k++)
        if (do_step(f, c, k * h, h) > fmi3Warning)
            return fail("fmi3DoStep failed: %s", log.last), 1;
    if (out >= 0) {
        get_real(f, c, &vout, &before);
        x = before + 1.0;
        ILLEGAL("fmi3SetFloat64", "output", set_real(f, c, &vout, &x));
        get_real(f, c, &vout, &after);
        if (memcmp(&before, &after, sizeof before) != 0) fail("a refused set changed the output");
    }
    if (fixed >= 0) {
        get_real(f, c, &vfix, &before);
        x = before + 1.0;
        ILLEGAL("fmi3SetFloat64", "fixed parameter", set_real(f, c, &vfix, &x));
        get_real(f, c, &vfix, &after);
        if (memcmp(&before, &after, sizeof before) != 0)
            fail("a refused set changed the fixed parameter");
    }
    if (in >= 0 && get_real(f, c, &vin, &x) == fmi3OK && set_real(f, c, &vin, &x) != fmi3OK)
        fail("setting an input after initialization was refused: %s", log.last);

    /* Terminated */
    if (f->terminate(c) > fmi3Warning) return fail("fmi3Terminate failed: %s", log.last), 1;
    ILLEGAL("fmi3Terminate", "Terminated", f->terminate(c));
    ILLEGAL("fmi3DoStep", "Terminated", do_step(f, c, 3 * h, h));
    ILLEGAL("fmi3EnterInitializationMode", "Terminated", enter_init(f, c));
    if (in >= 0) ILLEGAL("fmi3SetFloat64", "Terminated", set_real(f, c, &vin, &x));
    if (out >= 0 && get_real(f, c, &vout, &x) != fmi3OK)
        fail("fmi3GetFloat64 after terminate was refused: %s", log.last);

    /* Reset: Instantiated again, and a whole run works */
    if (f->reset(c) != fmi3OK) return fail("fmi3Reset failed: %s", log.last), 1;
    ILLEGAL("fmi3DoStep", "Instantiated", do_step(f, c, 0.0, h));
    if (start(f, c) || do_step(f, c, 0.0, h) > fmi3Warning)
        fail("a run after fmi3Reset failed: %s", log.last);
    f->free_instance(c);
    if (failures == 0) printf("ok %d checks\n", checks);
    return failures != 0;
}

/* Serialise a state into a new buffer (*n bytes); NULL on failure. */
static char *serialize(Fmu *f, fmi3Instance c, fmi3FMUState s, size_t *n) {
    char *bytes;
    if (f->state_size(c, s, n) != fmi3OK || (bytes = malloc(*n + 1)) == NULL) return NULL;
    if (f->serialize(c, s, (fmi3Byte *)bytes, *n) != fmi3OK) return free(bytes), NULL;
    return bytes;
}

static int run_states(Fmu *f, double h, int k_steps, long out) {
    Log log = {0, ""}, log2 = {0, ""};
    fmi3Instance a = instantiate(f, "a", &log), b = instantiate(f, "b", &log2);
    fmi3FMUState slot = NULL, copy = NULL;
    fmi3ValueReference vout = (fmi3ValueReference)out;
    int stale = 0;
    if (a == NULL || b == NULL || start(f, a) || start(f, b))
        return fail("set-up failed: %s%s", log.last, log2.last), 1;
    for (int k = 0; k < k_steps; k++) {
        size_t n = 0;
        double ya = 0.0, yb = 1.0;
        char *bytes;
        if (do_step(f, a, k * h, h) > fmi3Warning)
            return fail("fmi3DoStep failed: %s", log.last), 1;
        /* the same slot every time, twice a step (the old object freed, its address free for
         * the next); its bytes, restored in instance b, must be a's state now */
        if (f->get_state(a, &slot) != fmi3OK || f->get_state(a, &slot) != fmi3OK ||
            (bytes = serialize(f, a, slot, &n)) == NULL)
            return fail("fmi3GetFMUState / serialising failed: %s", log.last), 1;
        if (f->deserialize(b, (fmi3Byte *)bytes, n, &copy) != fmi3OK ||
            f->set_state(b, copy) != fmi3OK)
            return fail("deserialising into another instance failed: %s", log2.last), 1;
        free(bytes);
        if (out >= 0) {
            get_real(f, a, &vout, &ya);
            get_real(f, b, &vout, &yb);
            if (memcmp(&ya, &yb, sizeof ya) != 0) stale++;
        }
    }
    for (int j = 0; j < 3; j++) { /* both step on from the restored state to the same bits */
        double t = (k_steps + j) * h, ya = 0.0, yb = 1.0;
        if (do_step(f, a, t, h) > fmi3Warning || do_step(f, b, t, h) > fmi3Warning)
            return fail("a step after the restore failed: %s%s", log.last, log2.last), 1;
        if (out >= 0) {
            get_real(f, a, &vout, &ya);
            get_real(f, b, &vout, &yb);
            if (memcmp(&ya, &yb, sizeof ya) != 0)
                fail("restored in another instance: output %.17g, not %.17g", yb, ya);
        }
    }
    if (stale) fail("%d of %d snapshots into one slot serialised to another state", stale, k_steps);
    f->free_state(a, &slot);
    f->free_state(b, &copy);
    if (slot != NULL || copy != NULL) fail("fmi3FreeFMUState left the slot set");
    f->free_instance(a);
    f->free_instance(b);
    if (failures == 0) printf("ok %d snapshots\n", k_steps);
    return failures != 0;
}

/* -- two FMUs instantiated at the same moment from two threads --------------------------- */
typedef struct {
    Fmu *fmu;
    double h;
    pthread_barrier_t *barrier;
    int ok;
    char why[4096];
} Job;

static void *job_run(void *arg) {
    Job *j = (Job *)arg;
    Log log = {0, ""};
    fmi3Instance c;
    pthread_barrier_wait(j->barrier);
    c = instantiate(j->fmu, "thread", &log);
    j->ok = c != NULL && !start(j->fmu, c);
    for (int k = 0; j->ok && k < 3; k++)
        j->ok = do_step(j->fmu, c, k * j->h, j->h) <= fmi3Warning;
    if (c != NULL) j->ok = j->fmu->terminate(c) <= fmi3Warning && j->ok;
    if (c != NULL) j->fmu->free_instance(c);
    j->ok = j->ok && log.errors == 0;
    snprintf(j->why, sizeof j->why, "%s", log.last);
    return NULL;
}

static int run_threads(Fmu *f1, Fmu *f2, int rounds) {
    for (int r = 0; r < rounds; r++) {
        pthread_barrier_t barrier;
        pthread_t t1, t2;
        Job j1 = {f1, f1->h, &barrier, 0, ""}, j2 = {f2, f2->h, &barrier, 0, ""};
        pthread_barrier_init(&barrier, NULL, 2);
        pthread_create(&t1, NULL, job_run, &j1);
        pthread_create(&t2, NULL, job_run, &j2);
        pthread_join(t1, NULL);
        pthread_join(t2, NULL);
        pthread_barrier_destroy(&barrier);
        if (!j1.ok || !j2.ok)
            fail("round %d: %s%s%s", r + 1, j1.ok ? "" : j1.why, j1.ok || j2.ok ? "" : " / ",
                 j2.ok ? "" : j2.why);
    }
    if (failures == 0) printf("ok %d rounds\n", rounds);
    return failures != 0;
}

/* "DIR,ID,TOKEN,STEP,IN,OUT,FIXED" */
static int parse(Fmu *f, char *spec, long refs[3]) {
    char *part[7];
    int n = 0;
    for (char *p = strtok(spec, ","); p && n < 7; p = strtok(NULL, ",")) part[n++] = p;
    if (n != 7) return fprintf(stdout, "bad FMU spec\n"), -1;
    for (int i = 0; i < 3; i++) refs[i] = atol(part[4 + i]);
    f->h = atof(part[3]);
    return load(f, part[0], part[1], part[2]);
}

int main(int argc, char **argv) {
    Fmu f, f2;
    long refs[3], refs2[3];
    if (argc >= 4 && !strcmp(argv[1], "check")) {
        int k = atoi(argv[2]), bad = 0;
        for (int i = 3; i < argc; i++) {
            printf("== %s\n", argv[i]);
            failures = 0;
            if (parse(&f, argv[i], refs)) return 1;
            bad |= run_illegal(&f, f.h, refs[0], refs[1], refs[2]);
            failures = 0;
            bad |= run_states(&f, f.h, k, refs[1]);
        }
        return bad;
    }
    if (argc >= 5 && !strcmp(argv[1], "threads")) {
        if (parse(&f, argv[3], refs) || parse(&f2, argv[4], refs2)) return 1;
        return run_threads(&f, &f2, atoi(argv[2]));
    }
    fprintf(stderr, "usage: see the comment at the top of this file\n");
    return 2;
}
