/*
 * pyfmu_core: the part of the kneecosim Python-FMU loader that knows Python, not FMI versions.
 *
 * The FMI 2.0 (pyfmu_fmi2.c) and FMI 3.0 (pyfmu_fmi3.c) entry points are thin wrappers around
 * these functions. Statuses use the numbering both standards share: 0 OK, 1 Warning, 2 Discard,
 * 3 Error, 4 Fatal. See pyfmu_core.c for how Python is found, started and called.
 */
#ifndef PYFMU_CORE_H
#define PYFMU_CORE_H

#include <stddef.h>
#include <stdint.h>

enum { PF_OK = 0, PF_WARNING = 1, PF_DISCARD = 2, PF_ERROR = 3, PF_FATAL = 4 };

/* Variable types of the value-reference table (pythonfmu Real / Integer / Boolean / String). */
enum { PF_REAL = 'R', PF_INTEGER = 'I', PF_BOOLEAN = 'B', PF_STRING = 'S' };

/* The FMI state machine, one bit per state (FMI 3.0's Step Mode is FMI 2.0's stepComplete).
 * Every entry point names the states it is allowed in (a mask, as the Modelica Reference FMUs
 * do); a call in another state returns Error and logs one line naming the call and the state.
 * PF_FAILED: a reset failed (no slave object): only reset and free are allowed. */
enum {
    PF_INSTANTIATED = 1 << 0,
    PF_INITIALIZATION = 1 << 1,
    PF_STEPPING = 1 << 2,
    PF_TERMINATED = 1 << 3,
    PF_FAILED = 1 << 4,
    PF_N_STATES = 5
};
#define PF_ANY_STATE (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING | PF_TERMINATED | PF_FAILED)

typedef struct pf_instance pf_instance;
typedef struct pf_message pf_message;

/* Forwards one message to the host's logger of this instance (FMI 2 or FMI 3 signature). */
typedef void (*pf_log_fn)(pf_instance *inst, int status, const char *category, const char *msg);

struct pf_instance {
    char *name;          /* instance name (UTF-8) */
    void *host_env;      /* the host's componentEnvironment / instanceEnvironment */
    void *host_logger;   /* the host's logger callback (type known to the entry points) */
    pf_log_fn log;       /* calls host_logger with the FMI version's signature */
    int logging_on;      /* forward OK-level messages too */
    char **categories;   /* enabled categories for OK-level messages; NULL: all */
    size_t n_categories;
    double time;         /* last successful communication point */
    int state;           /* PF_INSTANTIATED ... (one bit) */
    const char *call;    /* the FMI function being called (for messages), set by GUARD */
    const char *const *state_names; /* the FMI version's names of the states, by bit index */
    /* Messages logged while the GIL is held wait here; they reach the host's logger once the
     * GIL is released (a host that logs under its own lock cannot deadlock against Python). */
    int gil_depth;
    pf_message *pending;
    size_t n_pending, cap_pending;
    /* Python side (opaque here): the slave object and the value-reference tables. */
    void *cls, *kwargs, *slave, *log_queue, *do_step;
    size_t n_vars;
    char *settable;      /* 1 where the variable has a setter */
    char *types;         /* PF_REAL ... per value reference */
    char *causality;     /* p parameter, c calculatedParameter, i input, o output, l local,
                          * x independent: per value reference */
    char *variability;   /* k constant, f fixed, t tunable, d discrete, c continuous */
    char **var_names;    /* the variables' names (for messages) */
    void **names;        /* interned attribute name per value reference (direct access) */
    void **getters, **setters; /* var.getter / var.setter where direct access does not apply */
    void **held;         /* strings returned by the last get_string, kept alive until the next */
    size_t n_held;
};

/* Log through the instance's own logger (printf-style; the result is passed on verbatim).
 * While this thread holds the GIL for the instance, the message waits until pf_leave. */
void pf_log(pf_instance *inst, int status, const char *category, const char *fmt, ...);
/* Take / release the GIL for a call into the instance (pf_leave passes on waiting messages). */
int pf_enter(pf_instance *inst);
void pf_leave(pf_instance *inst, int gil);

/* 1 if the call is allowed in the instance's state (mask of PF_* states); else 0, logged. */
int pf_allowed(pf_instance *inst, int mask, const char *call);
/* 1 if value reference vr may be set now (causality, variability, state); else 0, logged. */
int pf_may_set(pf_instance *inst, const char *call, uint32_t vr);

/* Check the token, load (or reuse) Python, import the entry module and create the slave.
 * resources: the unpacked FMU's resources folder as a native path (UTF-8 bytes, no URI).
 * Returns 0, or -1 after logging one line that says what is missing. */
int pf_instantiate(pf_instance *inst, const char *token, const char *resources, int visible);
void pf_free(pf_instance *inst);
int pf_reset(pf_instance *inst);

/* Life cycle; stop_time < 0 and tolerance < 0 mean "not defined". */
int pf_setup(pf_instance *inst, double start, double stop, double tolerance);
int pf_enter_init(pf_instance *inst);
int pf_exit_init(pf_instance *inst);
int pf_do_step(pf_instance *inst, double t, double h);
int pf_terminate(pf_instance *inst);

/* Values through the precomputed value-reference tables. */
int pf_get_real(pf_instance *inst, const uint32_t *vr, size_t n, double *out);
int pf_set_real(pf_instance *inst, const uint32_t *vr, size_t n, const double *in);
int pf_get_int(pf_instance *inst, const uint32_t *vr, size_t n, int32_t *out);
int pf_set_int(pf_instance *inst, const uint32_t *vr, size_t n, const int32_t *in);
int pf_get_bool(pf_instance *inst, const uint32_t *vr, size_t n, int *out);
int pf_set_bool(pf_instance *inst, const uint32_t *vr, size_t n, const int *in);
int pf_get_string(pf_instance *inst, const uint32_t *vr, size_t n, const char **out);
int pf_set_string(pf_instance *inst, const uint32_t *vr, size_t n, const char *const *in);

/* FMU state: an opaque Python object reference. */
int pf_get_state(pf_instance *inst, void **state);
int pf_set_state(pf_instance *inst, void *state);
int pf_free_state(pf_instance *inst, void **state);
int pf_serialized_size(pf_instance *inst, void *state, size_t *size);
int pf_serialize(pf_instance *inst, void *state, char *bytes, size_t size);
int pf_deserialize(pf_instance *inst, const char *bytes, size_t size, void **state);

/* Whether a category's OK-level messages are forwarded. */
void pf_set_debug_logging(pf_instance *inst, int on, size_t n, const char *const *categories);

#endif
