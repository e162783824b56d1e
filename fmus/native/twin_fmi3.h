/*
 * twin_fmi3: the FMI 3.0 co-simulation entry points every native twin shares, on twin_core.h
 * (state, value access, FMU state, the hooks' error handling), the same as twin_fmi2.h's.
 * A twin includes twin_fmi.h and is compiled with -DTWIN_FMI3 for this version.
 *
 * Types: Float64 <-> the adapter's Real, Int32 <-> Integer, Boolean, String, with the FMI 2.0
 * value references; value reference N_VARS is the independent variable `time` (the last
 * communication point), as in kneecosim.fmus.model_description3. The FMI 3.0 functions a
 * twin does not offer (other types, clocks, event mode, model exchange, derivatives) return
 * fmi3Error from a stub compiled with the FMU (kneecosim.fmus.native_fmu.stub_source).
 */
#ifndef TWIN_FMI3_H
#define TWIN_FMI3_H

#include "fmi3Functions.h"

#define TWIN_CALLBACKS                                                                          \
    fmi3LogMessageCallback logger;                                                             \
    fmi3InstanceEnvironment env;
#define TWIN_STATE_NAMES {"Instantiated", "InitializationMode", "StepMode", "Terminated"}
#include "twin_core.h"

/* The co-simulation state machine of FMI 3.0 (section 4.2) without event mode: the states each
 * call is allowed in. Getting values is allowed in Instantiated too (the start values), as
 * FMI 3.0.1 allows. */
#define MASK_ENTER_INIT INSTANTIATED
#define MASK_EXIT_INIT INITIALIZATION
#define MASK_TERMINATE STEPPING
#define MASK_GET (INSTANTIATED | INITIALIZATION | STEPPING | TERMINATED)
#define MASK_SET (INSTANTIATED | INITIALIZATION | STEPPING)

/* Check the instance and that `call` is allowed in its state (else Error, logged). */
#define GUARD(c, mask, call)                                                                    \
    do {                                                                                        \
        if ((c) == NULL) return fmi3Error;                                                      \
        if (!twin_allowed((Instance *)(c), mask, call)) return fmi3Error;                       \
    } while (0)

static void twin_emit(Instance *c, int status, const char *category, const char *message) {
    if (c->logger == NULL) return;
    c->logger(c->env, (fmi3Status)status, category, message);
}

#define INST(c) ((Instance *)(c))

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t n,
                               const fmi3String categories[]) {
    (void)n;
    (void)categories;
    GUARD(c, MASK_ANY, "fmi3SetDebugLogging");
    INST(c)->logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *c;
    (void)resourcePath, (void)visible, (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables, (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (instanceName == NULL) return NULL;
    c = twin_new(instanceName);
    if (c == NULL) return NULL;
    c->logger = logMessage;
    c->env = instanceEnvironment;
    c->logging = loggingOn;
    if (eventModeUsed) {
        log_msg(c, TWIN_ERROR, "logStatusError",
                "%s: fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode is "
                "false)", c->name);
        twin_free(c);
        return NULL;
    }
    if (!twin_check_token(c, "instantiationToken", instantiationToken)) {
        twin_free(c);
        return NULL;
    }
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String token,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName, (void)token, (void)resourcePath, (void)visible, (void)loggingOn;
    if (logMessage)
        logMessage(env, fmi3Error, "logStatusError",
                   MODEL_IDENTIFIER_STRING " supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String token, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)token, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage)
        logMessage(env, fmi3Error, "logStatusError",
                   MODEL_IDENTIFIER_STRING " supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { twin_free(INST(c)); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    GUARD(c, MASK_ENTER_INIT, "fmi3EnterInitializationMode");
    INST(c)->s.time = startTime;
    INST(c)->s.start_time = startTime;
    INST(c)->fsm = INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    GUARD(c, MASK_EXIT_INIT, "fmi3ExitInitializationMode");
    return (fmi3Status)twin_exit_initialization(INST(c));
}

/* Step Mode is entered from Event Mode only, which a twin never enters (eventModeUsed is
 * refused at instantiation): the call is never allowed. */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    GUARD(c, 0, "fmi3EnterStepMode (Event Mode is never used)");
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    GUARD(c, MASK_TERMINATE, "fmi3Terminate");
    INST(c)->fsm = TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    GUARD(c, MASK_ANY, "fmi3Reset");
    twin_reset(INST(c));
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_GET, "fmi3GetFloat64");
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == N_VARS) { /* the independent variable */
            values[i] = inst->s.time;
            continue;
        }
        if (!check_vr(inst, "fmi3GetFloat64", vr[i], "R")) return fmi3Error;
        values[i] = inst->s.r[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_SET, "fmi3SetFloat64");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3SetFloat64", vr[i], "R")) return fmi3Error;
        if (!check_settable(inst, "fmi3SetFloat64", vr[i])) return fmi3Error;
        inst->s.r[vr[i]] = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_GET, "fmi3GetInt32");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3GetInt32", vr[i], "I")) return fmi3Error;
        values[i] = inst->s.iv[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_SET, "fmi3SetInt32");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3SetInt32", vr[i], "I")) return fmi3Error;
        if (!check_settable(inst, "fmi3SetInt32", vr[i])) return fmi3Error;
        inst->s.iv[vr[i]] = values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_GET, "fmi3GetBoolean");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3GetBoolean", vr[i], "B")) return fmi3Error;
        values[i] = inst->s.iv[vr[i]] ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_SET, "fmi3SetBoolean");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3SetBoolean", vr[i], "B")) return fmi3Error;
        if (!check_settable(inst, "fmi3SetBoolean", vr[i])) return fmi3Error;
        inst->s.iv[vr[i]] = values[i] ? 1 : 0;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_GET, "fmi3GetString");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3GetString", vr[i], "S")) return fmi3Error;
        values[i] = twin_get_string(inst, vr[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    Instance *inst = INST(c);
    (void)nValues;
    GUARD(c, MASK_SET, "fmi3SetString");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi3SetString", vr[i], "S")) return fmi3Error;
        if (!check_settable(inst, "fmi3SetString", vr[i])) return fmi3Error;
        if (twin_set_string(inst, "fmi3SetString", vr[i], values[i]) != TWIN_OK)
            return fmi3Error;
    }
    return fmi3OK;
}

/* ---- FMU state (twin_core.h) --------------------------------------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    GUARD(c, MASK_ANY, "fmi3GetFMUState");
    return (fmi3Status)twin_get_state(INST(c), "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    GUARD(c, MASK_ANY, "fmi3SetFMUState");
    return (fmi3Status)twin_set_state(INST(c), "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    GUARD(c, MASK_ANY, "fmi3FreeFMUState");
    return (fmi3Status)twin_free_state(INST(c), "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    GUARD(c, MASK_ANY, "fmi3SerializedFMUStateSize");
    if (twin_state_of(INST(c), "fmi3SerializedFMUStateSize", FMUState) == NULL || size == NULL)
        return fmi3Error;
    *size = sizeof(State);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    GUARD(c, MASK_ANY, "fmi3SerializeFMUState");
    return (fmi3Status)twin_serialize(INST(c), "fmi3SerializeFMUState", FMUState,
                                      serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    GUARD(c, MASK_ANY, "fmi3DeserializeFMUState");
    return (fmi3Status)twin_deserialize(INST(c), serializedState, size, FMUState);
}

/* ---- FMI 3.0 co-simulation ----------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) return fmi3Error; /* the state is checked by twin_do_step */
    status = twin_do_step(INST(c), "fmi3DoStep", currentCommunicationPoint,
                          communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST(c)->s.time;
    return (fmi3Status)status;
}

#endif
