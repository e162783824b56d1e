/*
 * pyfmu_values: values through the per-instance value-reference tables, and the FMU state, for
 * the kneecosim loader (see pyfmu_core.c).
 */
#include "pyfmu_python.h"

#include <stdlib.h>
#include <string.h>

/* -- values -------------------------------------------------------------------------------- */
static int bad_vr(pf_instance *inst, const char *call, uint32_t vr, int want) {
    if (vr >= inst->n_vars) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: %s: no variable has value reference %u",
               inst->name, call, vr);
        return 1;
    }
    if (inst->types[vr] != want) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: %s: value reference %u is a variable of type %c, not %c (R: Real/Float64, "
               "I: Integer/Int32, B: Boolean, S: String)", inst->name, call, vr,
               inst->types[vr], want);
        return 1;
    }
    return 0;
}

static PyObject *read_var(pf_instance *inst, uint32_t vr) {
    if (inst->names[vr]) return P.PyObject_GetAttr((PyObject *)inst->slave, inst->names[vr]);
    return P.PyObject_CallObject((PyObject *)inst->getters[vr], NULL);
}

static int write_var(pf_instance *inst, const char *call, uint32_t vr, PyObject *value) {
    int rc;
    if (value == NULL) return -1;
    if (inst->names[vr]) {
        rc = P.PyObject_SetAttr((PyObject *)inst->slave, inst->names[vr], value);
    } else if (inst->setters[vr]) {
        PyObject *args = pf_pair(value, NULL), *r = P.PyObject_CallObject(inst->setters[vr], args);
        rc = r ? 0 : -1;
        P.Py_DecRef(r);
        P.Py_DecRef(args);
        value = NULL; /* consumed by the tuple */
    } else {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: %s: value reference %u cannot be set",
               inst->name, call, vr);
        rc = -2;
    }
    P.Py_DecRef(value);
    return rc;
}

#define PF_GETTER(fname, ctype, want, call, convert)                                          \
    int fname(pf_instance *inst, const uint32_t *vr, size_t n, ctype *out) {                 \
        int gil = P.PyGILState_Ensure(), status = PF_OK;                                     \
        for (size_t i = 0; i < n; i++) {                                                     \
            PyObject *v;                                                                     \
            if (bad_vr(inst, call, vr[i], want)) { status = PF_ERROR; break; }               \
            v = read_var(inst, vr[i]);                                                       \
            if (v == NULL) { status = pf_failed(inst, call); break; }                           \
            convert;                                                                         \
            P.Py_DecRef(v);                                                                  \
            if (P.PyErr_Occurred()) { status = pf_failed(inst, call); break; }                  \
        }                                                                                    \
        if (status == PF_OK && pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;               \
        P.PyGILState_Release(gil);                                                           \
        return status;                                                                       \
    }

#define PF_SETTER(fname, ctype, want, call, make)                                             \
    int fname(pf_instance *inst, const uint32_t *vr, size_t n, const ctype *in) {            \
        int gil = P.PyGILState_Ensure(), status = PF_OK;                                     \
        for (size_t i = 0; i < n; i++) {                                                     \
            int rc;                                                                          \
            if (bad_vr(inst, call, vr[i], want)) { status = PF_ERROR; break; }               \
            rc = write_var(inst, call, vr[i], make);                                         \
            if (rc == -1) { status = pf_failed(inst, call); break; }                            \
            if (rc == -2) { status = PF_ERROR; break; }                                      \
        }                                                                                    \
        if (status == PF_OK && pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;               \
        P.PyGILState_Release(gil);                                                           \
        return status;                                                                       \
    }

PF_GETTER(pf_get_real_vars, double, PF_REAL, "getReal", out[i] = P.PyFloat_AsDouble(v))

/* Reals; value reference n_vars is the FMI 3.0 independent variable (the last time reached). */
int pf_get_real(pf_instance *inst, const uint32_t *vr, size_t n, double *out) {
    for (size_t i = 0; i < n; i++)
        if (vr[i] == inst->n_vars) {
            int status = PF_OK;
            for (size_t j = 0; j < n && status == PF_OK; j++)
                status = vr[j] == inst->n_vars ? (out[j] = inst->time, PF_OK)
                                               : pf_get_real_vars(inst, vr + j, 1, out + j);
            return status;
        }
    return pf_get_real_vars(inst, vr, n, out);
}
PF_GETTER(pf_get_int, int32_t, PF_INTEGER, "getInteger", out[i] = (int32_t)P.PyLong_AsLong(v))
PF_GETTER(pf_get_bool, int, PF_BOOLEAN, "getBoolean", out[i] = P.PyObject_IsTrue(v) > 0)
PF_SETTER(pf_set_real, double, PF_REAL, "setReal", P.PyFloat_FromDouble(in[i]))
PF_SETTER(pf_set_int, int32_t, PF_INTEGER, "setInteger", P.PyLong_FromLong(in[i]))
PF_SETTER(pf_set_bool, int, PF_BOOLEAN, "setBoolean", P.PyBool_FromLong(in[i] != 0))
PF_SETTER(pf_set_string, char *const, PF_STRING, "setString",
          P.PyUnicode_FromString(in[i] ? in[i] : ""))

int pf_get_string(pf_instance *inst, const uint32_t *vr, size_t n, const char **out) {
    int gil = P.PyGILState_Ensure(), status = PF_OK;
    for (size_t i = 0; i < inst->n_held; i++) P.Py_DecRef((PyObject *)inst->held[i]);
    inst->n_held = 0;
    free(inst->held);
    inst->held = calloc(n + 1, sizeof(void *));
    for (size_t i = 0; i < n && status == PF_OK; i++) {
        PyObject *v, *s;
        if (bad_vr(inst, "getString", vr[i], PF_STRING)) { status = PF_ERROR; break; }
        v = read_var(inst, vr[i]);
        s = v ? P.PyObject_Str(v) : NULL;
        P.Py_DecRef(v);
        if (s == NULL) { status = pf_failed(inst, "getString"); break; }
        inst->held[inst->n_held++] = s;
        out[i] = P.PyUnicode_AsUTF8AndSize(s, NULL);
        if (out[i] == NULL) status = pf_failed(inst, "getString");
    }
    if (status == PF_OK && pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;
    P.PyGILState_Release(gil);
    return status;
}

/* -- FMU state ----------------------------------------------------------------------------- */
int pf_get_state(pf_instance *inst, void **state) {
    int gil = P.PyGILState_Ensure(), status = PF_OK;
    PyObject *m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_get_fmu_state");
    PyObject *r = m ? P.PyObject_CallObject(m, NULL) : NULL;
    P.Py_DecRef(m);
    if (r == NULL) {
        status = pf_failed(inst, "getFMUstate");
    } else {
        P.Py_DecRef((PyObject *)*state); /* FMI: a non-NULL state is overwritten */
        *state = r;
        if (pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;
    }
    P.PyGILState_Release(gil);
    return status;
}

int pf_set_state(pf_instance *inst, void *state) {
    int gil = P.PyGILState_Ensure();
    PyObject *args;
    if (state == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: setFMUstate: NULL state", inst->name);
        P.PyGILState_Release(gil);
        return PF_ERROR;
    }
    P.Py_IncRef((PyObject *)state);
    args = pf_pair((PyObject *)state, NULL); /* built while holding the GIL */
    P.PyGILState_Release(gil);
    return pf_call_method(inst, "_set_fmu_state", "setFMUstate", args);
}

int pf_free_state(pf_instance *inst, void **state) {
    int gil = P.PyGILState_Ensure();
    if (inst->serialized_of == *state) {
        P.Py_DecRef((PyObject *)inst->serialized);
        inst->serialized = inst->serialized_of = NULL;
    }
    P.Py_DecRef((PyObject *)*state);
    *state = NULL;
    P.PyGILState_Release(gil);
    return PF_OK;
}

/* The bytes of a state (cached for the size-then-serialize pair of calls); GIL held. */
static PyObject *state_bytes(pf_instance *inst, void *state) {
    PyObject *m, *r, *args;
    if (inst->serialized_of == state && inst->serialized) return inst->serialized;
    m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_fmu_state_to_bytes");
    P.Py_IncRef((PyObject *)state);
    args = pf_pair((PyObject *)state, NULL);
    r = m ? P.PyObject_CallObject(m, args) : NULL;
    P.Py_DecRef(args);
    P.Py_DecRef(m);
    if (r == NULL) return NULL;
    P.Py_DecRef((PyObject *)inst->serialized);
    inst->serialized = r;
    inst->serialized_of = state;
    return r;
}

int pf_serialized_size(pf_instance *inst, void *state, size_t *size) {
    int gil = P.PyGILState_Ensure(), status = PF_OK;
    PyObject *b = state_bytes(inst, state);
    char *data;
    Py_ssize_t len = 0;
    if (b == NULL || P.PyBytes_AsStringAndSize(b, &data, &len) != 0)
        status = pf_failed(inst, "serializedFMUstateSize");
    *size = (size_t)len;
    P.PyGILState_Release(gil);
    return status;
}

int pf_serialize(pf_instance *inst, void *state, char *bytes, size_t size) {
    int gil = P.PyGILState_Ensure(), status = PF_OK;
    PyObject *b = state_bytes(inst, state);
    char *data;
    Py_ssize_t len = 0;
    if (b == NULL || P.PyBytes_AsStringAndSize(b, &data, &len) != 0) {
        status = pf_failed(inst, "serializeFMUstate");
    } else if ((size_t)len > size) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: serializeFMUstate: buffer of %zu bytes, the state needs %zd", inst->name,
               size, len);
        status = PF_ERROR;
    } else {
        memcpy(bytes, data, (size_t)len);
    }
    P.PyGILState_Release(gil);
    return status;
}

int pf_deserialize(pf_instance *inst, const char *bytes, size_t size, void **state) {
    int gil = P.PyGILState_Ensure(), status = PF_OK;
    PyObject *m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_fmu_state_from_bytes");
    PyObject *args = pf_pair(P.PyBytes_FromStringAndSize(bytes, (Py_ssize_t)size), NULL);
    PyObject *r = m ? P.PyObject_CallObject(m, args) : NULL;
    P.Py_DecRef(args);
    P.Py_DecRef(m);
    if (r == NULL) {
        status = pf_failed(inst, "deSerializeFMUstate");
    } else {
        P.Py_DecRef((PyObject *)*state);
        *state = r;
    }
    P.PyGILState_Release(gil);
    return status;
}
