/*
 * KneeJointC: the knee plant of docs/physics.md §1 as a native FMI 2.0 co-simulation FMU.
 *
 *   J phi'' = tau_g cos(phi) - B phi' - K (phi - phi_r) - tau_ext   (+ hard stops)
 *
 * The same physics as kneecosim.models.knee (stop_torque, acceleration, step_rk4, integrate),
 * written operation for operation in the same order, so that with IEEE double arithmetic and no
 * FMA contraction (see CFLAGS in fmus/native_fmu.py) it computes the same bits. The interface
 * (value references, start values, causalities) comes from knee_joint_vars.h, generated at build
 * time from kneecosim.fmus.knee_joint.KneeJoint.VARIABLES, the Python adapter's declarations.
 * No Python at run time: it loads in any FMI 2.0 host.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "knee_joint_vars.h"

#define STATE_MAGIC 0x4b4a4331u /* "KJC1" */

enum mode { INSTANTIATED, INITIALIZATION, STEPPING, TERMINATED };

/* Everything a rollback must restore: the variables, the parameters frozen at
   exitInitializationMode (the Python adapter builds KneeParams there), time and mode. */
typedef struct {
    unsigned magic;
    int mode;
    double time;
    double r[N_REALS];
    double p[N_REALS];
} State;

typedef struct {
    State s;
    char *name;
    fmi2CallbackFunctions cb;
    fmi2Boolean logging;
} Instance;

static const double START[N_REALS] = START_VALUES;

static void log_msg(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (c == NULL || c->cb.logger == NULL) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", buf);
}

/* ---- physics: kneecosim.models.knee, same operations in the same order ------------------ */
static double py_min0(double x) { return (0.0 < x) ? 0.0 : x; } /* Python min(x, 0.0) */
static double py_max0(double x) { return (0.0 > x) ? 0.0 : x; } /* Python max(x, 0.0) */

static double stop_torque(const double *p, double phi, double dphi) {
    if (phi < p[VR_phi_stop_low])
        return -p[VR_k_stop] * (phi - p[VR_phi_stop_low]) - p[VR_b_stop] * py_min0(dphi);
    if (phi > p[VR_phi_stop_high])
        return -p[VR_k_stop] * (phi - p[VR_phi_stop_high]) - p[VR_b_stop] * py_max0(dphi);
    return 0.0;
}

static double acceleration(const double *p, double phi, double dphi, double tau_ext) {
    double flexion = p[VR_tau_g] * cos(phi) - p[VR_B] * dphi - p[VR_K] * (phi - p[VR_phi_r]) +
                     stop_torque(p, phi, dphi);
    return (flexion - tau_ext) / p[VR_J];
}

static void step_rk4(const double *p, double *phi, double *dphi, double tau, double h) {
    double x = *phi, v = *dphi;
    double k1p = v, k1v = acceleration(p, x, v, tau);
    double k2p = v + 0.5 * h * k1v;
    double k2v = acceleration(p, x + 0.5 * h * k1p, v + 0.5 * h * k1v, tau);
    double k3p = v + 0.5 * h * k2v;
    double k3v = acceleration(p, x + 0.5 * h * k2p, v + 0.5 * h * k2v, tau);
    double k4p = v + h * k3v;
    double k4v = acceleration(p, x + h * k3p, v + h * k3v, tau);
    *phi = x + h / 6.0 * (k1p + 2 * k2p + 2 * k3p + k4p);
    *dphi = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
}

static void integrate(const double *p, double *phi, double *dphi, double tau, double h,
                      double max_substep) {
    double q = ceil(h / max_substep - 1e-9);
    long n = q < 1.0 ? 1 : (long)q;
    double sub = h / (double)n;
    for (long i = 0; i < n; i++) step_rk4(p, phi, dphi, tau, sub);
}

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
    s->magic = STATE_MAGIC;
    s->mode = INSTANTIATED;
    s->time = 0.0;
    memcpy(s->r, START, sizeof START);
    memcpy(s->p, START, sizeof START);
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
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->s.mode = INITIALIZATION;
    return fmi2OK;
}

/* initial="calculated" outputs: the initial state, from the parameters phi0 and dphi0. */
static void initial_outputs(State *s) {
    s->r[VR_phi] = s->r[VR_phi0];
    s->r[VR_dphi] = s->r[VR_dphi0];
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    memcpy(inst->s.p, inst->s.r, sizeof inst->s.p);
    initial_outputs(&inst->s);
    inst->s.mode = STEPPING;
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
    return fmi2OK;
}

static fmi2Status bad_vr(Instance *c, const char *call, fmi2ValueReference vr) {
    log_msg(c, fmi2Error, "logStatusError", "%s: no variable with value reference %u", call, vr);
    return fmi2Error;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (inst->s.mode == INITIALIZATION) initial_outputs(&inst->s);
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) return bad_vr(inst, "fmi2GetReal", vr[i]);
        value[i] = inst->s.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N_REALS) return bad_vr(inst, "fmi2SetReal", vr[i]);
        if (CAUSALITY[vr[i]] == 'o') {
            log_msg(inst, fmi2Error, "logStatusError",
                    "fmi2SetReal: value reference %u is an output", vr[i]);
            return fmi2Error;
        }
        if (VARIABILITY[vr[i]] == 'f' && inst->s.mode >= STEPPING) {
            log_msg(inst, fmi2Error, "logStatusError",
                    "fmi2SetReal: fixed parameter %u cannot change after initialization", vr[i]);
            return fmi2Error;
        }
        inst->s.r[vr[i]] = value[i];
    }
    return fmi2OK;
}

static fmi2Status no_such(Instance *c, const char *call, size_t nvr, const fmi2ValueReference *vr) {
    if (nvr == 0) return fmi2OK;
    return bad_vr(c, call, vr[0]);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2GetInteger", nvr, vr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2GetBoolean", nvr, vr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2GetString", nvr, vr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2SetInteger", nvr, vr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2SetBoolean", nvr, vr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)value;
    return no_such((Instance *)c, "fmi2SetString", nvr, vr);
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
    double tau, phi, dphi;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (inst->s.mode != STEPPING) {
        log_msg(inst, fmi2Error, "logStatusError", "fmi2DoStep called before initialization");
        return fmi2Error;
    }
    if (!(communicationStepSize > 0.0)) {
        log_msg(inst, fmi2Error, "logStatusError", "step size %g is not positive",
                communicationStepSize);
        return fmi2Error;
    }
    tau = inst->s.r[VR_tau_muscle] + inst->s.r[VR_tau_orthosis] + inst->s.r[VR_tau_disturbance];
    if (!isfinite(tau)) {
        log_msg(inst, fmi2Error, "logStatusError", "%s: doStep at t=%g s failed: non-finite input "
                "torque %g N m", inst->name, currentCommunicationPoint, tau);
        return fmi2Error;
    }
    phi = inst->s.r[VR_phi];
    dphi = inst->s.r[VR_dphi];
    integrate(inst->s.p, &phi, &dphi, tau, communicationStepSize, inst->s.p[VR_max_substep]);
    inst->s.r[VR_phi] = phi;
    inst->s.r[VR_dphi] = dphi;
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
