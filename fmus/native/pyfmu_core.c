/*
 * pyfmu_core: load Python into any FMI host and drive a pythonfmu slave object.
 *
 * How Python is found (resources/kneecosim_loader.txt, written by `kneecosim build`):
 *   library=  the libpython of the Python that built the FMU   (override: KNEECOSIM_LIBPYTHON)
 *   home=     its prefix (standard library under lib/pythonX.Y) (override: KNEECOSIM_PYTHONHOME)
 *   path=     its site directories, one line each             (override: KNEECOSIM_PYTHONPATH,
 *             ':'-separated)
 *   version=, token=, module=, class=: Python X.Y, the instantiation token (GUID), the entry
 *             module in resources/ and the slave class in it.
 *
 * The loader is not linked against libpython. It calls the C API through function pointers:
 *  - if the process already runs an initialised interpreter (fmpy, our master, libcosimpy), its
 *    symbols are found in the process (RTLD_DEFAULT) and that interpreter is reused;
 *  - otherwise it dlopens the library with RTLD_GLOBAL itself (no LD_PRELOAD), starts it with
 *    Py_InitializeEx(0) (no signal handlers), adds the site directories and releases the GIL.
 * It never finalizes an interpreter: Python stays until the process exits (finalizing at the
 * host's dlclose or exit is what crashed pythonfmu 0.7's wrapper). Every call takes the GIL with
 * PyGILState_Ensure, which is nearly free when the caller already holds it (a Python host
 * calling through ctypes.PyDLL).
 *
 * Values move through per-instance value-reference tables: a kneecosim BlockAdapter's variable
 * with value reference vr is the attribute names[vr] of the slave, read and written directly; a
 * plain pythonfmu slave goes through each variable's own getter/setter. Messages the slave
 * logs (its log_queue) go to the logger of the instance that logged them.
 *
 * Files: pyfmu_python.c (C API table, the record, starting Python), pyfmu_core.c (logging,
 * instances, life cycle), pyfmu_values.c (values and FMU state); pyfmu_fmi2.c / pyfmu_fmi3.c
 * hold the FMI entry points.
 */
#define _GNU_SOURCE
#include "pyfmu_python.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static pthread_mutex_t boot_lock = PTHREAD_MUTEX_INITIALIZER;
static int python_ready;

/* -- logging ------------------------------------------------------------------------------- */
struct pf_message {
    int status;
    char *category, *text;
};

/* Pass one message to the host now, or queue it while the GIL is held for this instance. */
static void emit(pf_instance *inst, int status, const char *category, const char *text) {
    pf_message *m;
    if (inst->log == NULL) return;
    if (inst->gil_depth == 0) {
        inst->log(inst, status, category, text);
        return;
    }
    if (inst->n_pending == inst->cap_pending) {
        size_t cap = inst->cap_pending ? 2 * inst->cap_pending : 8;
        pf_message *grown = realloc(inst->pending, cap * sizeof *grown);
        if (grown == NULL) return; /* out of memory: the message is lost, the call goes on */
        inst->pending = grown;
        inst->cap_pending = cap;
    }
    m = &inst->pending[inst->n_pending];
    m->status = status;
    m->category = strdup(category);
    m->text = strdup(text);
    if (m->category == NULL || m->text == NULL) {
        free(m->category);
        free(m->text);
        return;
    }
    inst->n_pending++;
}

static void flush_log(pf_instance *inst) {
    for (size_t i = 0; i < inst->n_pending; i++) {
        pf_message *m = &inst->pending[i];
        if (inst->log) inst->log(inst, m->status, m->category, m->text);
        free(m->category);
        free(m->text);
    }
    inst->n_pending = 0;
}

int pf_enter(pf_instance *inst) {
    inst->gil_depth++;
    return P.PyGILState_Ensure();
}

void pf_leave(pf_instance *inst, int gil) {
    P.PyGILState_Release(gil);
    if (--inst->gil_depth == 0) flush_log(inst);
}

void pf_log(pf_instance *inst, int status, const char *category, const char *fmt, ...) {
    char buf[4096];
    va_list ap;
    if (inst == NULL || inst->log == NULL) return;
    if (status == PF_OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    emit(inst, status, category ? category : "", buf);
}

/* -- the state machine --------------------------------------------------------------------- */
static const char *state_name(const pf_instance *inst, int state) {
    for (int i = 0; i < PF_N_STATES; i++)
        if (state == 1 << i) return inst->state_names[i];
    return "?";
}

int pf_allowed(pf_instance *inst, int mask, const char *call) {
    char allowed[256] = "";
    size_t k = 0;
    inst->call = call;
    if (inst->state & mask) return 1;
    for (int i = 0; i < PF_N_STATES; i++)
        if (mask & (1 << i))
            k += snprintf(allowed + k, k < sizeof allowed ? sizeof allowed - k : 0, "%s%s",
                          k ? ", " : "", inst->state_names[i]);
    pf_log(inst, PF_ERROR, "logStatusError",
           "%s: %s is not allowed in state %s (only in %s)", inst->name, call,
           state_name(inst, inst->state), mask ? allowed : "no state of this FMU");
    return 0;
}

int pf_may_set(pf_instance *inst, const char *call, uint32_t vr) {
    const char *why = NULL;
    char causality = inst->causality[vr], variability = inst->variability[vr];
    if (causality == 'o') why = "is an output";
    else if (causality == 'c') why = "is a calculated parameter";
    else if (causality == 'x') why = "is the independent variable";
    else if (variability == 'k') why = "is a constant";
    else if (inst->state & (PF_STEPPING | PF_TERMINATED)) {
        if (variability == 'f') why = "is a fixed parameter: it cannot change after initialization";
        else if (causality == 'l') why = "is a local variable: it cannot be set after initialization";
    }
    if (why == NULL) return 1;
    pf_log(inst, PF_ERROR, "logStatusError", "%s: %s: value reference %u (%s) %s; not set",
           inst->name, inst->call ? inst->call : call, vr, inst->var_names[vr], why);
    return 0;
}

static int category_enabled(pf_instance *inst, const char *category) {
    if (!inst->logging_on) return 0;
    if (inst->categories == NULL) return 1;
    for (size_t i = 0; i < inst->n_categories; i++)
        if (strcmp(inst->categories[i], category) == 0) return 1;
    return 0;
}

void pf_set_debug_logging(pf_instance *inst, int on, size_t n, const char *const *categories) {
    for (size_t i = 0; i < inst->n_categories; i++) free(inst->categories[i]);
    free(inst->categories);
    inst->categories = NULL;
    inst->n_categories = 0;
    inst->logging_on = on;
    if (on && n > 0 && categories != NULL) {
        inst->categories = calloc(n, sizeof(char *));
        for (size_t i = 0; inst->categories && i < n; i++) {
            char *copy = strdup(categories[i] ? categories[i] : "");
            if (copy != NULL) inst->categories[inst->n_categories++] = copy;
        }
    }
}

/* Forward and empty the slave's log_queue (pythonfmu LogMsg objects); worst status logged. */
int pf_drain_log(pf_instance *inst) {
    int worst = PF_OK;
    Py_ssize_t n;
    if (inst->log_queue == NULL) return PF_OK;
    n = P.PyList_Size((PyObject *)inst->log_queue);
    if (n <= 0) {
        if (n < 0) P.PyErr_Clear();
        return PF_OK;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *msg = P.PyList_GetItem((PyObject *)inst->log_queue, i); /* borrowed */
        PyObject *status = P.PyObject_GetAttrString(msg, "status");
        PyObject *category = P.PyObject_GetAttrString(msg, "category");
        PyObject *text = P.PyObject_GetAttrString(msg, "msg");
        PyObject *str = text ? P.PyObject_Str(text) : NULL;
        long s = status ? P.PyLong_AsLong(status) : PF_ERROR;
        const char *cat = (category && category != P.none) ? pf_utf8(category) : "";
        if (P.PyErr_Occurred()) P.PyErr_Clear();
        if (s < PF_OK || s > PF_FATAL) s = PF_ERROR;
        if (s > worst) worst = (int)s;
        if (s > PF_OK || category_enabled(inst, cat))
            emit(inst, (int)s, cat, str ? pf_utf8(str) : "?");
        P.Py_DecRef(status);
        P.Py_DecRef(category);
        P.Py_DecRef(text);
        P.Py_DecRef(str);
    }
    if (P.PyList_SetSlice((PyObject *)inst->log_queue, 0, n, NULL) != 0) P.PyErr_Clear();
    return worst;
}

/* A call failed with a Python exception: log it and return PF_ERROR. */
int pf_failed(pf_instance *inst, const char *call) {
    char text[2048];
    pf_exception_text(text, sizeof text);
    pf_drain_log(inst);
    pf_log(inst, PF_ERROR, "logStatusError", "%s: %s raised %s", inst->name, call, text);
    return PF_ERROR;
}

/* -- instances ----------------------------------------------------------------------------- */
static void release_tables(pf_instance *inst) {
    for (size_t i = 0; i < inst->n_vars; i++) {
        if (inst->names) P.Py_DecRef((PyObject *)inst->names[i]);
        if (inst->getters) P.Py_DecRef((PyObject *)inst->getters[i]);
        if (inst->setters) P.Py_DecRef((PyObject *)inst->setters[i]);
        if (inst->var_names) free(inst->var_names[i]);
    }
    free(inst->names);
    free(inst->getters);
    free(inst->setters);
    free(inst->var_names);
    free(inst->types);
    free(inst->settable);
    free(inst->causality);
    free(inst->variability);
    inst->names = inst->getters = inst->setters = NULL;
    inst->var_names = NULL;
    inst->types = inst->settable = inst->causality = inst->variability = NULL;
    inst->n_vars = 0;
}

/* The first letter of an enum member's name (pythonfmu Fmi2Causality / Fmi2Variability). */
static char enum_letter(PyObject *var, const char *attr, char none) {
    PyObject *e = pf_attr(var, attr), *name = (e && e != P.none) ? pf_attr(e, "name") : NULL;
    const char *text = name ? pf_utf8(name) : NULL;
    char letter = none;
    if (text != NULL && strcmp(text, "?") != 0) {
        if (!strcmp(text, "calculatedParameter")) letter = 'c';
        else if (!strcmp(text, "independent")) letter = 'x';
        else if (!strcmp(text, "constant")) letter = 'k';
        else letter = text[0]; /* parameter input output local / fixed tunable discrete continuous */
    }
    P.Py_DecRef(e);
    P.Py_DecRef(name);
    return letter;
}

/* One variable's row of the tables (i: its value reference); -1 after logging why not. */
static int table_row(pf_instance *inst, PyObject *var, Py_ssize_t i, int direct) {
    PyObject *cls = pf_attr(var, "__class__"), *vr = pf_attr(var, "value_reference");
    PyObject *cname = cls ? pf_attr(cls, "__name__") : NULL;
    PyObject *name = pf_attr(var, "name"), *setter = pf_attr(var, "setter");
    const char *type = cname ? pf_utf8(cname) : "?", *vname = name ? pf_utf8(name) : "?";
    long ref = vr ? P.PyLong_AsLong(vr) : -1;
    int rc = 0;
    if (P.PyErr_Occurred()) P.PyErr_Clear();
    inst->var_names[i] = strdup(vname);
    if (inst->var_names[i] == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: out of memory", inst->name);
        rc = -1;
    } else if (ref != i) { /* the tables index by value reference: a gap would misroute values */
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: variable '%s' has value reference %ld, expected %ld (value references must "
               "be 0, 1, 2, ... in declaration order)", inst->name, vname, ref, (long)i);
        rc = -1;
    } else {
        inst->types[i] = !strcmp(type, "Real")      ? PF_REAL
                         : !strcmp(type, "Integer") ? PF_INTEGER
                         : !strcmp(type, "Boolean") ? PF_BOOLEAN
                         : !strcmp(type, "String")  ? PF_STRING
                                                    : '?';
        inst->causality[i] = enum_letter(var, "causality", 'l');
        inst->variability[i] = enum_letter(var, "variability", 'c');
        inst->settable[i] = setter != NULL && setter != P.none;
        if (direct && strchr(vname, '.') == NULL) {
            inst->names[i] = P.PyUnicode_InternFromString(vname);
        } else {
            inst->getters[i] = pf_attr(var, "getter");
            if (inst->settable[i]) {
                inst->setters[i] = setter;
                P.Py_IncRef(setter);
            }
        }
    }
    P.Py_DecRef(cls);
    P.Py_DecRef(cname);
    P.Py_DecRef(vr);
    P.Py_DecRef(name);
    P.Py_DecRef(setter);
    return rc;
}

/* Value-reference tables from slave.vars (pythonfmu: vr -> ScalarVariable); -1 if not made. */
static int build_tables(pf_instance *inst) {
    PyObject *slave = (PyObject *)inst->slave, *vars, *values_m, *values, *list;
    PyObject *declared = pf_attr(slave, "VARIABLES"); /* a kneecosim BlockAdapter */
    int direct = declared != NULL, rc = 0;
    Py_ssize_t n;
    size_t size;
    P.Py_DecRef(declared);
    if ((vars = P.PyObject_GetAttrString(slave, "vars")) == NULL)
        return pf_failed(inst, "reading slave.vars"), -1;
    values_m = P.PyObject_GetAttrString(vars, "values");
    P.Py_DecRef(vars);
    values = values_m ? P.PyObject_CallObject(values_m, NULL) : NULL;
    P.Py_DecRef(values_m);
    list = values ? P.PySequence_List(values) : NULL;
    P.Py_DecRef(values);
    if (list == NULL) return pf_failed(inst, "reading the slave's variables"), -1;
    n = P.PyList_Size(list);
    size = (size_t)n + 1;
    inst->types = calloc(size, 1);
    inst->settable = calloc(size, 1);
    inst->causality = calloc(size, 1);
    inst->variability = calloc(size, 1);
    inst->var_names = calloc(size, sizeof(char *));
    inst->names = calloc(size, sizeof(void *));
    inst->getters = calloc(size, sizeof(void *));
    inst->setters = calloc(size, sizeof(void *));
    if (!inst->types || !inst->settable || !inst->causality || !inst->variability ||
        !inst->var_names || !inst->names || !inst->getters || !inst->setters) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: out of memory for %zd variables",
               inst->name, n);
        rc = -1;
    }
    inst->n_vars = (size_t)n;
    for (Py_ssize_t i = 0; rc == 0 && i < n; i++)
        rc = table_row(inst, P.PyList_GetItem(list, i), i, direct);
    P.Py_DecRef(list);
    return rc;
}

static int create_slave(pf_instance *inst) {
    PyObject *args = P.PyTuple_New(0), *queue_m;
    inst->slave = P.PyObject_Call((PyObject *)inst->cls, args, (PyObject *)inst->kwargs);
    P.Py_DecRef(args);
    if (inst->slave == NULL) return pf_failed(inst, "creating the slave object"), -1;
    queue_m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_get_log_queue");
    inst->log_queue = queue_m ? P.PyObject_CallObject(queue_m, NULL) : NULL;
    P.Py_DecRef(queue_m);
    inst->do_step = P.PyObject_GetAttrString((PyObject *)inst->slave, "do_step");
    if (inst->log_queue == NULL || inst->do_step == NULL)
        return pf_failed(inst, "reading the slave's log queue and do_step"), -1;
    if (build_tables(inst) != 0) return -1;
    pf_drain_log(inst);
    return 0;
}

static void release_slave(pf_instance *inst) {
    release_tables(inst);
    for (size_t i = 0; i < inst->n_held; i++) P.Py_DecRef((PyObject *)inst->held[i]);
    free(inst->held);
    inst->held = NULL;
    inst->n_held = 0;
    P.Py_DecRef((PyObject *)inst->log_queue);
    P.Py_DecRef((PyObject *)inst->do_step);
    P.Py_DecRef((PyObject *)inst->slave);
    inst->log_queue = inst->do_step = inst->slave = NULL;
}

static int import_class(pf_instance *inst, const pf_config *cfg, const char *resources) {
    PyObject *sys = P.PyImport_ImportModule("sys"), *path, *res, *module;
    if (sys == NULL) return pf_failed(inst, "import sys"), -1;
    path = P.PyObject_GetAttrString(sys, "path");
    P.Py_DecRef(sys);
    res = P.PyUnicode_DecodeFSDefault(resources);
    if (path == NULL || res == NULL) return pf_failed(inst, "reading sys.path"), -1;
    if (P.PySequence_Contains(path, res) == 0) P.PyList_Insert(path, 0, res);
    P.Py_DecRef(path);
    module = P.PyImport_ImportModule(cfg->module);
    if (module == NULL) {
        char text[2048];
        pf_exception_text(text, sizeof text);
        if (pf_host_interpreter) /* the host's own Python: the KNEECOSIM_* settings do not apply */
            pf_log(inst, PF_ERROR, "logStatusError",
                   "%s: cannot import the FMU's Python code (%s) in the host's own Python %s: "
                   "%s; install what is missing in the Python that runs this host "
                   "(KNEECOSIM_LIBPYTHON, KNEECOSIM_PYTHONHOME and KNEECOSIM_PYTHONPATH apply "
                   "only to hosts that are not Python)",
                   inst->name, cfg->module, P.Py_GetVersion(), text);
        else
            pf_log(inst, PF_ERROR, "logStatusError",
                   "%s: cannot import the FMU's Python code (%s) with %s: %s; install what is "
                   "missing in that Python, or " PF_SETTINGS " to a Python that has it",
                   inst->name, cfg->module, P.Py_GetVersion(), text);
        P.Py_DecRef(res);
        return -1;
    }
    inst->cls = P.PyObject_GetAttrString(module, cfg->cls);
    P.Py_DecRef(module);
    if (inst->cls == NULL) return P.Py_DecRef(res), pf_failed(inst, "finding the slave class"), -1;
    inst->kwargs = P.PyDict_New();
    P.PyDict_SetItemString((PyObject *)inst->kwargs, "resources", res);
    P.Py_DecRef(res);
    return 0;
}

int pf_instantiate(pf_instance *inst, const char *token, const char *resources, int visible) {
    pf_config cfg;
    int gil, rc = -1;
    PyObject *name, *vis;
    if (pf_read_config(inst, resources, &cfg) != 0) return -1;
    if (token == NULL || strcmp(token, cfg.token) != 0) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: instantiate refused: GUID/instantiationToken '%s' is not this FMU's '%s' "
               "(from another build of the FMU?)", inst->name, token ? token : "(null)",
               cfg.token);
        pf_free_config(&cfg);
        return -1;
    }
    pthread_mutex_lock(&boot_lock);
    if (!python_ready) python_ready = pf_start_python(inst, &cfg) == 0;
    pthread_mutex_unlock(&boot_lock);
    if (!python_ready) return pf_free_config(&cfg), -1;
    gil = pf_enter(inst);
    if (import_class(inst, &cfg, resources) == 0) {
        name = P.PyUnicode_FromString(inst->name);
        if (name == NULL) {
            P.PyErr_Clear();
            name = P.PyUnicode_DecodeFSDefault(inst->name);
        }
        vis = P.PyBool_FromLong(visible);
        P.PyDict_SetItemString((PyObject *)inst->kwargs, "instance_name", name);
        P.PyDict_SetItemString((PyObject *)inst->kwargs, "visible", vis);
        P.Py_DecRef(name);
        P.Py_DecRef(vis);
        rc = create_slave(inst);
    }
    if (rc != 0) {
        release_slave(inst);
        P.Py_DecRef((PyObject *)inst->cls);
        P.Py_DecRef((PyObject *)inst->kwargs);
        inst->cls = inst->kwargs = NULL;
    }
    pf_leave(inst, gil);
    pf_free_config(&cfg);
    inst->state = PF_INSTANTIATED;
    return rc;
}

void pf_free(pf_instance *inst) {
    if (python_ready && (inst->slave || inst->cls)) {
        int gil = pf_enter(inst);
        pf_drain_log(inst);
        release_slave(inst);
        P.Py_DecRef((PyObject *)inst->cls);
        P.Py_DecRef((PyObject *)inst->kwargs);
        pf_leave(inst, gil);
    }
    flush_log(inst);
    free(inst->pending);
    pf_set_debug_logging(inst, 0, 0, NULL);
    free(inst->name);
    free(inst);
}

/* A new slave object in place of the old one. If creating it fails the instance has no slave:
 * it is in state PF_FAILED, where only another reset or freeing it is allowed. */
int pf_reset(pf_instance *inst) {
    int gil = pf_enter(inst), rc;
    release_slave(inst);
    rc = create_slave(inst) == 0 ? PF_OK : PF_ERROR;
    if (rc != PF_OK) {
        release_slave(inst);
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: reset failed: the instance has no model now; reset again or free it",
               inst->name);
    }
    inst->state = rc == PF_OK ? PF_INSTANTIATED : PF_FAILED;
    inst->time = 0.0;
    pf_leave(inst, gil);
    return rc;
}

/* Call slave.<method>(*args) (args: a new tuple or NULL, consumed); the result is dropped. */
int pf_call_method(pf_instance *inst, const char *method, const char *call, PyObject *args) {
    int gil = pf_enter(inst), status;
    PyObject *m = P.PyObject_GetAttrString((PyObject *)inst->slave, method), *r = NULL;
    if (m != NULL) r = P.PyObject_CallObject(m, args);
    P.Py_DecRef(m);
    P.Py_DecRef(args);
    if (r == NULL) {
        status = pf_failed(inst, call);
    } else {
        P.Py_DecRef(r);
        status = pf_drain_log(inst) >= PF_ERROR ? PF_ERROR : PF_OK;
    }
    pf_leave(inst, gil);
    return status;
}

/* -- calls --------------------------------------------------------------------------------- */
int pf_setup(pf_instance *inst, double start, double stop, double tolerance) {
    int gil = pf_enter(inst);
    PyObject *args = P.PyTuple_New(3);
    P.PyTuple_SetItem(args, 0, P.PyFloat_FromDouble(start));
    if (stop >= 0) P.PyTuple_SetItem(args, 1, P.PyFloat_FromDouble(stop));
    else P.Py_IncRef(P.none), P.PyTuple_SetItem(args, 1, P.none);
    if (tolerance >= 0) P.PyTuple_SetItem(args, 2, P.PyFloat_FromDouble(tolerance));
    else P.Py_IncRef(P.none), P.PyTuple_SetItem(args, 2, P.none);
    pf_leave(inst, gil);
    inst->time = start;
    return pf_call_method(inst, "setup_experiment", "setupExperiment", args);
}

/* The transitions do not wait for the result: a failed call leaves the slave to refuse what
 * follows with the first cause (BlockAdapter keeps it), as the native twins do. */
int pf_enter_init(pf_instance *inst) {
    inst->state = PF_INITIALIZATION;
    return pf_call_method(inst, "enter_initialization_mode", "enterInitializationMode", NULL);
}

int pf_exit_init(pf_instance *inst) {
    inst->state = PF_STEPPING;
    return pf_call_method(inst, "exit_initialization_mode", "exitInitializationMode", NULL);
}

int pf_terminate(pf_instance *inst) {
    inst->state = PF_TERMINATED;
    return pf_call_method(inst, "terminate", "terminate", NULL);
}

/* slave.do_step(t, h): by vectorcall where the library has it (no argument tuple). */
static PyObject *call_do_step(pf_instance *inst, double t, double h) {
    PyObject *r, *args;
    if (P.PyObject_Vectorcall != NULL) {
        /* argv[0] free for the bound method's self (PY_VECTORCALL_ARGUMENTS_OFFSET): no copy */
        PyObject *argv[3] = {NULL, P.PyFloat_FromDouble(t), P.PyFloat_FromDouble(h)};
        const size_t nargsf = 2 | ((size_t)1 << (8 * sizeof(size_t) - 1));
        r = argv[1] && argv[2]
                ? P.PyObject_Vectorcall((PyObject *)inst->do_step, argv + 1, nargsf, NULL)
                : NULL;
        P.Py_DecRef(argv[1]);
        P.Py_DecRef(argv[2]);
        return r;
    }
    args = pf_pair(P.PyFloat_FromDouble(t), P.PyFloat_FromDouble(h));
    r = P.PyObject_CallObject((PyObject *)inst->do_step, args);
    P.Py_DecRef(args);
    return r;
}

int pf_do_step(pf_instance *inst, double t, double h) {
    int gil = pf_enter(inst), status, worst;
    PyObject *r = call_do_step(inst, t, h);
    if (r == NULL) {
        status = pf_failed(inst, "doStep");
    } else {
        int ok = P.PyObject_IsTrue(r);
        P.Py_DecRef(r);
        worst = pf_drain_log(inst);
        if (ok > 0) {
            status = worst >= PF_ERROR ? PF_ERROR : PF_OK;
            inst->time = t + h;
        } else {
            /* Refused: an error when the slave said why (logged Error), else Discard. */
            status = worst >= PF_ERROR ? PF_ERROR : PF_DISCARD;
            if (ok < 0) P.PyErr_Clear();
            if (worst < PF_ERROR)
                pf_log(inst, PF_DISCARD, "logStatusDiscard",
                       "%s: doStep at t=%.6g s (step %.6g s) was refused by the model", inst->name,
                       t, h);
        }
    }
    pf_leave(inst, gil);
    return status;
}

