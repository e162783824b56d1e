/*
 * pyfmu_values: values through the per-instance value-reference tables, and the FMU state, for
 * the kneecosim loader (see pyfmu_core.c).
 */
#include "pyfmu_python.h"

#include <stdlib.h>
#include <string.h>

/* -- values -------------------------------------------------------------------------------- */
static int bad_vr(pf_instance *inst, const char *call, uint32_t vr, int want) {
    if (inst->call != NULL) call = inst->call; /* the FMI function's own name */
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
        int gil = pf_enter(inst), status = PF_OK;                                     \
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
        pf_leave(inst, gil);                                                           \
        return status;                                                                       \
    }

#define PF_SETTER(fname, ctype, want, call, make)                                             \
    int fname(pf_instance *inst, const uint32_t *vr, size_t n, const ctype *in) {            \
        int gil = pf_enter(inst), status = PF_OK;                                     \
        for (size_t i = 0; i < n; i++) {                                                     \
            int rc;                                                                          \
            if (bad_vr(inst, call, vr[i], want)) { status = PF_ERROR; break; }               \
            if (!pf_may_set(inst, call, vr[i])) { status = PF_ERROR; break; }                \
            rc = write_var(inst, call, vr[i], make);                                         \
            if (rc == -1) { status = pf_failed(inst, call); break; }                            \
            if (rc == -2) { status = PF_ERROR; break; }                                      \
        }                                                                                    \
        if (status == PF_OK && pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;               \
        pf_leave(inst, gil);                                                           \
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
    int gil = pf_enter(inst), status = PF_OK;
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
    pf_leave(inst, gil);
    return status;
}

/* -- FMU state -----------------------------------------------------------------------------
 * A state is a small struct of our own around the slave's state object, with its serialised
 * bytes once asked for. Getting a state into a slot the host already holds updates that struct
 * in place and drops its bytes, so the bytes always belong to the state in the slot, however
 * the host reuses slots (and whatever addresses Python reuses). */
#define STATE_MAGIC 0x4b435053u /* "KCPS" */

typedef struct {
    unsigned magic;
    PyObject *object; /* what slave._get_fmu_state returned */
    PyObject *bytes;  /* slave._fmu_state_to_bytes(object), or NULL until asked for */
} pf_state;

/* The host's state pointer as ours, or NULL (logged) if it is not one. */
static pf_state *as_state(pf_instance *inst, const char *call, void *state) {
    pf_state *s = (pf_state *)state;
    if (s == NULL || s->magic != STATE_MAGIC || s->object == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: %s: %s", inst->name, call,
               s == NULL ? "the state is NULL" : "not a state of this FMU (freed already?)");
        return NULL;
    }
    return s;
}

/* Put object (a new reference, consumed) into the slot: a new state, or the slot's own. */
static int store_state(pf_instance *inst, const char *call, void **slot, PyObject *object) {
    pf_state *s = (pf_state *)*slot;
    if (s != NULL && as_state(inst, call, s) == NULL) return P.Py_DecRef(object), PF_ERROR;
    if (s == NULL && (s = calloc(1, sizeof *s)) == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: %s: out of memory", inst->name, call);
        P.Py_DecRef(object);
        return PF_ERROR;
    }
    P.Py_DecRef(s->object);
    P.Py_DecRef(s->bytes);
    s->magic = STATE_MAGIC;
    s->object = object;
    s->bytes = NULL;
    *slot = s;
    return PF_OK;
}

int pf_get_state(pf_instance *inst, void **state) {
    int gil, status = PF_OK;
    PyObject *m, *r;
    if (state == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: getFMUstate: no slot given", inst->name);
        return PF_ERROR;
    }
    gil = pf_enter(inst);
    m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_get_fmu_state");
    r = m ? P.PyObject_CallObject(m, NULL) : NULL;
    P.Py_DecRef(m);
    if (r == NULL) {
        status = pf_failed(inst, "getFMUstate");
    } else {
        status = store_state(inst, "getFMUstate", state, r);
        if (status == PF_OK && pf_drain_log(inst) >= PF_ERROR) status = PF_ERROR;
    }
    pf_leave(inst, gil);
    return status;
}

int pf_set_state(pf_instance *inst, void *state) {
    int gil = pf_enter(inst);
    pf_state *s = as_state(inst, "setFMUstate", state);
    PyObject *args = NULL;
    if (s != NULL) {
        P.Py_IncRef(s->object);
        args = pf_pair(s->object, NULL); /* built while holding the GIL */
    }
    pf_leave(inst, gil);
    if (args == NULL) return PF_ERROR;
    return pf_call_method(inst, "_set_fmu_state", "setFMUstate", args);
}

/* FMI 2.0 section 2.1.8 / FMI 3.0: freeing a NULL state (or a NULL slot) is ignored. */
int pf_free_state(pf_instance *inst, void **state) {
    pf_state *s;
    int gil;
    if (state == NULL || *state == NULL) return PF_OK;
    gil = pf_enter(inst);
    s = as_state(inst, "freeFMUstate", *state);
    if (s != NULL) {
        P.Py_DecRef(s->object);
        P.Py_DecRef(s->bytes);
        s->magic = 0;
        free(s);
        *state = NULL;
    }
    pf_leave(inst, gil);
    return s != NULL ? PF_OK : PF_ERROR;
}

/* The bytes of a state, made once per state (GIL held); NULL after logging why not. */
static PyObject *state_bytes(pf_instance *inst, const char *call, void *state) {
    pf_state *s = as_state(inst, call, state);
    PyObject *m, *args;
    if (s == NULL) return NULL;
    if (s->bytes != NULL) return s->bytes;
    m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_fmu_state_to_bytes");
    P.Py_IncRef(s->object);
    args = pf_pair(s->object, NULL);
    s->bytes = m ? P.PyObject_CallObject(m, args) : NULL;
    P.Py_DecRef(args);
    P.Py_DecRef(m);
    if (s->bytes == NULL) pf_failed(inst, call);
    return s->bytes;
}

static int bytes_of(pf_instance *inst, const char *call, void *state, char **data, size_t *n) {
    PyObject *b = state_bytes(inst, call, state);
    Py_ssize_t len = 0;
    if (b == NULL) return PF_ERROR;
    if (P.PyBytes_AsStringAndSize(b, data, &len) != 0) return pf_failed(inst, call);
    *n = (size_t)len;
    return PF_OK;
}

int pf_serialized_size(pf_instance *inst, void *state, size_t *size) {
    int gil = pf_enter(inst), status;
    char *data;
    size_t n = 0;
    status = bytes_of(inst, "serializedFMUstateSize", state, &data, &n);
    if (size != NULL) *size = n;
    pf_leave(inst, gil);
    return status;
}

int pf_serialize(pf_instance *inst, void *state, char *bytes, size_t size) {
    int gil = pf_enter(inst), status;
    char *data;
    size_t n = 0;
    status = bytes_of(inst, "serializeFMUstate", state, &data, &n);
    if (status == PF_OK && n > size) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: serializeFMUstate: buffer of %zu bytes, the state needs %zu", inst->name,
               size, n);
        status = PF_ERROR;
    } else if (status == PF_OK) {
        memcpy(bytes, data, n);
    }
    pf_leave(inst, gil);
    return status;
}

int pf_deserialize(pf_instance *inst, const char *bytes, size_t size, void **state) {
    int gil = pf_enter(inst), status;
    PyObject *m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_fmu_state_from_bytes");
    PyObject *args = pf_pair(P.PyBytes_FromStringAndSize(bytes, (Py_ssize_t)size), NULL);
    PyObject *r = m ? P.PyObject_CallObject(m, args) : NULL;
    P.Py_DecRef(args);
    P.Py_DecRef(m);
    if (state == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: deSerializeFMUstate: no slot given",
               inst->name);
        P.Py_DecRef(r);
        status = PF_ERROR;
    } else if (r == NULL) {
        status = pf_failed(inst, "deSerializeFMUstate");
    } else {
        status = store_state(inst, "deSerializeFMUstate", state, r);
    }
    pf_leave(inst, gil);
    return status;
}
