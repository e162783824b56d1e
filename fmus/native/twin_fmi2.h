/*
 * twin_fmi2: the FMI 2.0 co-simulation entry points every native twin shares, on twin_core.h
 * (state, value access, FMU state, the hooks' error handling). A twin includes twin_fmi.h,
 * which includes this file unless the twin is compiled with -DTWIN_FMI3 (twin_fmi3.h).
 */
#ifndef TWIN_FMI2_H
#define TWIN_FMI2_H

#include "fmi2Functions.h"

#define TWIN_CALLBACKS fmi2CallbackFunctions cb;
#define TWIN_STATE_NAMES {"Instantiated", "InitializationMode", "StepComplete", "Terminated"}
#include "twin_core.h"

/* The co-simulation state machine of FMI 2.0 (section 4.2.4): the states each call is allowed
 * in (a twin never fails a reset, so it has no error state of its own). */
#define MASK_SETUP INSTANTIATED
#define MASK_ENTER_INIT INSTANTIATED
#define MASK_EXIT_INIT INITIALIZATION
#define MASK_TERMINATE STEPPING
#define MASK_GET (INITIALIZATION | STEPPING | TERMINATED)
#define MASK_SET (INSTANTIATED | INITIALIZATION | STEPPING)
#define MASK_STATUS (STEPPING | TERMINATED)

/* Check the instance and that `call` is allowed in its state (else Error, logged). */
#define GUARD(c, mask, call)                                                                    \
    do {                                                                                        \
        if ((c) == NULL) return fmi2Error;                                                      \
        if (!twin_allowed((Instance *)(c), mask, call)) return fmi2Error;                       \
    } while (0)

static void twin_emit(Instance *c, int status, const char *category, const char *message) {
    if (c->cb.logger == NULL) return;
    c->cb.logger(c->cb.componentEnvironment, c->name, (fmi2Status)status, category, "%s",
                 message);
}

/* ---- FMI 2.0 common functions ------------------------------------------------------------ */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    (void)n;
    (void)categories;
    GUARD(c, MASK_ANY, "fmi2SetDebugLogging");
    ((Instance *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *c;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || instanceName == NULL) return NULL;
    c = twin_new(instanceName);
    if (c == NULL) return NULL;
    c->cb = *functions;
    c->logging = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        log_msg(c, TWIN_ERROR, "logStatusError", "%s supports co-simulation only",
                MODEL_IDENTIFIER_STRING);
        twin_free(c);
        return NULL;
    }
    if (!twin_check_token(c, "GUID", fmuGUID)) {
        twin_free(c);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c) { twin_free((Instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    GUARD(c, MASK_SETUP, "fmi2SetupExperiment");
    ((Instance *)c)->s.time = startTime;
    ((Instance *)c)->s.start_time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GUARD(c, MASK_ENTER_INIT, "fmi2EnterInitializationMode");
    ((Instance *)c)->fsm = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GUARD(c, MASK_EXIT_INIT, "fmi2ExitInitializationMode");
    return (fmi2Status)twin_exit_initialization((Instance *)c);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GUARD(c, MASK_TERMINATE, "fmi2Terminate");
    ((Instance *)c)->fsm = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GUARD(c, MASK_ANY, "fmi2Reset");
    twin_reset((Instance *)c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_GET, "fmi2GetReal");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetReal", vr[i], "R")) return fmi2Error;
        value[i] = inst->s.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_SET, "fmi2SetReal");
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
    GUARD(c, MASK_GET, "fmi2GetInteger");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetInteger", vr[i], "I")) return fmi2Error;
        value[i] = inst->s.iv[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_SET, "fmi2SetInteger");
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
    GUARD(c, MASK_GET, "fmi2GetBoolean");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetBoolean", vr[i], "B")) return fmi2Error;
        value[i] = inst->s.iv[vr[i]] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_SET, "fmi2SetBoolean");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetBoolean", vr[i], "B")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetBoolean", vr[i])) return fmi2Error;
        inst->s.iv[vr[i]] = value[i] ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_GET, "fmi2GetString");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2GetString", vr[i], "S")) return fmi2Error;
        value[i] = twin_get_string(inst, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance *inst = (Instance *)c;
    GUARD(c, MASK_SET, "fmi2SetString");
    for (size_t i = 0; i < nvr; i++) {
        if (!check_vr(inst, "fmi2SetString", vr[i], "S")) return fmi2Error;
        if (!check_settable(inst, "fmi2SetString", vr[i])) return fmi2Error;
        if (twin_set_string(inst, "fmi2SetString", vr[i], value[i]) != TWIN_OK) return fmi2Error;
    }
    return fmi2OK;
}

/* ---- FMU state (twin_core.h) --------------------------------------------------------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD(c, MASK_ANY, "fmi2GetFMUstate");
    return (fmi2Status)twin_get_state((Instance *)c, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    GUARD(c, MASK_ANY, "fmi2SetFMUstate");
    return (fmi2Status)twin_set_state((Instance *)c, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD(c, MASK_ANY, "fmi2FreeFMUstate");
    return (fmi2Status)twin_free_state((Instance *)c, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GUARD(c, MASK_ANY, "fmi2SerializedFMUstateSize");
    if (twin_state_of((Instance *)c, "fmi2SerializedFMUstateSize", FMUstate) == NULL ||
        size == NULL)
        return fmi2Error;
    *size = sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size) {
    GUARD(c, MASK_ANY, "fmi2SerializeFMUstate");
    return (fmi2Status)twin_serialize((Instance *)c, "fmi2SerializeFMUstate", FMUstate, bytes,
                                      size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    GUARD(c, MASK_ANY, "fmi2DeSerializeFMUstate");
    return (fmi2Status)twin_deserialize((Instance *)c, bytes, size, FMUstate);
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
    log_msg((Instance *)c, TWIN_ERROR, "logStatusError", "directional derivatives not provided");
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
    log_msg((Instance *)c, TWIN_ERROR, "logStatusError", "canInterpolateInputs is false");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    log_msg((Instance *)c, TWIN_ERROR, "logStatusError", "output derivatives not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c == NULL) return fmi2Error; /* the state is checked by twin_do_step */
    return (fmi2Status)twin_do_step((Instance *)c, "fmi2DoStep", currentCommunicationPoint,
                                    communicationStepSize);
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
    GUARD(c, MASK_STATUS, "fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime || value == NULL) return fmi2Discard;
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
    GUARD(c, MASK_STATUS, "fmi2GetBooleanStatus");
    if (s != fmi2Terminated || value == NULL) return fmi2Discard;
    *value = inst->fsm == TERMINATED ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c;
    (void)s;
    (void)value;
    return fmi2Discard;
}

#endif
