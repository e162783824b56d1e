/*
 * pyfmu_fmi2: FMI 2.0 co-simulation entry points of the kneecosim Python-FMU loader.
 * Each function checks its instance and hands over to pyfmu_core.c.
 */
#define _POSIX_C_SOURCE 200809L /* strdup */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "pyfmu_core.h"

typedef struct {
    pf_instance core; /* first: the fmi2Component is a pf_instance* */
    fmi2CallbackFunctions callbacks;
} fmi2_instance;

/* FMI 2 messages are printf formats: pass the text with every '%' doubled. */
static void fmi2_forward(pf_instance *inst, int status, const char *category, const char *msg) {
    fmi2_instance *c = (fmi2_instance *)inst;
    char buf[8192];
    size_t k = 0;
    if (c->callbacks.logger == NULL) return;
    for (const char *p = msg; *p && k + 2 < sizeof buf; p++) {
        if (*p == '%') buf[k++] = '%';
        buf[k++] = *p;
    }
    buf[k] = '\0';
    c->callbacks.logger(c->callbacks.componentEnvironment, inst->name, (fmi2Status)status,
                        category, buf);
}

/* A file:// URI (percent-encoded, UTF-8) to a native path, in out. */
static int uri_to_path(const char *uri, char *out, size_t size) {
    const char *p = uri;
    size_t k = 0;
    if (uri == NULL) return -1;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    for (; *p && k + 1 < size; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[k++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            out[k++] = *p;
        }
    }
    while (k > 1 && out[k - 1] == '/') k--;
    out[k] = '\0';
    return 0;
}

#define INST ((pf_instance *)c)
#define CHECK(c)                                                                               \
    if ((c) == NULL) return fmi2Error

/* The co-simulation state machine of FMI 2.0 (section 4.2.4): the states each call is allowed
 * in. Instantiated = PF_INSTANTIATED, initializationMode, stepComplete = PF_STEPPING,
 * terminated, and error (PF_FAILED, after a failed reset: only reset and free). */
static const char *const STATE_NAMES[PF_N_STATES] = {
    "Instantiated", "InitializationMode", "StepComplete", "Terminated", "Error"};
#define MASK_ANY PF_ANY_STATE
#define MASK_SETUP PF_INSTANTIATED
#define MASK_ENTER_INIT PF_INSTANTIATED
#define MASK_EXIT_INIT PF_INITIALIZATION
#define MASK_TERMINATE PF_STEPPING
#define MASK_GET (PF_INITIALIZATION | PF_STEPPING | PF_TERMINATED)
#define MASK_SET (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING)
#define MASK_STATE (PF_INSTANTIATED | PF_INITIALIZATION | PF_STEPPING | PF_TERMINATED)
#define MASK_DO_STEP PF_STEPPING
#define MASK_STATUS (PF_STEPPING | PF_TERMINATED)

/* Check the instance and that `call` is allowed in its state (else Error, logged). */
#define GUARD(c, mask, call)                                                                   \
    do {                                                                                       \
        if ((c) == NULL) return fmi2Error;                                                     \
        if (!pf_allowed(INST, mask, call)) return fmi2Error;                                   \
    } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *callbacks,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    char path[4096];
    fmi2_instance *c = calloc(1, sizeof *c);
    if (c == NULL) return NULL;
    c->core.name = strdup(name ? name : "");
    c->core.log = fmi2_forward;
    c->core.state_names = STATE_NAMES;
    c->core.logging_on = loggingOn;
    if (callbacks) c->callbacks = *callbacks;
    if (type != fmi2CoSimulation) {
        pf_log(INST, PF_ERROR, "logStatusError",
               "%s: fmi2Instantiate: this FMU supports co-simulation only", INST->name);
        pf_free(INST);
        return NULL;
    }
    if (uri_to_path(resources, path, sizeof path) != 0) {
        pf_log(INST, PF_ERROR, "logStatusError",
               "%s: fmi2Instantiate: no fmuResourceLocation given", INST->name);
        pf_free(INST);
        return NULL;
    }
    if (pf_instantiate(INST, guid, path, visible) != 0) {
        pf_free(INST);
        return NULL;
    }
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c) pf_free(INST);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    GUARD(c, MASK_ANY, "fmi2SetDebugLogging");
    pf_set_debug_logging(INST, on, n, categories);
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    GUARD(c, MASK_SETUP, "fmi2SetupExperiment");
    return (fmi2Status)pf_setup(INST, start, stopDefined ? stop : -1.0, tolDefined ? tol : -1.0);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GUARD(c, MASK_ENTER_INIT, "fmi2EnterInitializationMode");
    return (fmi2Status)pf_enter_init(INST);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GUARD(c, MASK_EXIT_INIT, "fmi2ExitInitializationMode");
    return (fmi2Status)pf_exit_init(INST);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GUARD(c, MASK_TERMINATE, "fmi2Terminate");
    return (fmi2Status)pf_terminate(INST);
}

fmi2Status fmi2Reset(fmi2Component c) {
    GUARD(c, MASK_ANY, "fmi2Reset");
    return (fmi2Status)pf_reset(INST);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    GUARD(c, MASK_GET, "fmi2GetReal");
    return (fmi2Status)pf_get_real(INST, vr, n, v);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    GUARD(c, MASK_SET, "fmi2SetReal");
    return (fmi2Status)pf_set_real(INST, vr, n, v);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    GUARD(c, MASK_GET, "fmi2GetInteger");
    return (fmi2Status)pf_get_int(INST, vr, n, (int32_t *)v);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    GUARD(c, MASK_SET, "fmi2SetInteger");
    return (fmi2Status)pf_set_int(INST, vr, n, (const int32_t *)v);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Boolean v[]) {
    GUARD(c, MASK_GET, "fmi2GetBoolean");
    return (fmi2Status)pf_get_bool(INST, vr, n, v);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[]) {
    GUARD(c, MASK_SET, "fmi2SetBoolean");
    return (fmi2Status)pf_set_bool(INST, vr, n, v);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    GUARD(c, MASK_GET, "fmi2GetString");
    return (fmi2Status)pf_get_string(INST, vr, n, v);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    GUARD(c, MASK_SET, "fmi2SetString");
    return (fmi2Status)pf_set_string(INST, vr, n, v);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    GUARD(c, MASK_STATE, "fmi2GetFMUstate");
    return (fmi2Status)pf_get_state(INST, state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    GUARD(c, MASK_STATE, "fmi2SetFMUstate");
    return (fmi2Status)pf_set_state(INST, state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    GUARD(c, MASK_STATE, "fmi2FreeFMUstate");
    return (fmi2Status)pf_free_state(INST, state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    GUARD(c, MASK_STATE, "fmi2SerializedFMUstateSize");
    return (fmi2Status)pf_serialized_size(INST, state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[],
                                 size_t size) {
    GUARD(c, MASK_STATE, "fmi2SerializeFMUstate");
    return (fmi2Status)pf_serialize(INST, state, bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size,
                                   fmi2FMUstate *state) {
    GUARD(c, MASK_STATE, "fmi2DeSerializeFMUstate");
    return (fmi2Status)pf_deserialize(INST, bytes, size, state);
}

static fmi2Status unsupported(fmi2Component c, const char *call) {
    CHECK(c);
    pf_log(INST, PF_ERROR, "logStatusError", "%s: %s is not supported by this FMU", INST->name,
           call);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)u, (void)nu, (void)z, (void)nz, (void)du, (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr, (void)n, (void)order, (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    GUARD(c, MASK_DO_STEP, "fmi2DoStep");
    return (fmi2Status)pf_do_step(INST, t, h);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GUARD(c, MASK_STATUS, "fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus");
    if (value == NULL) return fmi2Error;
    *value = INST->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    GUARD(c, MASK_STATUS, "fmi2GetBooleanStatus");
    if (s != fmi2Terminated) return unsupported(c, "fmi2GetBooleanStatus");
    if (value == NULL) return fmi2Error;
    *value = fmi2False; /* a refused step is an error, never a silent termination */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s, (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
