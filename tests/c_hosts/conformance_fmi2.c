/*
 * conformance_fmi2: an FMI 2.0 co-simulation host in C that calls what the standard forbids.
 *
 *   conformance_fmi2 check K FMU...
 *   conformance_fmi2 threads ROUNDS FMU1 FMU2
 *
 * FMU: "DIR,ID,TOKEN,STEP,IN,OUT,FIXED": an extracted FMU, its modelIdentifier, its
 * guid, and the value references of a Real input, a Real output and a Real fixed
 * parameter (-1: the FMU has none); STEP: its communication step. "check" runs "illegal" and
 * "states" below on each FMU in turn, in this one process.
 *
 * illegal: every call of the state machine that is illegal in the state reached (and setting an
 *   output, or a fixed parameter after initialisation) must return fmi2Error and log one line
 *   naming the call and the state; a refused set must leave the value as it was;
 *   fmi2FreeFMUstate with a NULL state is ignored (fmi2OK, nothing logged).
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

#include "fmi2Functions.h"

typedef struct {
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *state_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    char uri[8192], guid[256];
    double h; /* the communication step */
} Fmu;

/* The last message logged at Error by each instance's logger, and how many there were. */
typedef struct {
    int errors;
    char last[4096];
} Log;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    Log *log = (Log *)env;
    va_list ap;
    (void)instance, (void)category;
    if (log == NULL || status < fmi2Error) return;
    log->errors++;
    va_start(ap, message);
    vsnprintf(log->last, sizeof log->last, message, ap);
    va_end(ap);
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
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL); /* as hosts do: each FMU's symbols its own */
    if (f->lib == NULL) return fprintf(stdout, "cannot load %s: %s\n", path, dlerror()), -1;
#define SYM(field, name)                                                                       \
    if ((*(void **)&f->field = dlsym(f->lib, name)) == NULL)                                   \
        return fprintf(stdout, "%s is missing\n", name), -1;
    SYM(instantiate, "fmi2Instantiate")
    SYM(free_instance, "fmi2FreeInstance")
    SYM(setup, "fmi2SetupExperiment")
    SYM(enter_init, "fmi2EnterInitializationMode")
    SYM(exit_init, "fmi2ExitInitializationMode")
    SYM(terminate, "fmi2Terminate")
    SYM(reset, "fmi2Reset")
    SYM(get_real, "fmi2GetReal")
    SYM(set_real, "fmi2SetReal")
    SYM(do_step, "fmi2DoStep")
    SYM(get_state, "fmi2GetFMUstate")
    SYM(set_state, "fmi2SetFMUstate")
    SYM(free_state, "fmi2FreeFMUstate")
    SYM(state_size, "fmi2SerializedFMUstateSize")
    SYM(serialize, "fmi2SerializeFMUstate")
    SYM(deserialize, "fmi2DeSerializeFMUstate")
    snprintf(f->uri, sizeof f->uri, "file://%s/resources", dir);
    snprintf(f->guid, sizeof f->guid, "%s", guid);
    return 0;
}

static fmi2Component instantiate(Fmu *f, const char *name, Log *log) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, log};
    return f->instantiate(name, fmi2CoSimulation, f->guid, f->uri, &cb, fmi2False, fmi2False);
}

static int start(Fmu *f, fmi2Component c) {
    return f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
           f->enter_init(c) > fmi2Warning || f->exit_init(c) > fmi2Warning;
}

/* The call returned Error and logged one more line that names `call` and `state`. */
static void expect_refused(Log *log, int errors_before, fmi2Status status, const char *what,
                           const char *call, const char *state) {
    if (status != fmi2Error) {
        fail("%s: returned %d, not fmi2Error", what, (int)status);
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
        fmi2Status st_ = (expr);                                                               \
        expect_refused(&log, before_, st_, call_text " in " state, call_text, state);          \
        checks++;                                                                              \
    } while (0)

static int run_illegal(Fmu *f, double h, long in, long out, long fixed) {
    Log log = {0, ""};
    fmi2Component c = instantiate(f, "conformance", &log);
    fmi2FMUstate none = NULL;
    fmi2ValueReference vin = (fmi2ValueReference)in, vout = (fmi2ValueReference)out;
    fmi2ValueReference vfix = (fmi2ValueReference)fixed;
    double x = 0.25, before = 0.0, after = 0.0;
    int checks = 0, errors;
    if (c == NULL) return fail("fmi2Instantiate failed: %s", log.last), 1;

    /* Instantiated */
    ILLEGAL("fmi2ExitInitializationMode", "Instantiated", f->exit_init(c));
    ILLEGAL("fmi2DoStep", "Instantiated", f->do_step(c, 0.0, h, fmi2True));
    ILLEGAL("fmi2Terminate", "Instantiated", f->terminate(c));
    if (out >= 0) ILLEGAL("fmi2GetReal", "Instantiated", f->get_real(c, &vout, 1, &x));
    if (out >= 0) ILLEGAL("fmi2SetReal", "output", f->set_real(c, &vout, 1, &x));
    errors = log.errors;
    if (f->free_state(c, &none) != fmi2OK || log.errors != errors)
        fail("fmi2FreeFMUstate(c, &NULL) is not ignored");
    if (f->free_state(c, NULL) != fmi2OK || log.errors != errors)
        fail("fmi2FreeFMUstate(c, NULL) is not ignored");
    checks += 2;

    /* InitializationMode */
    if (f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
        f->enter_init(c) > fmi2Warning)
        return fail("initialization failed: %s", log.last), 1;
    ILLEGAL("fmi2SetupExperiment", "InitializationMode",
            f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    ILLEGAL("fmi2EnterInitializationMode", "InitializationMode", f->enter_init(c));
    ILLEGAL("fmi2DoStep", "InitializationMode", f->do_step(c, 0.0, h, fmi2True));
    ILLEGAL("fmi2Terminate", "InitializationMode", f->terminate(c));

    /* StepComplete */
    if (f->exit_init(c) > fmi2Warning) return fail("exitInitializationMode failed: %s", log.last), 1;
    ILLEGAL("fmi2SetupExperiment", "StepComplete",
            f->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    ILLEGAL("fmi2EnterInitializationMode", "StepComplete", f->enter_init(c));
    ILLEGAL("fmi2ExitInitializationMode", "StepComplete", f->exit_init(c));
    for (int k = 0; k < 3; k++)
        if (f->do_step(c, k * h, h, fmi2True) > fmi2Warning)
            return fail("fmi2DoStep failed: %s", log.last), 1;
    if (out >= 0) {
        f->get_real(c, &vout, 1, &before);
        x = before + 1.0;
        ILLEGAL("fmi2SetReal", "output", f->set_real(c, &vout, 1, &x));
        f->get_real(c, &vout, 1, &after);
        if (memcmp(&before, &after, sizeof before) != 0) fail("a refused set changed the output");
    }
    if (fixed >= 0) {
        f->get_real(c, &vfix, 1, &before);
        x = before + 1.0;
        ILLEGAL("fmi2SetReal", "fixed parameter", f->set_real(c, &vfix, 1, &x));
        f->get_real(c, &vfix, 1, &after);
        if (memcmp(&before, &after, sizeof before) != 0)
            fail("a refused set changed the fixed parameter");
    }
    if (in >= 0 && f->get_real(c, &vin, 1, &x) == fmi2OK && f->set_real(c, &vin, 1, &x) != fmi2OK)
        fail("setting an input after initialization was refused: %s", log.last);

    /* Terminated */
    if (f->terminate(c) > fmi2Warning) return fail("fmi2Terminate failed: %s", log.last), 1;
    ILLEGAL("fmi2Terminate", "Terminated", f->terminate(c));
    ILLEGAL("fmi2DoStep", "Terminated", f->do_step(c, 3 * h, h, fmi2True));
    ILLEGAL("fmi2EnterInitializationMode", "Terminated", f->enter_init(c));
    if (in >= 0) ILLEGAL("fmi2SetReal", "Terminated", f->set_real(c, &vin, 1, &x));
    if (out >= 0 && f->get_real(c, &vout, 1, &x) != fmi2OK)
        fail("fmi2GetReal after terminate was refused: %s", log.last);

    /* Reset: Instantiated again, and a whole run works */
    if (f->reset(c) != fmi2OK) return fail("fmi2Reset failed: %s", log.last), 1;
    ILLEGAL("fmi2DoStep", "Instantiated", f->do_step(c, 0.0, h, fmi2True));
    if (start(f, c) || f->do_step(c, 0.0, h, fmi2True) > fmi2Warning)
        fail("a run after fmi2Reset failed: %s", log.last);
    f->free_instance(c);
    if (failures == 0) printf("ok %d checks\n", checks);
    return failures != 0;
}

/* Serialise a state into a new buffer (*n bytes); NULL on failure. */
static char *serialize(Fmu *f, fmi2Component c, fmi2FMUstate s, size_t *n) {
    char *bytes;
    if (f->state_size(c, s, n) != fmi2OK || (bytes = malloc(*n + 1)) == NULL) return NULL;
    if (f->serialize(c, s, (fmi2Byte *)bytes, *n) != fmi2OK) return free(bytes), NULL;
    return bytes;
}

static int run_states(Fmu *f, double h, int k_steps, long out) {
    Log log = {0, ""}, log2 = {0, ""};
    fmi2Component a = instantiate(f, "a", &log), b = instantiate(f, "b", &log2);
    fmi2FMUstate slot = NULL, copy = NULL;
    fmi2ValueReference vout = (fmi2ValueReference)out;
    int stale = 0;
    if (a == NULL || b == NULL || start(f, a) || start(f, b))
        return fail("set-up failed: %s%s", log.last, log2.last), 1;
    for (int k = 0; k < k_steps; k++) {
        size_t n = 0;
        double ya = 0.0, yb = 1.0;
        char *bytes;
        if (f->do_step(a, k * h, h, fmi2True) > fmi2Warning)
            return fail("fmi2DoStep failed: %s", log.last), 1;
        /* the same slot every time, twice a step (the old object freed, its address free for
         * the next); its bytes, restored in instance b, must be a's state now */
        if (f->get_state(a, &slot) != fmi2OK || f->get_state(a, &slot) != fmi2OK ||
            (bytes = serialize(f, a, slot, &n)) == NULL)
            return fail("fmi2GetFMUstate / serialising failed: %s", log.last), 1;
        if (f->deserialize(b, (fmi2Byte *)bytes, n, &copy) != fmi2OK ||
            f->set_state(b, copy) != fmi2OK)
            return fail("deserialising into another instance failed: %s", log2.last), 1;
        free(bytes);
        if (out >= 0) {
            f->get_real(a, &vout, 1, &ya);
            f->get_real(b, &vout, 1, &yb);
            if (memcmp(&ya, &yb, sizeof ya) != 0) stale++;
        }
    }
    for (int j = 0; j < 3; j++) { /* both step on from the restored state to the same bits */
        double t = (k_steps + j) * h, ya = 0.0, yb = 1.0;
        if (f->do_step(a, t, h, fmi2True) > fmi2Warning || f->do_step(b, t, h, fmi2True) > fmi2Warning)
            return fail("a step after the restore failed: %s%s", log.last, log2.last), 1;
        if (out >= 0) {
            f->get_real(a, &vout, 1, &ya);
            f->get_real(b, &vout, 1, &yb);
            if (memcmp(&ya, &yb, sizeof ya) != 0)
                fail("restored in another instance: output %.17g, not %.17g", yb, ya);
        }
    }
    if (stale) fail("%d of %d snapshots into one slot serialised to another state", stale, k_steps);
    f->free_state(a, &slot);
    f->free_state(b, &copy);
    if (slot != NULL || copy != NULL) fail("fmi2FreeFMUstate left the slot set");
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
    fmi2Component c;
    pthread_barrier_wait(j->barrier);
    c = instantiate(j->fmu, "thread", &log);
    j->ok = c != NULL && !start(j->fmu, c);
    for (int k = 0; j->ok && k < 3; k++)
        j->ok = j->fmu->do_step(c, k * j->h, j->h, fmi2True) <= fmi2Warning;
    if (c != NULL) j->ok = j->fmu->terminate(c) <= fmi2Warning && j->ok;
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
