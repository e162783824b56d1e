/*
 * pyfmu_python: find, load and start Python for the kneecosim loader (see pyfmu_core.c for the
 * whole design): the C API table, the FMU's record of its Python and its overrides.
 */
#define _GNU_SOURCE
#include "pyfmu_python.h"

#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <semaphore.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <wchar.h>

struct pf_python_api P;

const char *pf_utf8(PyObject *obj) {
    const char *s = obj ? P.PyUnicode_AsUTF8AndSize(obj, NULL) : NULL;
    if (s == NULL) P.PyErr_Clear();
    return s ? s : "?";
}

/* The pending Python exception as "Type: message" in buf (and cleared). */
const char *pf_exception_text(char *buf, size_t size) {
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
    snprintf(buf, size, "%s: %s", pf_utf8(name), text ? pf_utf8(text) : "");
    P.Py_DecRef(name);
    P.Py_DecRef(text);
    P.Py_DecRef(type);
    P.Py_DecRef(value);
    P.Py_DecRef(tb);
    return buf;
}

PyObject *pf_attr(PyObject *obj, const char *name) {
    PyObject *r = P.PyObject_GetAttrString(obj, name);
    if (r == NULL) P.PyErr_Clear();
    return r;
}


PyObject *pf_pair(PyObject *a, PyObject *b) {
    PyObject *t = P.PyTuple_New(b ? 2 : 1);
    P.PyTuple_SetItem(t, 0, a);
    if (b) P.PyTuple_SetItem(t, 1, b);
    return t;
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

int pf_read_config(pf_instance *inst, const char *resources, pf_config *cfg) {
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

void pf_free_config(pf_config *cfg) {
    for (size_t i = 0; i < cfg->n_paths; i++) free(cfg->paths[i]);
    cfg->n_paths = 0;
}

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
    *(void **)(&P.PyObject_Vectorcall) = dlsym(handle, "PyObject_Vectorcall"); /* optional */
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

/* The FMU's site directories (and their .pth files) on sys.path, placed before the base
 * Python's own site-packages (after the standard library), so that KNEECOSIM_PYTHONPATH and the
 * recorded directories win over a package of the base Python. */
static int add_site_dirs(pf_instance *inst, const pf_config *cfg) {
    PyObject *site = P.PyImport_ImportModule("site"), *sys = NULL, *path = NULL, *adder = NULL;
    PyObject *getter = NULL, *base = NULL, *added = NULL;
    Py_ssize_t n0, n, at;
    int rc = -1;
    if (site == NULL) return pf_failed(inst, "import site"), -1;
    sys = P.PyImport_ImportModule("sys");
    path = sys ? P.PyObject_GetAttrString(sys, "path") : NULL;
    adder = P.PyObject_GetAttrString(site, "addsitedir");
    getter = pf_attr(site, "getsitepackages");
    base = getter ? P.PyObject_CallObject(getter, NULL) : NULL;
    if (base == NULL) P.PyErr_Clear();
    if (path == NULL || adder == NULL) {
        pf_failed(inst, "site.addsitedir");
        goto done;
    }
    n0 = P.PyList_Size(path);
    for (size_t i = 0; i < cfg->n_paths; i++) {
        PyObject *args = P.PyTuple_New(1), *r;
        P.PyTuple_SetItem(args, 0, P.PyUnicode_DecodeFSDefault(cfg->paths[i]));
        r = P.PyObject_CallObject(adder, args);
        P.Py_DecRef(args);
        if (r == NULL) P.PyErr_Clear(); /* a missing directory is not fatal: imports will say */
        P.Py_DecRef(r);
    }
    n = P.PyList_Size(path);
    rc = 0;
    if (n <= n0 || base == NULL) goto done;
    added = P.PyList_GetSlice(path, n0, n);
    if (added == NULL || P.PyList_SetSlice(path, n0, n, NULL) != 0) {
        P.PyErr_Clear();
        goto done;
    }
    for (at = 0; at < n0; at++) /* the first of the base Python's site directories */
        if (P.PySequence_Contains(base, P.PyList_GetItem(path, at)) == 1) break;
    if (P.PyList_SetSlice(path, at, at, added) != 0) P.PyErr_Clear();
done:
    P.Py_DecRef(added);
    P.Py_DecRef(base);
    P.Py_DecRef(getter);
    P.Py_DecRef(adder);
    P.Py_DecRef(path);
    P.Py_DecRef(sys);
    P.Py_DecRef(site);
    return rc;
}

/* -- one start-up per process --------------------------------------------------------------
 * Hosts dlopen each FMU RTLD_LOCAL, so every FMU's loader has its own copy of this file's
 * statics: a mutex here cannot keep two different FMUs from starting Python at once. The lock
 * they share is a named POSIX semaphore whose name holds the process id (sem_open finds the
 * same one from every loader of the process, and no other process); the flag they share is the
 * interpreter itself: the loader that starts it marks it (sys._kneecosim_loader) while holding
 * the lock, and loads libpython RTLD_GLOBAL, so every later loader finds Py_IsInitialized in
 * the process and knows the interpreter is one of ours (its own site directories and version
 * check apply) rather than the host's. The semaphore is unlinked once the start is done: a
 * loader that comes later finds the interpreter running and needs no lock. */
#define PF_MARK "_kneecosim_loader"

static sem_t *process_lock(pf_instance *inst, char *name, size_t size) {
    sem_t *lock;
    struct timespec until;
    snprintf(name, size, "/kneecosim-python-%ld", (long)getpid());
    lock = sem_open(name, O_CREAT, 0600, 1);
    if (lock == SEM_FAILED) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: cannot open the start-up lock %s (%s)", inst->name, name, strerror(errno));
        return NULL;
    }
    clock_gettime(CLOCK_REALTIME, &until);
    until.tv_sec += 300; /* a start-up never takes that long: a lock left by a crashed process */
    while (sem_timedwait(lock, &until) != 0) {
        if (errno == EINTR) continue;
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: the start-up lock %s was not released in 300 s (%s); remove "
               "/dev/shm/sem.%s if no process holds it", inst->name, name, strerror(errno),
               name + 1);
        sem_close(lock);
        return NULL;
    }
    return lock;
}

static void process_unlock(sem_t *lock, const char *name) {
    sem_post(lock);
    sem_close(lock);
    sem_unlink(name); /* later loaders find the interpreter running; ENOENT if one did already */
}

/* Whether a running interpreter was started by a kneecosim loader (GIL taken here). */
static int started_by_us(pf_instance *inst) {
    int gil = pf_enter(inst), ours = 0;
    PyObject *sys = P.PyImport_ImportModule("sys"), *mark = sys ? pf_attr(sys, PF_MARK) : NULL;
    if (sys == NULL) P.PyErr_Clear();
    ours = mark != NULL;
    P.Py_DecRef(mark);
    P.Py_DecRef(sys);
    pf_leave(inst, gil);
    return ours;
}

/* "X.Y" of the running or loaded library. */
static void python_version(char *version, size_t size) {
    const char *v = P.Py_GetVersion(); /* "3.11.7 (main, ...)" */
    size_t i = 0;
    for (size_t dots = 0; v[i] && i + 1 < size; i++) {
        if (v[i] == '.' && ++dots == 2) break;
        if (v[i] == ' ') break;
        version[i] = v[i];
    }
    version[i] = '\0';
}

static int check_version(pf_instance *inst, const pf_config *cfg, const char *what) {
    char version[32];
    python_version(version, sizeof version);
    if (cfg->version[0] && strcmp(version, cfg->version) != 0) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: %s is Python %s but the FMU was built with Python %s, whose packages it "
               "records; use Python %s or " PF_SETTINGS " (the path to packages for Python %s)",
               inst->name, what, version, cfg->version, cfg->version, version);
        return -1;
    }
    return 0;
}

static int start_locked(pf_instance *inst, const pf_config *cfg);

int pf_host_interpreter;

int pf_start_python(pf_instance *inst, const pf_config *cfg) {
    char name[64];
    sem_t *lock = process_lock(inst, name, sizeof name);
    int rc;
    if (lock == NULL) return -1;
    rc = start_locked(inst, cfg);
    process_unlock(lock, name);
    return rc;
}

/* Mark the interpreter as ours, add the site directories, release the GIL (it was just
 * started here, so this thread holds it). */
static int finish_start(pf_instance *inst, const pf_config *cfg) {
    PyObject *sys = P.PyImport_ImportModule("sys"), *key = P.PyUnicode_InternFromString(PF_MARK);
    PyObject *value = P.PyUnicode_FromString(cfg->module);
    int rc = sys && key && value && P.PyObject_SetAttr(sys, key, value) == 0 ? 0 : -1;
    if (rc != 0) pf_failed(inst, "marking the interpreter");
    P.Py_DecRef(sys);
    P.Py_DecRef(key);
    P.Py_DecRef(value);
    if (rc == 0) rc = add_site_dirs(inst, cfg);
    P.PyEval_SaveThread(); /* release the GIL; every call takes it with PyGILState_Ensure */
    return rc;
}

/* A running interpreter: the host's own, or one another of our FMUs started. */
static int reuse(pf_instance *inst, const pf_config *cfg) {
    int gil, rc;
    if (!started_by_us(inst)) {
        pf_host_interpreter = 1;
        return 0;
    }
    if (check_version(inst, cfg, "the Python another FMU started in this process") != 0)
        return -1;
    gil = pf_enter(inst);
    rc = add_site_dirs(inst, cfg);
    pf_leave(inst, gil);
    return rc;
}

static int start_locked(pf_instance *inst, const pf_config *cfg) {
    static wchar_t *home_w; /* Py_SetPythonHome keeps the pointer: never freed */
    char version[32], probe[4300], why[512] = "";
    int started;
    int (*is_init)(void) = NULL;
    void *handle;

    *(void **)(&is_init) = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init != NULL && is_init()) /* the host's, or started by another of our FMUs */
        return resolve_api(inst, RTLD_DEFAULT, "the host process") == 0 ? reuse(inst, cfg) : -1;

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
    if (P.Py_IsInitialized()) return reuse(inst, cfg);
    if (check_version(inst, cfg, cfg->library) != 0) return -1;
    python_version(version, sizeof version);
    snprintf(probe, sizeof probe, "%s/lib/python%s/encodings/__init__.py", cfg->home, version);
    if (!file_exists(probe)) {
        pf_log(inst, PF_ERROR, "logStatusError",
               "%s: the standard library of Python %s is not under '%s' (no %s); set "
               "KNEECOSIM_PYTHONHOME to the prefix of that Python",
               inst->name, version, cfg->home, probe);
        return -1;
    }
    if ((home_w = widen(cfg->home)) == NULL) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: out of memory", inst->name);
        return -1;
    }
    started = pf_config_start(handle, version, home_w, why, sizeof why);
    if (started < 0) {
        pf_log(inst, PF_ERROR, "logStatusError", "%s: starting Python %s from %s failed: %s",
               inst->name, version, cfg->library, why);
        return -1;
    }
    if (started > 0) { /* no PyConfig for this Python here: the settings PEP 587 replaced */
        void (*set_home)(const wchar_t *) = NULL;
        int *flag;
        *(void **)(&set_home) = dlsym(handle, "Py_SetPythonHome");
        if (set_home != NULL) set_home(home_w);
        if ((flag = dlsym(handle, "Py_IgnoreEnvironmentFlag"))) *flag = 1; /* ours, not PYTHON* */
        if ((flag = dlsym(handle, "Py_UTF8Mode"))) *flag = 1; /* UTF-8 paths in any locale */
        P.Py_InitializeEx(0); /* no signal handlers: the host owns them */
    }
    return finish_start(inst, cfg);
}

