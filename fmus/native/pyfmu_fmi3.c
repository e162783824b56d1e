/*
 * pyfmu_fmi3: FMI 3.0 co-simulation entry points of the kneecosim Python-FMU loader.
 * Float64 <-> pythonfmu Real, Int32 <-> Integer, Boolean, String; the other FMI 3 functions
 * (other types, clocks, event mode, model exchange) return fmi3Error from a stub compiled with
 * the FMU (native_fmu.stub_source).
 */
#define _POSIX_C_SOURCE 200809L /* strdup */
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "pyfmu_core.h"

typedef struct {
    pf_instance core; /* first: the fmi3Instance is a pf_instance* */
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
} fmi3_instance;

static void fmi3_forward(pf_instance *inst, int status, const char *category, const char *msg) {
    fmi3_instance *c = (fmi3_instance *)inst;
    if (c->logger) c->logger(c->env, (fmi3Status)status, category, msg);
}

#define INST ((pf_instance *)c)

/* The co-simulation state machine of FMI 3.0 (section 4.2) without event mode: the states each
 * call is allowed in. Error is PF_FAILED (after a failed reset: only reset and free). Getting
 * values is allowed in Instantiated too (the start values), as FMI 3.0.1 allows. */
static const char *const STATE_NAMES[PF_N_STATES] = {
    "Instantiated", "InitializationMode", "StepMode", "Terminated", "Error"};
#define MASK_ANY PF_ANY_STATE
#define MASK_ENTER_INIT PF_INSTANTIATED
#define MASK_EXIT_INIT PF_INITIALIZATION
#define MASK_TERMINATE PF_STEPPING
#define MASK_GET (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING | PF_TERMINATED)
#define MASK_SET (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING)
#define MASK_STATE (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING | PF_TERMINATED)
#define MASK_DO_STEP PF_STEPPING

/* Check the instance and that `call` is allowed in its state (else Error, logged). */
#define GUARD(c, mask, call)                                                                   \
    do {                                                                                       \
        if ((c) == NULL) return fmi3Error;                                                     \
        if (!pf_allowed(INST, mask, call)) return fmi3Error;                                   \
    } while (0)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    char path[4096];
    size_t k;
    fmi3_instance *c = calloc(1, sizeof *c);
    (void)earlyReturnAllowed, (void)required, (void)nRequired, (void)intermediateUpdate;
    if (c == NULL) return NULL;
    c->core.name = strdup(name ? name : "");
    c->core.log = fmi3_forward;
    c->core.state_names = STATE_NAMES;
    c->core.logging_on = loggingOn;
    c->logger = logMessage;
    c->env = env;
    if (eventModeUsed) {
        pf_log(INST, PF_ERROR, "logStatusError",
               "%s: fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode is "
               "false)", INST->name);
        pf_free(INST);
        return NULL;
    }
    if (resourcePath == NULL || !*resourcePath) {
        pf_log(INST, PF_ERROR, "logStatusError",
               "%s: fmi3InstantiateCoSimulation: no resourcePath given", INST->name);
        pf_free(INST);
        return NULL;
    }
    strncpy(path, resourcePath, sizeof path - 1);
    path[sizeof path - 1] = '\0';
    for (k = strlen(path); k > 1 && path[k - 1] == '/'; k--) path[k - 1] = '\0';
    if (pf_instantiate(INST, token, path, visible) != 0) {
        pf_free(INST);
        return NULL;
    }
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String path,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage) {
    (void)name, (void)token, (void)path, (void)visible, (void)loggingOn;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String name, fmi3String token, fmi3String path, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lock,
    fmi3UnlockPreemptionCallback unlock) {
    (void)name, (void)token, (void)path, (void)visible, (void)loggingOn, (void)clockUpdate;
    (void)lock, (void)unlock;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    if (c) pf_free(INST);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                               const fmi3String categories[]) {
    GUARD(c, MASK_ANY, "fmi3SetDebugLogging");
    pf_set_debug_logging(INST, on, n, categories);
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDefined, fmi3Float64 tol,
                                       fmi3Float64 start, fmi3Boolean stopDefined,
                                       fmi3Float64 stop) {
    int status;
    GUARD(c, MASK_ENTER_INIT, "fmi3EnterInitializationMode");
    status = pf_setup(INST, start, stopDefined ? stop : -1.0, tolDefined ? tol : -1.0);
    if (status >= PF_ERROR) return (fmi3Status)status;
    return (fmi3Status)pf_enter_init(INST);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    GUARD(c, MASK_EXIT_INIT, "fmi3ExitInitializationMode");
    return (fmi3Status)pf_exit_init(INST);
}

/* Step Mode is entered from Event Mode only, which this FMU never enters (eventModeUsed is
 * refused at instantiation): the call is never allowed. */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    GUARD(c, 0, "fmi3EnterStepMode (Event Mode is never used)");
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    GUARD(c, MASK_TERMINATE, "fmi3Terminate");
    return (fmi3Status)pf_terminate(INST);
}

fmi3Status fmi3Reset(fmi3Instance c) {
    GUARD(c, MASK_ANY, "fmi3Reset");
    return (fmi3Status)pf_reset(INST);
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Float64 v[], size_t nValues) {
    GUARD(c, MASK_GET, "fmi3GetFloat64");
    (void)nValues;
    return (fmi3Status)pf_get_real(INST, vr, n, v);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Float64 v[], size_t nValues) {
    GUARD(c, MASK_SET, "fmi3SetFloat64");
    (void)nValues;
    return (fmi3Status)pf_set_real(INST, vr, n, v);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[],
                        size_t nValues) {
    GUARD(c, MASK_GET, "fmi3GetInt32");
    (void)nValues;
    return (fmi3Status)pf_get_int(INST, vr, n, v);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                        const fmi3Int32 v[], size_t nValues) {
    GUARD(c, MASK_SET, "fmi3SetInt32");
    (void)nValues;
    return (fmi3Status)pf_set_int(INST, vr, n, v);
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          fmi3Boolean v[], size_t nValues) {
    int *tmp;
    int status;
    GUARD(c, MASK_GET, "fmi3GetBoolean");
    (void)nValues;
    tmp = calloc(n + 1, sizeof(int));
    if (tmp == NULL) return fmi3Error;
    status = pf_get_bool(INST, vr, n, tmp);
    for (size_t i = 0; i < n; i++) v[i] = tmp[i] != 0;
    free(tmp);
    return (fmi3Status)status;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                          const fmi3Boolean v[], size_t nValues) {
    int *tmp;
    int status;
    GUARD(c, MASK_SET, "fmi3SetBoolean");
    (void)nValues;
    tmp = calloc(n + 1, sizeof(int));
    if (tmp == NULL) return fmi3Error;
    for (size_t i = 0; i < n; i++) tmp[i] = v[i];
    status = pf_set_bool(INST, vr, n, tmp);
    free(tmp);
    return (fmi3Status)status;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                         fmi3String v[], size_t nValues) {
    GUARD(c, MASK_GET, "fmi3GetString");
    (void)nValues;
    return (fmi3Status)pf_get_string(INST, vr, n, v);
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                         const fmi3String v[], size_t nValues) {
    GUARD(c, MASK_SET, "fmi3SetString");
    (void)nValues;
    return (fmi3Status)pf_set_string(INST, vr, n, v);
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    GUARD(c, MASK_STATE, "fmi3GetFMUState");
    return (fmi3Status)pf_get_state(INST, state);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    GUARD(c, MASK_STATE, "fmi3SetFMUState");
    return (fmi3Status)pf_set_state(INST, state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    GUARD(c, MASK_STATE, "fmi3FreeFMUState");
    return (fmi3Status)pf_free_state(INST, state);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size) {
    GUARD(c, MASK_STATE, "fmi3SerializedFMUStateSize");
    return (fmi3Status)pf_serialized_size(INST, state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[],
                                 size_t size) {
    GUARD(c, MASK_STATE, "fmi3SerializeFMUState");
    return (fmi3Status)pf_serialize(INST, state, (char *)bytes, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size,
                                   fmi3FMUState *state) {
    GUARD(c, MASK_STATE, "fmi3DeserializeFMUState");
    return (fmi3Status)pf_deserialize(INST, (const char *)bytes, size, state);
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSetPrior,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int status;
    (void)noSetPrior;
    GUARD(c, MASK_DO_STEP, "fmi3DoStep");
    status = pf_do_step(INST, t, h);
    if (eventHandlingNeeded) *eventHandlingNeeded = false;
    if (terminateSimulation) *terminateSimulation = false;
    if (earlyReturn) *earlyReturn = false;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST->time;
    return (fmi3Status)status;
}
