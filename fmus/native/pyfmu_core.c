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
 */
#define _GNU_SOURCE
#include "pyfmu_core.h"

#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <wchar.h>

typedef struct _object PyObject;
typedef ssize_t Py_ssize_t;

/* The C API functions the loader calls (all part of CPython's stable ABI, 3.10+). */
#define PF_PYTHON_API(X)                                                                   \
    X(int, Py_IsInitialized, (void))                                                       \
    X(void, Py_InitializeEx, (int))                                                        \
    X(const char *, Py_GetVersion, (void))                                                 \
    X(void *, PyEval_SaveThread, (void))                                                   \
    X(int, PyGILState_Ensure, (void))                                                      \
    X(void, PyGILState_Release, (int))                                                     \
    X(PyObject *, PyImport_ImportModule, (const char *))                                   \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                      \
    X(PyObject *, PyObject_GetAttr, (PyObject *, PyObject *))                              \
    X(int, PyObject_SetAttr, (PyObject *, PyObject *, PyObject *))                         \
    X(PyObject *, PyObject_Call, (PyObject *, PyObject *, PyObject *))                     \
    X(PyObject *, PyObject_CallObject, (PyObject *, PyObject *))                           \
    X(PyObject *, PyObject_Str, (PyObject *))                                              \
    X(int, PyObject_IsTrue, (PyObject *))                                                  \
    X(PyObject *, PyFloat_FromDouble, (double))                                            \
    X(double, PyFloat_AsDouble, (PyObject *))                                              \
    X(PyObject *, PyLong_FromLong, (long))                                                 \
    X(long, PyLong_AsLong, (PyObject *))                                                   \
    X(PyObject *, PyBool_FromLong, (long))                                                 \
    X(PyObject *, PyUnicode_FromString, (const char *))                                    \
    X(PyObject *, PyUnicode_DecodeFSDefault, (const char *))                               \
    X(PyObject *, PyUnicode_InternFromString, (const char *))                              \
    X(const char *, PyUnicode_AsUTF8AndSize, (PyObject *, Py_ssize_t *))                   \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t))                   \
    X(int, PyBytes_AsStringAndSize, (PyObject *, char **, Py_ssize_t *))                   \
    X(PyObject *, PyList_New, (Py_ssize_t))                                                \
    X(int, PyList_Insert, (PyObject *, Py_ssize_t, PyObject *))                            \
    X(Py_ssize_t, PyList_Size, (PyObject *))                                               \
    X(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t))                                \
    X(int, PyList_SetSlice, (PyObject *, Py_ssize_t, Py_ssize_t, PyObject *))              \
    X(PyObject *, PySequence_List, (PyObject *))                                           \
    X(int, PySequence_Contains, (PyObject *, PyObject *))                                  \
    X(PyObject *, PyDict_New, (void))                                                      \
    X(int, PyDict_SetItemString, (PyObject *, const char *, PyObject *))                   \
    X(PyObject *, PyTuple_New, (Py_ssize_t))                                               \
    X(int, PyTuple_SetItem, (PyObject *, Py_ssize_t, PyObject *))                          \
    X(PyObject *, PyErr_Occurred, (void))                                                  \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                          \
    X(void, PyErr_NormalizeException, (PyObject **, PyObject **, PyObject **))             \
    X(void, PyErr_Clear, (void))                                                           \
    X(void, Py_IncRef, (PyObject *))                                                       \
    X(void, Py_DecRef, (PyObject *))

#define PF_DECLARE(ret, fn, args) ret(*fn) args;
static struct {
    PF_PYTHON_API(PF_DECLARE)
    PyObject *none;
} P;

static pthread_mutex_t boot_lock = PTHREAD_MUTEX_INITIALIZER;
static int python_ready;

#define MAX_PATHS 64
typedef struct {
    char token[128], module[256], cls[256], library[4096], home[4096], version[32];
    char *paths[MAX_PATHS];
    size_t n_paths;
} pf_config;

/* -- logging ------------------------------------------------------------------------------- */
void pf_log(pf_instance *inst, int status, const char *category, const char *fmt, ...) {
    char buf[4096];
    va_list ap;
    if (inst == NULL || inst->log == NULL) return;
    if (status == PF_OK && !inst->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    inst->log(inst, status, category ? category : "", buf);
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
        for (size_t i = 0; inst->categories && i < n; i++)
            inst->categories[inst->n_categories++] = strdup(categories[i] ? categories[i] : "");
    }
}

static const char *utf8(PyObject *obj) {
    const char *s = obj ? P.PyUnicode_AsUTF8AndSize(obj, NULL) : NULL;
    if (s == NULL) P.PyErr_Clear();
    return s ? s : "?";
}

/* The pending Python exception as "Type: message" in buf (and cleared). */
static const char *exception_text(char *buf, size_t size) {
    PyObject *type = NULL, *value = NULL, *tb = NULL, *name = NULL, *text = NULL;
    P.PyErr_Fetch(&type, &value, &tb);
    if (type == NULL) {
        snprintf(buf, size, "unknown error (no Python exception set)");
        return buf;
    }
    P.PyErr_NormalizeException(&type, &value, &tb);
    name = P.PyObject_GetAttrString(type, "__name__");
    if (name == NULL) P.PyErr_Clear();
    text = value ? P.PyObject_Str(value) : NULL;
    if (value && text == NULL) P.PyErr_Clear();
    snprintf(buf, size, "%s: %s", utf8(name), text ? utf8(text) : "");
    P.Py_DecRef(name);
    P.Py_DecRef(text);
    P.Py_DecRef(type);
    P.Py_DecRef(value);
    P.Py_DecRef(tb);
    return buf;
}

/* Forward and empty the slave's log_queue (pythonfmu LogMsg objects); worst status logged. */
static int drain_log(pf_instance *inst) {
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
        const char *cat = (category && category != P.none) ? utf8(category) : "";
        if (P.PyErr_Occurred()) P.PyErr_Clear();
        if (s < PF_OK || s > PF_FATAL) s = PF_ERROR;
        if (s > worst) worst = (int)s;
        if ((s > PF_OK || category_enabled(inst, cat)) && inst->log != NULL)
            inst->log(inst, (int)s, cat, str ? utf8(str) : "?");
        P.Py_DecRef(status);
        P.Py_DecRef(category);
        P.Py_DecRef(text);
        P.Py_DecRef(str);
    }
    if (P.PyList_SetSlice((PyObject *)inst->log_queue, 0, n, NULL) != 0) P.PyErr_Clear();
    return worst;
}

/* A call failed with a Python exception: log it and return PF_ERROR. */
static int failed(pf_instance *inst, const char *call) {
    char text[2048];
    exception_text(text, sizeof text);
    drain_log(inst);
    pf_log(inst, PF_ERROR, "logStatusError", "%s: %s raised %s", inst->name, call, text);
    return PF_ERROR;
}

/* -- configuration ------------------------------------------------------------------------- */
static void copy_value(char *dst, size_t size, const char *src) {
    snprintf(dst, size, "%s", src ? src : "");
}

static void add_paths(pf_config *cfg, const char *list, char sep) {
    const char *p = list;
    while (p && *p && cfg->n_paths < MAX_PATHS) {
        const char *end = strchr(p, sep);
        size_t len = end ? (size_t)(end - p) : strlen(p);
        if (len > 0) cfg->paths[cfg->n_paths++] = strndup(p, len);
        p = end ? end + 1 : NULL;
    }
}

static int read_config(pf_instance *inst, const char *resources, pf_config *cfg) {
    char path[4200], line[8192];
    FILE *f;
    const char *env;
    memset(cfg, 0, sizeof *cfg);
    snprintf(path, sizeof path, "%s/kneecosim_loader.txt", resources);
    f = fopen(path, "r");
    if (f == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: cannot read %s: the FMU's resources are missing or the resource location "
               "passed to instantiate is wrong", inst->name, path);
        return -1;
    }
    while (fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '='), *nl = strchr(line, '\n');
        if (nl) *nl = '\0';
        if (line[0] == '#' || eq == NULL) continue;
        *eq = '\0';
        if (!strcmp(line, "token")) copy_value(cfg->token, sizeof cfg->token, eq + 1);
        else if (!strcmp(line, "module")) copy_value(cfg->module, sizeof cfg->module, eq + 1);
        else if (!strcmp(line, "class")) copy_value(cfg->cls, sizeof cfg->cls, eq + 1);
        else if (!strcmp(line, "library")) copy_value(cfg->library, sizeof cfg->library, eq + 1);
        else if (!strcmp(line, "home")) copy_value(cfg->home, sizeof cfg->home, eq + 1);
        else if (!strcmp(line, "version")) copy_value(cfg->version, sizeof cfg->version, eq + 1);
        else if (!strcmp(line, "path")) add_paths(cfg, eq + 1, '\n');
    }
    fclose(f);
    if ((env = getenv("KNEECOSIM_LIBPYTHON")) && *env)
        copy_value(cfg->library, sizeof cfg->library, env);
    if ((env = getenv("KNEECOSIM_PYTHONHOME")) && *env)
        copy_value(cfg->home, sizeof cfg->home, env);
    if ((env = getenv("KNEECOSIM_PYTHONPATH")) && *env) {
        for (size_t i = 0; i < cfg->n_paths; i++) free(cfg->paths[i]);
        cfg->n_paths = 0;
        add_paths(cfg, env, ':');
        cfg->version[0] = '\0'; /* the user chose the packages: no version check */
    }
    return 0;
}

static void free_config(pf_config *cfg) {
    for (size_t i = 0; i < cfg->n_paths; i++) free(cfg->paths[i]);
    cfg->n_paths = 0;
}

#define PF_SETTINGS "set KNEECOSIM_LIBPYTHON, KNEECOSIM_PYTHONHOME and KNEECOSIM_PYTHONPATH"

/* -- starting or reusing Python ------------------------------------------------------------ */
static int resolve_api(pf_instance *inst, void *handle, const char *where) {
#define PF_RESOLVE(ret, fn, args)                                                              \
    *(void **)(&P.fn) = dlsym(handle, #fn);                                                    \
    if (P.fn == NULL) {                                                                        \
        pf_log(inst, PF_ERROR, "logStatusError",                                               \
               "%s: %s is not a usable CPython 3 library (it lacks %s); " PF_SETTINGS,         \
               inst->name, where, #fn);                                                        \
        return -1;                                                                             \
    }
    PF_PYTHON_API(PF_RESOLVE)
    P.none = (PyObject *)dlsym(handle, "_Py_NoneStruct");
    if (P.none == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: %s lacks _Py_NoneStruct; " PF_SETTINGS,
               inst->name, where);
        return -1;
    }
    return 0;
}

/* UTF-8 to a heap wchar_t string (UTF-32 on Linux), independent of the host's locale. */
static wchar_t *widen(const char *s) {
    size_t n = strlen(s), k = 0;
    wchar_t *w = calloc(n + 1, sizeof(wchar_t));
    const unsigned char *u = (const unsigned char *)s;
    if (w == NULL) return NULL;
    for (size_t i = 0; i < n;) {
        unsigned c = u[i];
        int extra = c >= 0xF0 ? 3 : c >= 0xE0 ? 2 : c >= 0xC0 ? 1 : 0;
        unsigned cp = extra == 3 ? c & 0x07 : extra == 2 ? c & 0x0F : extra == 1 ? c & 0x1F : c;
        i++;
        for (int e = 0; e < extra && i < n; e++, i++) cp = (cp << 6) | (u[i] & 0x3F);
        w[k++] = (wchar_t)cp;
    }
    return w;
}

static int file_exists(const char *path) {
    struct stat st;
    return stat(path, &st) == 0;
}

static int add_site_dirs(pf_instance *inst, const pf_config *cfg) {
    PyObject *site = P.PyImport_ImportModule("site"), *adder;
    if (site == NULL) return failed(inst, "import site"), -1;
    adder = P.PyObject_GetAttrString(site, "addsitedir");
    P.Py_DecRef(site);
    if (adder == NULL) return failed(inst, "site.addsitedir"), -1;
    for (size_t i = 0; i < cfg->n_paths; i++) {
        PyObject *args = P.PyTuple_New(1), *r;
        P.PyTuple_SetItem(args, 0, P.PyUnicode_DecodeFSDefault(cfg->paths[i]));
        r = P.PyObject_CallObject(adder, args);
        P.Py_DecRef(args);
        if (r == NULL) P.PyErr_Clear(); /* a missing directory is not fatal: imports will say */
        P.Py_DecRef(r);
    }
    P.Py_DecRef(adder);
    return 0;
}

static int start_python(pf_instance *inst, const pf_config *cfg) {
    static wchar_t *home_w; /* Py_SetPythonHome keeps the pointer: never freed */
    char version[32] = "", probe[4300];
    const char *v;
    int (*is_init)(void) = NULL;
    void *handle;

    *(void **)(&is_init) = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init != NULL && is_init()) return resolve_api(inst, RTLD_DEFAULT, "the host process");
    if (cfg->library[0] == '\0') {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: no Python library recorded in the FMU; " PF_SETTINGS, inst->name);
        return -1;
    }
    handle = dlopen(cfg->library, RTLD_NOW | RTLD_GLOBAL);
    if (handle == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: cannot load the Python library %s (%s); install that Python or " PF_SETTINGS
               " to another Python 3 with numpy, scipy, daqp, control and pythonfmu",
               inst->name, cfg->library, dlerror());
        return -1;
    }
    if (resolve_api(inst, handle, cfg->library) != 0) return -1;
    if (P.Py_IsInitialized()) return 0;
    v = P.Py_GetVersion(); /* "3.11.7 (main, ...)" */
    for (size_t i = 0, dots = 0; v[i] && i + 1 < sizeof version; i++) {
        if (v[i] == '.' && ++dots == 2) break;
        if (v[i] == ' ') break;
        version[i] = v[i];
    }
    if (cfg->version[0] && strcmp(version, cfg->version) != 0) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: %s is Python %s but the FMU was built with Python %s, whose packages it "
               "records; use Python %s or " PF_SETTINGS " (the path to packages for Python %s)",
               inst->name, cfg->library, version, cfg->version, cfg->version, version);
        return -1;
    }
    snprintf(probe, sizeof probe, "%s/lib/python%s/encodings/__init__.py", cfg->home, version);
    if (!file_exists(probe)) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: the standard library of Python %s is not under '%s' (no %s); set "
               "KNEECOSIM_PYTHONHOME to the prefix of that Python",
               inst->name, version, cfg->home, probe);
        return -1;
    }
    {
        void (*set_home)(const wchar_t *) = NULL;
        int *flag;
        *(void **)(&set_home) = dlsym(handle, "Py_SetPythonHome");
        if (set_home != NULL && (home_w = widen(cfg->home)) != NULL) set_home(home_w);
        if ((flag = dlsym(handle, "Py_IgnoreEnvironmentFlag"))) *flag = 1; /* ours, not PYTHON* */
        if ((flag = dlsym(handle, "Py_UTF8Mode"))) *flag = 1; /* UTF-8 paths in any locale */
    }
    P.Py_InitializeEx(0); /* no signal handlers: the host owns them */
    if (add_site_dirs(inst, cfg) != 0) return -1;
    P.PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState_Ensure */
    return 0;
}

/* -- instances ----------------------------------------------------------------------------- */
static void release_tables(pf_instance *inst) {
    for (size_t i = 0; i < inst->n_vars; i++) {
        if (inst->names) P.Py_DecRef((PyObject *)inst->names[i]);
        if (inst->getters) P.Py_DecRef((PyObject *)inst->getters[i]);
        if (inst->setters) P.Py_DecRef((PyObject *)inst->setters[i]);
    }
    free(inst->names);
    free(inst->getters);
    free(inst->setters);
    free(inst->types);
    free(inst->settable);
    inst->names = inst->getters = inst->setters = NULL;
    inst->types = inst->settable = NULL;
    inst->n_vars = 0;
}

static PyObject *attr(PyObject *obj, const char *name) {
    PyObject *r = P.PyObject_GetAttrString(obj, name);
    if (r == NULL) P.PyErr_Clear();
    return r;
}

/* Value-reference tables from slave.vars (pythonfmu: vr -> ScalarVariable). */
static int build_tables(pf_instance *inst) {
    PyObject *slave = (PyObject *)inst->slave, *vars, *values_m, *values, *list;
    PyObject *declared = attr(slave, "VARIABLES"); /* a kneecosim BlockAdapter */
    int direct = declared != NULL;
    Py_ssize_t n;
    P.Py_DecRef(declared);
    if ((vars = P.PyObject_GetAttrString(slave, "vars")) == NULL) return -1;
    values_m = P.PyObject_GetAttrString(vars, "values");
    P.Py_DecRef(vars);
    if (values_m == NULL) return -1;
    values = P.PyObject_CallObject(values_m, NULL);
    P.Py_DecRef(values_m);
    if (values == NULL) return -1;
    list = P.PySequence_List(values);
    P.Py_DecRef(values);
    if (list == NULL) return -1;
    n = P.PyList_Size(list);
    inst->n_vars = (size_t)n;
    inst->types = calloc(n + 1, 1);
    inst->settable = calloc(n + 1, 1);
    inst->names = calloc(n + 1, sizeof(void *));
    inst->getters = calloc(n + 1, sizeof(void *));
    inst->setters = calloc(n + 1, sizeof(void *));
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *var = P.PyList_GetItem(list, i), *cls = attr(var, "__class__");
        PyObject *cname = cls ? attr(cls, "__name__") : NULL, *vr = attr(var, "value_reference");
        PyObject *name = attr(var, "name"), *setter = attr(var, "setter");
        const char *type = cname ? utf8(cname) : "?", *vname = name ? utf8(name) : "?";
        long ref = vr ? P.PyLong_AsLong(vr) : -1;
        if (ref != i) {
            pf_log(inst, PF_ERROR, "logStatusError",
                   "%s: variable '%s' has value reference %ld, expected %ld", inst->name, vname,
                   ref, (long)i);
            P.PyErr_Clear();
            ref = i;
        }
        inst->types[i] = !strcmp(type, "Real")      ? PF_REAL
                         : !strcmp(type, "Integer") ? PF_INTEGER
                         : !strcmp(type, "Boolean") ? PF_BOOLEAN
                         : !strcmp(type, "String")  ? PF_STRING
                                                    : '?';
        inst->settable[i] = setter != NULL && setter != P.none;
        if (direct && strchr(vname, '.') == NULL) {
            inst->names[i] = P.PyUnicode_InternFromString(vname);
        } else {
            inst->getters[i] = attr(var, "getter");
            if (inst->settable[i]) {
                inst->setters[i] = setter;
                P.Py_IncRef(setter);
            }
        }
        P.Py_DecRef(cls);
        P.Py_DecRef(cname);
        P.Py_DecRef(vr);
        P.Py_DecRef(name);
        P.Py_DecRef(setter);
    }
    P.Py_DecRef(list);
    return 0;
}

static int create_slave(pf_instance *inst) {
    PyObject *args = P.PyTuple_New(0), *queue_m;
    inst->slave = P.PyObject_Call((PyObject *)inst->cls, args, (PyObject *)inst->kwargs);
    P.Py_DecRef(args);
    if (inst->slave == NULL) return failed(inst, "creating the slave object"), -1;
    queue_m = P.PyObject_GetAttrString((PyObject *)inst->slave, "_get_log_queue");
    inst->log_queue = queue_m ? P.PyObject_CallObject(queue_m, NULL) : NULL;
    P.Py_DecRef(queue_m);
    inst->do_step = P.PyObject_GetAttrString((PyObject *)inst->slave, "do_step");
    if (inst->log_queue == NULL || inst->do_step == NULL)
        return failed(inst, "reading the slave's log queue and do_step"), -1;
    if (build_tables(inst) != 0) return failed(inst, "reading the slave's variables"), -1;
    drain_log(inst);
    return 0;
}

static void release_slave(pf_instance *inst) {
    release_tables(inst);
    for (size_t i = 0; i < inst->n_held; i++) P.Py_DecRef((PyObject *)inst->held[i]);
    free(inst->held);
    inst->held = NULL;
    inst->n_held = 0;
    P.Py_DecRef((PyObject *)inst->serialized);
    inst->serialized = inst->serialized_of = NULL;
    P.Py_DecRef((PyObject *)inst->log_queue);
    P.Py_DecRef((PyObject *)inst->do_step);
    P.Py_DecRef((PyObject *)inst->slave);
    inst->log_queue = inst->do_step = inst->slave = NULL;
}

static int import_class(pf_instance *inst, const pf_config *cfg, const char *resources) {
    PyObject *sys = P.PyImport_ImportModule("sys"), *path, *res, *module;
    if (sys == NULL) return failed(inst, "import sys"), -1;
    path = P.PyObject_GetAttrString(sys, "path");
    P.Py_DecRef(sys);
    res = P.PyUnicode_DecodeFSDefault(resources);
    if (path == NULL || res == NULL) return failed(inst, "reading sys.path"), -1;
    if (P.PySequence_Contains(path, res) == 0) P.PyList_Insert(path, 0, res);
    P.Py_DecRef(path);
    module = P.PyImport_ImportModule(cfg->module);
    if (module == NULL) {
        char text[2048];
        exception_text(text, sizeof text);
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: cannot import the FMU's Python code (%s) with %s: %s; install what is "
               "missing in that Python, or " PF_SETTINGS " to a Python that has it",
               inst->name, cfg->module, P.Py_GetVersion(), text);
        P.Py_DecRef(res);
        return -1;
    }
    inst->cls = P.PyObject_GetAttrString(module, cfg->cls);
    P.Py_DecRef(module);
    if (inst->cls == NULL) return P.Py_DecRef(res), failed(inst, "finding the slave class"), -1;
    inst->kwargs = P.PyDict_New();
    P.PyDict_SetItemString((PyObject *)inst->kwargs, "resources", res);
    P.Py_DecRef(res);
    return 0;
}

int pf_instantiate(pf_instance *inst, const char *token, const char *resources, int visible) {
    pf_config cfg;
    int gil, rc = -1;
    PyObject *name, *vis;
    if (read_config(inst, resources, &cfg) != 0) return -1;
    if (token == NULL || strcmp(token, cfg.token) != 0) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: instantiate refused: GUID/instantiationToken '%s' is not this FMU's '%s' "
               "(from another build of the FMU?)", inst->name, token ? token : "(null)",
               cfg.token);
        free_config(&cfg);
        return -1;
    }
    pthread_mutex_lock(&boot_lock);
    if (!python_ready) python_ready = start_python(inst, &cfg) == 0;
    pthread_mutex_unlock(&boot_lock);
    if (!python_ready) return free_config(&cfg), -1;
    gil = P.PyGILState_Ensure();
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
    P.PyGILState_Release(gil);
    free_config(&cfg);
    return rc;
}

void pf_free(pf_instance *inst) {
    if (python_ready && (inst->slave || inst->cls)) {
        int gil = P.PyGILState_Ensure();
        drain_log(inst);
        release_slave(inst);
        P.Py_DecRef((PyObject *)inst->cls);
        P.Py_DecRef((PyObject *)inst->kwargs);
        P.PyGILState_Release(gil);
    }
    pf_set_debug_logging(inst, 0, 0, NULL);
    free(inst->name);
    free(inst);
}

int pf_reset(pf_instance *inst) {
    int gil = P.PyGILState_Ensure(), rc;
    release_slave(inst);
    rc = create_slave(inst) == 0 ? PF_OK : PF_ERROR;
    inst->time = 0.0;
    P.PyGILState_Release(gil);
    return rc;
}

/* -- calls --------------------------------------------------------------------------------- */
/* Call slave.<method>(*args) (args: a new tuple or NULL, consumed); the result is dropped. */
static int call_method(pf_instance *inst, const char *method, const char *call, PyObject *args) {
    int gil = P.PyGILState_Ensure(), status;
    PyObject *m = P.PyObject_GetAttrString((PyObject *)inst->slave, method), *r = NULL;
    if (m != NULL) r = P.PyObject_CallObject(m, args);
    P.Py_DecRef(m);
    P.Py_DecRef(args);
    if (r == NULL) {
        status = failed(inst, call);
    } else {
        P.Py_DecRef(r);
        status = drain_log(inst) >= PF_ERROR ? PF_ERROR : PF_OK;
    }
    P.PyGILState_Release(gil);
    return status;
}

static PyObject *pair(PyObject *a, PyObject *b) {
    PyObject *t = P.PyTuple_New(b ? 2 : 1);
    P.PyTuple_SetItem(t, 0, a);
    if (b) P.PyTuple_SetItem(t, 1, b);
    return t;
}

int pf_setup(pf_instance *inst, double start, double stop, double tolerance) {
    int gil = P.PyGILState_Ensure();
    PyObject *args = P.PyTuple_New(3);
    P.PyTuple_SetItem(args, 0, P.PyFloat_FromDouble(start));
    if (stop >= 0) P.PyTuple_SetItem(args, 1, P.PyFloat_FromDouble(stop));
    else P.Py_IncRef(P.none), P.PyTuple_SetItem(args, 1, P.none);
    if (tolerance >= 0) P.PyTuple_SetItem(args, 2, P.PyFloat_FromDouble(tolerance));
    else P.Py_IncRef(P.none), P.PyTuple_SetItem(args, 2, P.none);
    P.PyGILState_Release(gil);
    inst->time = start;
    return call_method(inst, "setup_experiment", "setupExperiment", args);
}

int pf_enter_init(pf_instance *inst) {
    return call_method(inst, "enter_initialization_mode", "enterInitializationMode", NULL);
}

int pf_exit_init(pf_instance *inst) {
    return call_method(inst, "exit_initialization_mode", "exitInitializationMode", NULL);
}

int pf_terminate(pf_instance *inst) { return call_method(inst, "terminate", "terminate", NULL); }

int pf_do_step(pf_instance *inst, double t, double h) {
    int gil = P.PyGILState_Ensure(), status, worst;
    PyObject *args = pair(P.PyFloat_FromDouble(t), P.PyFloat_FromDouble(h));
    PyObject *r = P.PyObject_CallObject((PyObject *)inst->do_step, args);
    P.Py_DecRef(args);
    if (r == NULL) {
        status = failed(inst, "doStep");
    } else {
        int ok = P.PyObject_IsTrue(r);
        P.Py_DecRef(r);
        worst = drain_log(inst);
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
    P.PyGILState_Release(gil);
    return status;
}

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
        PyObject *args = pair(value, NULL), *r = P.PyObject_CallObject(inst->setters[vr], args);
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
            if (v == NULL) { status = failed(inst, call); break; }                           \
            convert;                                                                         \
            P.Py_DecRef(v);                                                                  \
            if (P.PyErr_Occurred()) { status = failed(inst, call); break; }                  \
        }                                                                                    \
        if (status == PF_OK && drain_log(inst) >= PF_ERROR) status = PF_ERROR;               \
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
            if (rc == -1) { status = failed(inst, call); break; }                            \
            if (rc == -2) { status = PF_ERROR; break; }                                      \
        }                                                                                    \
        if (status == PF_OK && drain_log(inst) >= PF_ERROR) status = PF_ERROR;               \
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
        if (s == NULL) { status = failed(inst, "getString"); break; }
        inst->held[inst->n_held++] = s;
        out[i] = P.PyUnicode_AsUTF8AndSize(s, NULL);
        if (out[i] == NULL) status = failed(inst, "getString");
    }
    if (status == PF_OK && drain_log(inst) >= PF_ERROR) status = PF_ERROR;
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
        status = failed(inst, "getFMUstate");
    } else {
        P.Py_DecRef((PyObject *)*state); /* FMI: a non-NULL state is overwritten */
        *state = r;
        if (drain_log(inst) >= PF_ERROR) status = PF_ERROR;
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
    args = pair((PyObject *)state, NULL); /* built while holding the GIL */
    P.PyGILState_Release(gil);
    return call_method(inst, "_set_fmu_state", "setFMUstate", args);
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
    args = pair((PyObject *)state, NULL);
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
        status = failed(inst, "serializedFMUstateSize");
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
        status = failed(inst, "serializeFMUstate");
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
    PyObject *args = pair(P.PyBytes_FromStringAndSize(bytes, (Py_ssize_t)size), NULL);
    PyObject *r = m ? P.PyObject_CallObject(m, args) : NULL;
    P.Py_DecRef(args);
    P.Py_DecRef(m);
    if (r == NULL) {
        status = failed(inst, "deSerializeFMUstate");
    } else {
        P.Py_DecRef((PyObject *)*state);
        *state = r;
    }
    P.PyGILState_Release(gil);
    return status;
}
