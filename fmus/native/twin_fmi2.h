/*
 * twin_fmi2: the FMI 2.0 co-simulation entry points every native twin shares.
 *
 * A twin's C source (fmus/native/<block>_c.c) includes its generated "<block>_c_vars.h" (value
 * references, types, start values, causalities of the Python adapter's Var declarations, written
 * by kneecosim.fmus.native_twins at build time), defines its internal state as `Internal`, then
 * includes this file and defines the three hooks of kneecosim.fmus.base.BlockAdapter:
 *
 *   static void block_setup(Instance *c);            exitInitializationMode: check parameters,
 *                                                    build the model (BlockAdapter.setup)
 *   static void block_initial_outputs(Instance *c);  outputs before the first step
 *   static void block_advance(Instance *c, double t, double h);  one step (BlockAdapter.advance)
 *
 * Each hook may twin_raise() (twin_pymath.h): the entry point then behaves as BlockAdapter does
 * when a Python hook raises: it logs "<instance>: <call> failed: <Type>: <message>" with status
 * Error, returns fmi2Error, and every later doStep refuses with the first cause.
 * FMU state: one flat copy of State (variables, time, mode, Internal); serialised as its bytes.
 */
#ifndef TWIN_FMI2_H
#define TWIN_FMI2_H

#include "fmi2Functions.h"
#include "twin_pymath.h"

#define STATE_MAGIC 0x4b435457u /* "KCTW" */

enum twin_mode { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED };

/* Everything a rollback restores. */
typedef struct {
    unsigned magic;
    int mode;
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
    fmi2CallbackFunctions cb;
    fmi2Boolean logging;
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
static const fmi2ValueReference STRING_VR[N_STRINGS] = STRING_VRS;
#endif

static void log_msg(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[2048];
    va_list ap;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", buf);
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
            log_msg(c, fmi2Error, "logStatusError", "%s", cause_);                              \
            if ((c)->fault[0] == '\0') snprintf((c)->fault, sizeof (c)->fault, "%s", cause_);    \
            return fmi2Error;                                                                   \
        }                                                                                       \
        call;                                                                                   \
        twin_catch = prev_;                                                                     \
    } while (0)

/* ---- FMI 2.0 common functions ------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    (void)n;
    (void)categories;
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

static void reset_state(State *s) {
    memset(s, 0, sizeof *s);
    s->magic = STATE_MAGIC;
    s->mode = INSTANTIATED;
    memcpy(s->r, START_R, sizeof START_R);
    memcpy(s->iv, START_I, sizeof START_I);
#if N_STRINGS > 0
    for (int k = 0; k < N_STRINGS; k++) snprintf(s->str[k], STRING_CAP, "%s", START_S[k]);
#endif
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || instanceName == NULL) return NULL;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (c == NULL) return NULL;
    c->cb = *functions;
    c->logging = loggingOn;
    c->name = (char *)malloc(strlen(instanceName) + 1);
    if (c->name == NULL) {
        free(c);
        return NULL;
    }
    strcpy(c->name, instanceName);
    if (fmuType != fmi2CoSimulation) {
        log_msg(c, fmi2Error, "logStatusError", "%s supports co-simulation only",
                MODEL_IDENTIFIER_STRING);
        free(c->name);
        free(c);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_msg(c, fmi2Error, "logStatusError", "GUID mismatch: expected %s, got %s", MODEL_GUID,
                fmuGUID ? fmuGUID : "(null)");
        free(c->name);
        free(c);
        return NULL;
    }
    reset_state(&c->s);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return;
    free_resources(inst);
    free(inst->name);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->s.time = startTime;
    ((Instance *)c)->s.start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->s.mode = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    inst->s.mode = STEPPING;
    TWIN_TRY(inst, "exitInitializationMode", block_setup(inst));
    inst->s.initialized = 1;
    TWIN_TRY(inst, "exitInitializationMode", block_initial_outputs(inst));
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->s.mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    reset_state(&((Instance *)c)->s);
    ((Instance *)c)->fault[0] = '\0';
    free_resources((Instance *)c);
    return fmi2OK;
}

/* want: the type letters the call accepts ("R", "IB", "S") */
static int check_vr(Instance *c, const char *call, fmi2ValueReference vr, const char *want) {
    if (vr >= N_VARS || strchr(want, TYPES[vr]) == NULL) {
        log_msg(c, fmi2Error, "logStatusError", "%s: %s: no variable of this type has value "
                "reference %u", c->name, call, vr);
        return 0;
    }
    return 1;
}

static int check_settable(Instance *c, const char *call, fmi2ValueReference vr) {
    if (CAUSALITY[vr] == 'o') {
        log_msg(c, fmi2Error, "logStatusError", "%s: %s: value reference %u is an output",
                c->name, call, vr);
        return 0;
    }
    if (VARIABILITY[vr] == 'f' && c->s.mode >= STEPPING) {
        log_msg(c, fmi2Error, "logStatusError",
                "%s: %s: fixed parameter %u cannot change after initialization", c->name, call,
                vr);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetReal", vr[i], "R")) return fmi2Error;
        value[i] = inst->s.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetReal", vr[i], "R")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetReal", vr[i])) return fmi2Error;
        inst->s.r[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetInteger", vr[i], "I")) return fmi2Error;
        value[i] = inst->s.iv[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetInteger", vr[i], "I")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetInteger", vr[i])) return fmi2Error;
        inst->s.iv[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetBoolean", vr[i], "B")) return fmi2Error;
        value[i] = inst->s.iv[vr[i]] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetBoolean", vr[i], "B")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetBoolean", vr[i])) return fmi2Error;
        inst->s.iv[vr[i]] = value[i] ? 1 : 0;
    }
    return fmi2OK;
}

#if N_STRINGS > 0
static int string_slot(fmi2ValueReference vr) {
    for (int k = 0; k < N_STRINGS; k++)
        if (STRING_VR[k] == vr) return k;
    return -1;
}
#endif

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetString", vr[i], "S")) return fmi2Error;
#if N_STRINGS > 0
        value[i] = inst->s.str[string_slot(vr[i])];
#endif
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    (void)value;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetString", vr[i], "S")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetString", vr[i])) return fmi2Error;
#if N_STRINGS > 0
        if (value[i] == NULL || strlen(value[i]) >= STRING_CAP) {
            log_msg(inst, fmi2Error, "logStatusError",
                    "%s: fmi2SetString: value of %u is NULL or longer than %d bytes", inst->name,
                    vr[i], STRING_CAP - 1);
            return fmi2Error;
        }
        snprintf(inst->s.str[string_slot(vr[i])], STRING_CAP, "%s", value[i]);
#endif
    }
    return fmi2OK;
}

/* ---- FMU state: a copy of State; serialised as its raw bytes (same binary only) ----------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    State *s;
    if (inst == NULL || FMUstate == NULL) return fmi2Error;
    s = (State *)(*FMUstate ? *FMUstate : malloc(sizeof(State)));
    if (s == NULL) return fmi2Error;
    *s = inst->s;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    Instance *inst = (Instance *)c;
    const State *s = (const State *)FMUstate;
    if (inst == NULL || s == NULL || s->magic != STATE_MAGIC) return fmi2Error;
    inst->s = *s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate == NULL) return fmi2Error;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size) {
    (void)c;
    if (FMUstate == NULL || size < sizeof(State)) return fmi2Error;
    memcpy(bytes, FMUstate, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Instance *inst = (Instance *)c;
    State *s;
    if (size != sizeof(State)) {
        log_msg(inst, fmi2Error, "logStatusError", "serialized state has %zu bytes, expected %zu",
                size, sizeof(State));
        return fmi2Error;
    }
    s = (State *)malloc(sizeof(State));
    if (s == NULL) return fmi2Error;
    memcpy(s, bytes, sizeof(State));
    if (s->magic != STATE_MAGIC) {
        free(s);
        log_msg(inst, fmi2Error, "logStatusError", "not a %s state", MODEL_IDENTIFIER_STRING);
        return fmi2Error;
    }
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    log_msg((Instance *)c, fmi2Error, "logStatusError", "directional derivatives not provided");
    return fmi2Error;
}

/* ---- FMI 2.0 co-simulation ----------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    log_msg((Instance *)c, fmi2Error, "logStatusError", "canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    log_msg((Instance *)c, fmi2Error, "logStatusError", "output derivatives not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = (Instance *)c;
    char where[64], t_text[32];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (inst->s.mode != STEPPING) {
        log_msg(inst, fmi2Error, "logStatusError", "%s: fmi2DoStep called before initialization",
                inst->name);
        return fmi2Error;
    }
    snprintf(t_text, sizeof t_text, "%.6g", currentCommunicationPoint);
    if (inst->fault[0] != '\0') {
        log_msg(inst, fmi2Error, "logStatusError",
                "%s: doStep at t=%s s refused after an earlier failure: %s", inst->name, t_text,
                inst->fault);
        return fmi2Error;
    }
    snprintf(where, sizeof where, "doStep at t=%s s", t_text);
    {
        jmp_buf jb;
        jmp_buf *prev = twin_catch;
        twin_catch = &jb;
        if (setjmp(jb)) {
            twin_catch = prev;
            /* a failed step is not a fault: BlockAdapter.do_step does not keep it */
            log_msg(inst, fmi2Error, "logStatusError", "%s: %s failed: %s", inst->name, where,
                    twin_why);
            return fmi2Error;
        }
        block_advance(inst, currentCommunicationPoint, communicationStepSize);
        twin_catch = prev;
    }
    inst->s.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error; /* doStep never returns fmi2Pending */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (inst == NULL || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->s.time;
    return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *inst = (Instance *)c;
    if (inst == NULL || s != fmi2Terminated) return fmi2Discard;
    *value = inst->s.mode == TERMINATED ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

#endif
