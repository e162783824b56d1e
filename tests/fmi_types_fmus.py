"""Two foreign test FMUs, compiled from C by the tests that use them (never committed built):

- ``Types2`` (FMI 2.0): Real, Integer, Boolean, String and Enumeration outputs (a step counter
  ``n`` and what follows from it) and inputs echoed to outputs (direct feedthrough);
- ``Types3`` (FMI 3.0): every FMI 3 scalar type (Float32/64, Int8 ... UInt64, Boolean, String,
  Enumeration), a Float64 array output ``arr[3]``, and echoed inputs.

Both end the simulation when the time reaches the parameter ``terminate_at`` (> 0): FMI 2 by
fmi2Discard with fmi2Terminated = true, FMI 3 by terminateSimulation.
"""

from __future__ import annotations

from pathlib import Path

from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from kneecosim.fmus.native_fmu import build_c_fmu

# (name, type, vr, causality, dependencies (names), start or None); outputs computed from n
TYPES2 = [
    ("real_out", "Real", 0, "output", [], None),
    ("in_real", "Real", 1, "input", [], "0"),
    ("real_echo", "Real", 2, "output", ["in_real"], None),
    ("terminate_at", "Real", 3, "parameter", [], "0"),
    ("counter", "Integer", 0, "output", [], None),
    ("in_int", "Integer", 1, "input", [], "0"),
    ("int_echo", "Integer", 2, "output", ["in_int"], None),
    ("mode", "Enumeration", 3, "output", [], None),
    ("in_mode", "Enumeration", 4, "input", [], "1"),
    ("mode_echo", "Enumeration", 5, "output", ["in_mode"], None),
    ("flag", "Boolean", 0, "output", [], None),
    ("in_bool", "Boolean", 1, "input", [], "false"),
    ("bool_echo", "Boolean", 2, "output", ["in_bool"], None),
    ("label", "String", 0, "output", [], None),
    ("in_str", "String", 1, "input", [], ""),
    ("str_echo", "String", 2, "output", ["in_str"], None),
]

TYPES3 = [
    ("time", "Float64", 0, "independent", [], None),
    ("f64_out", "Float64", 1, "output", [], None),
    ("in_f64", "Float64", 2, "input", [], "0"),
    ("f64_echo", "Float64", 3, "output", ["in_f64"], None),
    ("terminate_at", "Float64", 4, "parameter", [], "0"),
    ("arr", "Float64", 5, "output", [], None),  # 3 elements
    ("f32_out", "Float32", 10, "output", [], None),
    ("i8", "Int8", 11, "output", [], None),
    ("u8", "UInt8", 12, "output", [], None),
    ("i16", "Int16", 13, "output", [], None),
    ("u16", "UInt16", 14, "output", [], None),
    ("i32", "Int32", 15, "output", [], None),
    ("in_i32", "Int32", 16, "input", [], "0"),
    ("i32_echo", "Int32", 17, "output", ["in_i32"], None),
    ("u32", "UInt32", 18, "output", [], None),
    ("i64", "Int64", 19, "output", [], None),
    ("u64", "UInt64", 20, "output", [], None),
    ("flag", "Boolean", 21, "output", [], None),
    ("in_bool", "Boolean", 22, "input", [], "false"),
    ("bool_echo", "Boolean", 23, "output", ["in_bool"], None),
    ("label", "String", 24, "output", [], None),
    ("in_str", "String", 25, "input", [], ""),
    ("str_echo", "String", 26, "output", ["in_str"], None),
    ("mode", "Enumeration", 27, "output", [], None),
    ("in_mode", "Enumeration", 28, "input", [], "1"),
    ("mode_echo", "Enumeration", 29, "output", ["in_mode"], None),
]


def _fmi2_xml() -> str:
    rows, outputs = [], []
    index = {name: i + 1 for i, (name, *_) in enumerate(TYPES2)}
    for name, kind, vr, causality, deps, start in TYPES2:
        variability = ' variability="fixed"' if causality == "parameter" else ""
        if kind != "Real" and causality != "parameter":
            variability = ' variability="discrete"'
        initial = ' initial="calculated"' if causality == "output" else ""
        declared = ' declaredType="Mode"' if kind == "Enumeration" else ""
        start_attr = f' start="{start}"' if start is not None else ""
        rows.append(
            f'<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"'
            f"{variability}{initial}><{kind}{declared}{start_attr}/></ScalarVariable>"
        )
        if causality == "output":
            dep = " ".join(str(index[d]) for d in deps)
            kinds = " ".join("dependent" for _ in deps)
            outputs.append(
                f'<Unknown index="{index[name]}" dependencies="{dep}"'
                + (f' dependenciesKind="{kinds}"' if deps else "")
                + "/>"
            )
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Types2"
  guid="{{7a1c0e55-2b8d-4a5e-9c3f-0d1e2f3a4b5c}}"
  description="Test FMU (C): every FMI 2 type" generationTool="kneecosim tests">
  <CoSimulation modelIdentifier="Types2" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions><SimpleType name="Mode"><Enumeration><Item name="one" value="1"/>
    <Item name="two" value="2"/><Item name="three" value="3"/></Enumeration></SimpleType>
  </TypeDefinitions>
  <ModelVariables>{"".join(rows)}</ModelVariables>
  <ModelStructure><Outputs>{"".join(outputs)}</Outputs>
    <InitialUnknowns>{"".join(outputs)}</InitialUnknowns></ModelStructure>
</fmiModelDescription>
"""


TYPES2_C = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
typedef struct {
    double t, in_real, terminate_at; int n, in_int, in_mode, in_bool, terminated;
    char in_str[64];
} S;
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String k[]) {
    (void)c; (void)on; (void)n; (void)k; return fmi2OK; }
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
    const fmi2CallbackFunctions *f, fmi2Boolean visible, fmi2Boolean logging) {
    S *s = (S *)calloc(1, sizeof(S));
    (void)name; (void)type; (void)guid; (void)res; (void)f; (void)visible; (void)logging;
    s->in_mode = 1; return s; }
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0,
    fmi2Boolean d, fmi2Real t1) { (void)a; (void)b; (void)d; (void)t1; ((S *)c)->t = t0;
    return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = s->t; break; case 1: v[i] = s->in_real; break;
        case 2: v[i] = 0.5 * s->in_real; break; case 3: v[i] = s->terminate_at; break;
        default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Real v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 1: s->in_real = v[i]; break; case 3: s->terminate_at = v[i]; break;
        default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    fmi2Integer v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = s->n; break; case 1: v[i] = s->in_int; break;
        case 2: v[i] = 2 * s->in_int; break; case 3: v[i] = s->n % 3 + 1; break;
        case 4: case 5: v[i] = s->in_mode; break; default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Integer v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 1: s->in_int = v[i]; break; case 4: s->in_mode = v[i]; break;
        default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    fmi2Boolean v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = s->n % 2 == 1; break; case 1: v[i] = s->in_bool; break;
        case 2: v[i] = !s->in_bool; break; default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2Boolean v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) { if (vr[i] != 1) return fmi2Error; s->in_bool = v[i] != 0; }
    return fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    fmi2String v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) switch (vr[i]) {
        case 0: v[i] = s->n % 2 ? "odd" : "even"; break;
        case 1: case 2: v[i] = s->in_str; break; default: return fmi2Error; }
    return fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
    const fmi2String v[]) {
    S *s = (S *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 1) return fmi2Error;
        strncpy(s->in_str, v[i] ? v[i] : "", sizeof s->in_str - 1); }
    return fmi2OK; }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no) {
    S *s = (S *)c; (void)no;
    s->n += 1; s->t = t + h;
    if (s->terminate_at > 0 && s->t >= s->terminate_at - 1e-12) {
        s->terminated = 1; return fmi2Discard; }
    return fmi2OK; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return fmi2Discard;
    *v = ((S *)c)->terminated; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = ((S *)c)->t; return fmi2OK; }
"""

TYPES2_FUNCTIONS = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2SetReal",
    "fmi2GetInteger", "fmi2SetInteger", "fmi2GetBoolean", "fmi2SetBoolean", "fmi2GetString",
    "fmi2SetString", "fmi2DoStep", "fmi2GetBooleanStatus", "fmi2GetRealStatus",
}  # fmt: skip


def _fmi3_xml() -> str:
    rows, outputs = [], []
    for name, kind, vr, causality, deps, start in TYPES3:
        variability = ""
        if causality == "parameter":
            variability = ' variability="fixed"'
        elif kind not in ("Float64", "Float32") or causality == "independent":
            variability = ' variability="discrete"' if causality != "independent" else ""
        initial = ' initial="calculated"' if causality == "output" else ""
        declared = ' declaredType="Mode"' if kind == "Enumeration" else ""
        start_attr = f' start="{start}"' if start is not None else ""
        inner = '<Dimension start="3"/>' if name == "arr" else ""
        if kind == "String" and start is not None:  # FMI 3 strings: <Start value=""/>
            start_attr, inner = "", f'<Start value="{start}"/>'
        rows.append(
            f'<{kind} name="{name}" valueReference="{vr}" causality="{causality}"{variability}'
            f"{initial}{declared}{start_attr}>{inner}</{kind}>"
        )
        if causality == "output":
            by_name = {r[0]: r[2] for r in TYPES3}
            dep = " ".join(str(by_name[d]) for d in deps)
            extra = (
                f' dependencies="{dep}" dependenciesKind="dependent"'
                if deps
                else (' dependencies=""')
            )
            outputs.append(f'<Output valueReference="{vr}"{extra}/>')
    initial = "".join(o.replace("<Output", "<InitialUnknown") for o in outputs)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Types3" instantiationToken="TYPES3"
  description="Test FMU (FMI 3.0, C): every FMI 3 type" generationTool="kneecosim tests">
  <CoSimulation modelIdentifier="Types3" canHandleVariableCommunicationStepSize="true"/>
  <TypeDefinitions><EnumerationType name="Mode"><Item name="one" value="1"/>
    <Item name="two" value="2"/><Item name="three" value="3"/></EnumerationType>
  </TypeDefinitions>
  <ModelVariables>{"".join(rows)}</ModelVariables>
  <ModelStructure>{"".join(outputs)}{initial}</ModelStructure>
</fmiModelDescription>
"""


TYPES3_C = r"""
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
typedef struct {
    double t, in_f64, terminate_at; long long n; int in_i32, in_bool, terminated;
    long long in_mode; char in_str[64];
} S;
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String k[]) {
    (void)c; (void)on; (void)n; (void)k; return fmi3OK; }
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean visible, fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    S *s;
    (void)name; (void)res; (void)visible; (void)logging; (void)early; (void)req; (void)nreq;
    (void)env; (void)log; (void)upd;
    if (strcmp(token, "TYPES3") != 0 || eventMode) return NULL;
    s = (S *)calloc(1, sizeof(S)); s->in_mode = 1; return s; }
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol,
    fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 t1) {
    (void)td; (void)tol; (void)sd; (void)t1; ((S *)c)->t = t0; return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { (void)c; return fmi3Error; }
#define LOOP for (size_t i = 0, k = 0; i < n; i++) switch (vr[i])
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Float64 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP {
        case 0: case 1: v[k++] = s->t; break; case 2: v[k++] = s->in_f64; break;
        case 3: v[k++] = 0.5 * s->in_f64; break; case 4: v[k++] = s->terminate_at; break;
        case 5: for (int j = 1; j <= 3; j++) v[k++] = s->t * j; break;
        default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 2: s->in_f64 = v[k++]; break; case 4: s->terminate_at = v[k++]; break;
        default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Float32 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 10: v[k++] = (float)(0.5 * s->t); break; default: return fmi3Error; }
    return fmi3OK; }
#define GETTER(T, VR, EXPR) fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], \
    size_t n, fmi3##T v[], size_t nv) { S *s = (S *)c; (void)nv; \
    LOOP { case VR: v[k++] = (fmi3##T)(EXPR); break; default: return fmi3Error; } return fmi3OK; }
GETTER(Int8, 11, s->n % 100 - 50)
GETTER(UInt8, 12, s->n % 200)
GETTER(Int16, 13, -s->n)
GETTER(UInt16, 14, s->n)
GETTER(UInt32, 18, 3 * s->n)
GETTER(UInt64, 20, 9223372036854775808ULL + (unsigned long long)s->n)
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Int32 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 15: v[k++] = (fmi3Int32)s->n; break; case 16: v[k++] = s->in_i32; break;
        case 17: v[k++] = 2 * s->in_i32; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Int32 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 16: s->in_i32 = v[k++]; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Int64 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 19: v[k++] = 1152921504606846976LL + s->n; break;
        case 27: v[k++] = s->n % 3 + 1; break; case 28: case 29: v[k++] = s->in_mode; break;
        default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Int64 v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 28: s->in_mode = v[k++]; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3Boolean v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 21: v[k++] = s->n % 2 == 1; break; case 22: v[k++] = s->in_bool; break;
        case 23: v[k++] = !s->in_bool; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3Boolean v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 22: s->in_bool = v[k++] != 0; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    fmi3String v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 24: v[k++] = s->n % 2 ? "odd" : "even"; break;
        case 25: case 26: v[k++] = s->in_str; break; default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
    const fmi3String v[], size_t nv) {
    S *s = (S *)c; (void)nv;
    LOOP { case 25: strncpy(s->in_str, v[k] ? v[k] : "", sizeof s->in_str - 1); k++; break;
        default: return fmi3Error; }
    return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
    fmi3Boolean *event, fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    S *s = (S *)c; (void)noSet;
    s->n += 1; s->t = t + h;
    *event = fmi3False; *early = fmi3False; *last = s->t;
    *terminate = s->terminate_at > 0 && s->t >= s->terminate_at - 1e-12;
    return fmi3OK; }
"""

TYPES3_FUNCTIONS = {
    "fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateCoSimulation", "fmi3FreeInstance",
    "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
    "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetFloat32", "fmi3GetInt8", "fmi3GetUInt8",
    "fmi3GetInt16", "fmi3GetUInt16", "fmi3GetInt32", "fmi3SetInt32", "fmi3GetUInt32",
    "fmi3GetInt64", "fmi3SetInt64", "fmi3GetUInt64", "fmi3GetBoolean", "fmi3SetBoolean",
    "fmi3GetString", "fmi3SetString", "fmi3DoStep",
}  # fmt: skip


def build_types_fmus(folder: Path) -> dict[str, Path]:
    """Compile both FMUs into ``folder`` (a temp folder); return name -> .fmu path."""
    stubs2 = {n for n in dir(FMU2Slave) if n.startswith("fmi2")} - TYPES2_FUNCTIONS
    stubs3 = {n for n in dir(FMU3Slave) if n.startswith("fmi3")} - TYPES3_FUNCTIONS
    return {
        "Types2": build_c_fmu(
            folder / "Types2.fmu", "Types2", _fmi2_xml(), {"types2.c": TYPES2_C}, stubs=stubs2
        ),
        "Types3": build_c_fmu(
            folder / "Types3.fmu",
            "Types3",
            _fmi3_xml(),
            {"types3.c": TYPES3_C},
            fmi_version="3.0",
            stubs=stubs3,
        ),
    }
