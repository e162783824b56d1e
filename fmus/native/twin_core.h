/*
 * twin_core: what the FMI 2.0 and FMI 3.0 entry points of the native twins share.
 *
 * A twin's C source (fmus/native/<block>_c.c) includes its generated "<block>_c_vars.h" (value
 * references, types, start values, causalities of the Python adapter's Var declarations, written
 * by kneecosim.fmus.native_twins at build time), defines its internal state as `Internal`, then
 * includes twin_fmi.h (which picks twin_fmi2.h, or twin_fmi3.h when compiled with -DTWIN_FMI3)
 * and defines the three hooks of kneecosim.fmus.base.BlockAdapter:
 *
 *   static void block_setup(Instance *c);            exitInitializationMode: check parameters,
 *                                                    build the model (BlockAdapter.setup)
 *   static void block_initial_outputs(Instance *c);  outputs before the first step
 *   static void block_advance(Instance *c, double t, double h);  one step (BlockAdapter.advance)
 *
 * Each hook may twin_raise() (twin_pymath.h): the entry point then behaves as BlockAdapter does
 * when a Python hook raises: it logs "<instance>: <call> failed: <Type>: <message>" with status
 * Error, returns an error status, and every later doStep refuses with the first cause.
 * FMU state: one flat copy of State (variables, time, Internal); serialised as its bytes. The
 * FMI state (Instance.fsm) is not part of it: restoring a state never changes the mode.
 *
 * The version header defines TWIN_CALLBACKS (the host's logger fields of Instance) before
 * including this file, and twin_emit() (one message to the host's logger) after it. Statuses
 * are the values FMI 2.0 and FMI 3.0 share (OK 0, Warning 1, Discard 2, Error 3).
 */
#ifndef TWIN_CORE_H
#define TWIN_CORE_H

#include "twin_pymath.h"

#define STATE_MAGIC 0x4b435457u /* "KCTW" */

enum twin_status { TWIN_OK = 0, TWIN_WARNING = 1, TWIN_DISCARD = 2, TWIN_ERROR = 3 };

/* The FMI state machine, one bit per state (FMI 3.0's Step Mode is FMI 2.0's stepComplete).
 * Every entry point names the states it is allowed in (a mask, as the Modelica Reference FMUs
 * do); twin_allowed refuses a call in another state with Error and one logged line naming the
 * call and the state. The version header names the states (TWIN_STATE_NAMES). */
enum twin_state {
    INSTANTIATED = 1 << 0,
    INITIALIZATION = 1 << 1,
    STEPPING = 1 << 2,
    TERMINATED = 1 << 3,
    N_TWIN_STATES = 4
};
#define MASK_ANY (INSTANTIATED | INITIALIZATION | STEPPING | TERMINATED)

/* Everything a rollback restores. */
typedef struct {
    unsigned magic;
    int initialized; /* block_setup has run (BlockAdapter._initialized) */
    double time;     /* last successful communication point */
    double start_time;
    double r[N_VARS];  /* Real values by value reference */
    int iv[N_VARS];    /* Integer and Boolean values by value reference */
    char str[N_STRINGS > 0 ? N_STRINGS : 1][STRING_CAP];
    Internal x; /* the block's model state and derived parameters */
} State;

typedef struct {
    State s;
    char *name;
    TWIN_CALLBACKS
    int logging;
    int fsm; /* INSTANTIATED ... (one bit); not part of the FMU state */
    char fault[1280]; /* the first failure (BlockAdapter._fault); "" if none */
    void *resources;  /* BLOCK_RESOURCES: the block's own memory, not part of the FMU state */
} Instance;

/* The block's variables by name: R(phi), IV(seed), SV(kind). */
#define R(name) (c->s.r[VR_##name])
#define IV(name) (c->s.iv[VR_##name])
#define SV(name) (c->s.str[SLOT_##name])

static void block_setup(Instance *c);
static void block_initial_outputs(Instance *c);
static void block_advance(Instance *c, double t, double h);
#ifdef BLOCK_RESOURCES
static void block_free_resources(void *resources);
#endif
static void twin_emit(Instance *c, int status, const char *category, const char *message);

static void free_resources(Instance *c) {
#ifdef BLOCK_RESOURCES
    if (c->resources != NULL) block_free_resources(c->resources);
#endif
    c->resources = NULL;
}

static const double START_R[N_VARS] = START_REALS;
static const int START_I[N_VARS] = START_INTS;
#if N_STRINGS > 0
static const char *const START_S[N_STRINGS] = START_STRINGS;
static const unsigned STRING_VR[N_STRINGS] = STRING_VRS;
#endif

static void log_msg(Instance *c, int status, const char *category, const char *fmt, ...) {
    char buf[2048];
    va_list ap;
    if (c == NULL) return;
    if (status == TWIN_OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    twin_emit(c, status, category, buf);
}

/* Run a hook; on twin_raise log "<name>: <where> failed: <why>", keep the first cause. */
#define TWIN_TRY(c, where, call)                                                                \
    do {                                                                                        \
        jmp_buf jb_;                                                                            \
        jmp_buf *prev_ = twin_catch;                                                            \
        twin_catch = &jb_;                                                                      \
        if (setjmp(jb_)) {                                                                      \
            char cause_[1280];                                                                  \
            twin_catch = prev_;                                                                 \
            snprintf(cause_, sizeof cause_, "%s: %s failed: %s", (c)->name, where, twin_why);    \
            log_msg(c, TWIN_ERROR, "logStatusError", "%s", cause_);                             \
            if ((c)->fault[0] == '\0') snprintf((c)->fault, sizeof (c)->fault, "%s", cause_);    \
            return TWIN_ERROR;                                                                  \
        }                                                                                       \
        call;                                                                                   \
        twin_catch = prev_;                                                                     \
    } while (0)

static void reset_state(State *s) {
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    memcpy(s->r, START_R, sizeof START_R);
    memcpy(s->iv, START_I, sizeof START_I);
#if N_STRINGS > 0
    for (int k = 0; k < N_STRINGS; k++) snprintf(s->str[k], STRING_CAP, "%s", START_S[k]);
#endif
}

/* A new instance named `name` (the callbacks are the caller's to set), or NULL. */
static Instance *twin_new(const char *name) {
    Instance *c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->name = (char *)malloc(strlen(name) + 1);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    strcpy(c->name, name);
    reset_state(&c->s);
    c->fsm = INSTANTIATED;
    return c;
}

static const char *const STATE_NAMES[N_TWIN_STATES] = TWIN_STATE_NAMES;

/* 1 if `call` is allowed in the instance's state (mask of states); else 0, logged. */
static int twin_allowed(Instance *c, int mask, const char *call) {
    char allowed[256] = "";
    const char *now = "?";
    size_t k = 0;
    if (c->fsm & mask) return 1;
    for (int i = 0; i < N_TWIN_STATES; i++) {
        if (c->fsm == 1 << i) now = STATE_NAMES[i];
        if (mask & (1 << i))
            k += snprintf(allowed + k, k < sizeof allowed ? sizeof allowed - k : 0, "%s%s",
                          k ? ", " : "", STATE_NAMES[i]);
    }
    log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s is not allowed in state %s (only in %s)",
            c->name, call, now, mask ? allowed : "no state of this FMU");
    return 0;
}

static void twin_free(Instance *c) {
    if (c == NULL) return;
    free_resources(c);
    free(c->name);
    free(c);
}

/* The host's GUID / instantiation token must be this build's; 0 (logged) if not. */
static int twin_check_token(Instance *c, const char *what, const char *token) {
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s mismatch: expected %s, got %s", what,
                MODEL_GUID, token ? token : "(null)");
        return 0;
    }
    return 1;
}

static int twin_exit_initialization(Instance *c) {
    c->fsm = STEPPING;
    TWIN_TRY(c, "exitInitializationMode", block_setup(c));
    c->s.initialized = 1;
    TWIN_TRY(c, "exitInitializationMode", block_initial_outputs(c));
    return TWIN_OK;
}

static void twin_reset(Instance *c) {
    reset_state(&c->s);
    c->fsm = INSTANTIATED;
    c->fault[0] = '\0';
    free_resources(c);
}

/* want: the type letters the call accepts ("R", "IB", "S") */
static int check_vr(Instance *c, const char *call, unsigned vr, const char *want) {
    if (vr >= N_VARS || strchr(want, TYPES[vr]) == NULL) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s: no variable of this type has value "
                "reference %u", c->name, call, vr);
        return 0;
    }
    return 1;
}

static int check_settable(Instance *c, const char *call, unsigned vr) {
    if (CAUSALITY[vr] == 'o') {
        log_msg(c, TWIN_ERROR, "logStatusError",
                "%s: %s: value reference %u is an output; not set", c->name, call, vr);
        return 0;
    }
    if (VARIABILITY[vr] == 'f' && (c->fsm & (STEPPING | TERMINATED))) {
        log_msg(c, TWIN_ERROR, "logStatusError",
                "%s: %s: value reference %u is a fixed parameter: it cannot change after "
                "initialization; not set", c->name, call, vr);
        return 0;
    }
    return 1;
}

#if N_STRINGS > 0
static int string_slot(unsigned vr) {
    for (int k = 0; k < N_STRINGS; k++)
        if (STRING_VR[k] == vr) return k;
    return -1;
}
#endif

/* Set one String variable (vr checked by the caller): TWIN_OK or TWIN_ERROR (logged). */
static int twin_set_string(Instance *c, const char *call, unsigned vr, const char *value) {
#if N_STRINGS > 0
    if (value == NULL || strlen(value) >= STRING_CAP) {
        log_msg(c, TWIN_ERROR, "logStatusError",
                "%s: %s: value of %u is NULL or longer than %d bytes", c->name, call, vr,
                STRING_CAP - 1);
        return TWIN_ERROR;
    }
    snprintf(c->s.str[string_slot(vr)], STRING_CAP, "%s", value);
#else
    (void)c, (void)call, (void)vr, (void)value;
#endif
    return TWIN_OK;
}

static const char *twin_get_string(Instance *c, unsigned vr) {
#if N_STRINGS > 0
    return c->s.str[string_slot(vr)];
#else
    (void)c, (void)vr;
    return "";
#endif
}

/* ---- FMU state: a copy of State; serialised as its raw bytes (same binary only) ----------- */
/* A state given by the host, or NULL (logged) when it is NULL or not one of this twin's. */
static const State *twin_state_of(Instance *c, const char *call, const void *state) {
    const State *s = (const State *)state;
    if (s == NULL || s->magic != STATE_MAGIC) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s: %s", c->name, call,
                s == NULL ? "the state is NULL" : "not a state of this FMU (freed already?)");
        return NULL;
    }
    return s;
}

/* Into the host's slot: a new copy, or the slot's own state overwritten (FMI allows both). */
static int twin_get_state(Instance *c, const char *call, void **slot) {
    State *s;
    if (slot == NULL) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s: no slot given", c->name, call);
        return TWIN_ERROR;
    }
    if (*slot != NULL && twin_state_of(c, call, *slot) == NULL) return TWIN_ERROR;
    s = (State *)(*slot ? *slot : malloc(sizeof(State)));
    if (s == NULL) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s: out of memory", c->name, call);
        return TWIN_ERROR;
    }
    *s = c->s;
    *slot = s;
    return TWIN_OK;
}

static int twin_set_state(Instance *c, const char *call, const void *state) {
    const State *s = twin_state_of(c, call, state);
    if (s == NULL) return TWIN_ERROR;
    c->s = *s;
    return TWIN_OK;
}

/* FMI 2.0 section 2.1.8 / FMI 3.0: freeing a NULL state (or a NULL slot) is ignored. */
static int twin_free_state(Instance *c, const char *call, void **slot) {
    State *s;
    if (slot == NULL || *slot == NULL) return TWIN_OK;
    if (twin_state_of(c, call, *slot) == NULL) return TWIN_ERROR;
    s = (State *)*slot;
    s->magic = 0;
    free(s);
    *slot = NULL;
    return TWIN_OK;
}

static int twin_serialize(Instance *c, const char *call, const void *state, void *bytes,
                          size_t size) {
    if (twin_state_of(c, call, state) == NULL) return TWIN_ERROR;
    if (bytes == NULL || size < sizeof(State)) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s: buffer of %zu bytes, the state needs "
                "%zu", c->name, call, size, sizeof(State));
        return TWIN_ERROR;
    }
    memcpy(bytes, state, sizeof(State));
    return TWIN_OK;
}

static int twin_deserialize(Instance *c, const void *bytes, size_t size, void **slot) {
    State *s;
    unsigned magic;
    if (slot == NULL || bytes == NULL || size != sizeof(State)) {
        log_msg(c, TWIN_ERROR, "logStatusError", "serialized state has %zu bytes, expected %zu",
                size, sizeof(State));
        return TWIN_ERROR;
    }
    memcpy(&magic, bytes, sizeof magic); /* the host's buffer may be unaligned */
    if (magic != STATE_MAGIC) {
        log_msg(c, TWIN_ERROR, "logStatusError", "not a %s state", MODEL_IDENTIFIER_STRING);
        return TWIN_ERROR;
    }
    if (*slot != NULL && twin_state_of(c, "deserialize", *slot) == NULL) return TWIN_ERROR;
    s = (State *)(*slot ? *slot : malloc(sizeof(State)));
    if (s == NULL) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s: out of memory", c->name);
        return TWIN_ERROR;
    }
    memcpy(s, bytes, sizeof(State));
    *slot = s;
    return TWIN_OK;
}

/* One communication step (`call`: the FMI function's name, for the messages). */
static int twin_do_step(Instance *c, const char *call, double t, double h) {
    char where[64], t_text[32];
    if (!twin_allowed(c, STEPPING, call)) return TWIN_ERROR;
    if (c->fault[0] != '\0') {
        snprintf(t_text, sizeof t_text, "%.6g", t);
        log_msg(c, TWIN_ERROR, "logStatusError",
                "%s: doStep at t=%s s refused after an earlier failure: %s", c->name, t_text,
                c->fault);
        return TWIN_ERROR;
    }
    {
        jmp_buf jb;
        jmp_buf *prev = twin_catch;
        twin_catch = &jb;
        if (setjmp(jb)) {
            twin_catch = prev;
            /* a failed step is not a fault: BlockAdapter.do_step does not keep it */
            snprintf(t_text, sizeof t_text, "%.6g", t); /* only now: ~0.3 us a step otherwise */
            snprintf(where, sizeof where, "doStep at t=%s s", t_text);
            log_msg(c, TWIN_ERROR, "logStatusError", "%s: %s failed: %s", c->name, where,
                    twin_why);
            return TWIN_ERROR;
        }
        block_advance(c, t, h);
        twin_catch = prev;
    }
    c->s.time = t + h;
    return TWIN_OK;
}

#endif
