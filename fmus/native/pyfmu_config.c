/*
 * pyfmu_config: start an interpreter with PyConfig (PEP 587), for pyfmu_python.c.
 *
 * PyConfig is not part of CPython's stable ABI (its layout changes between versions), so this
 * file is compiled with the headers of the Python that builds the FMU (-DPF_PYCONFIG, by
 * kneecosim.fmus.python_fmu when that Python ships Python.h) and used only when the library
 * started is that same X.Y. Otherwise pf_config_start returns 1 and the caller uses the
 * pre-PEP 587 start-up. The functions are looked up in the library (the loader is not linked
 * against libpython).
 */
#define _GNU_SOURCE 1 /* as pyconfig.h has it: struct timespec under -std=c99 */
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <wchar.h>

#ifdef PF_PYCONFIG
#include <Python.h>
#include <dlfcn.h>

int pf_config_start(void *handle, const char *version, const wchar_t *home, char *err,
                    size_t size) {
    char built[16];
    PyStatus status;
    PyPreConfig pre;
    PyConfig config;
    void (*pre_init)(PyPreConfig *);
    PyStatus (*pre_initialize)(const PyPreConfig *);
    void (*init_isolated)(PyConfig *);
    PyStatus (*set_string)(PyConfig *, wchar_t **, const wchar_t *);
    PyStatus (*initialize)(const PyConfig *);
    void (*clear)(PyConfig *);
    int (*failed)(PyStatus);
    snprintf(built, sizeof built, "%d.%d", PY_MAJOR_VERSION, PY_MINOR_VERSION);
    if (strcmp(version, built) != 0) return 1; /* another layout: the caller's start-up */
    *(void **)&pre_init = dlsym(handle, "PyPreConfig_InitIsolatedConfig");
    *(void **)&pre_initialize = dlsym(handle, "Py_PreInitialize");
    *(void **)&init_isolated = dlsym(handle, "PyConfig_InitIsolatedConfig");
    *(void **)&set_string = dlsym(handle, "PyConfig_SetString");
    *(void **)&initialize = dlsym(handle, "Py_InitializeFromConfig");
    *(void **)&clear = dlsym(handle, "PyConfig_Clear");
    *(void **)&failed = dlsym(handle, "PyStatus_Exception");
    if (!pre_init || !pre_initialize || !init_isolated || !set_string || !initialize || !clear ||
        !failed)
        return 1;
    pre_init(&pre);
    pre.utf8_mode = 1; /* UTF-8 paths and names in any locale */
    status = pre_initialize(&pre);
    if (failed(status)) {
        snprintf(err, size, "Py_PreInitialize: %s", status.err_msg ? status.err_msg : "failed");
        return -1;
    }
    /* isolated: no PYTHON* variables, no user site, no current directory on sys.path, no
     * signal handlers (the host owns them); site is imported (the base site-packages) */
    init_isolated(&config);
    config.site_import = 1;
    status = set_string(&config, &config.home, home);
    if (!failed(status)) status = initialize(&config);
    clear(&config);
    if (failed(status)) {
        snprintf(err, size, "Py_InitializeFromConfig: %s",
                 status.err_msg ? status.err_msg : "failed");
        return -1;
    }
    return 0;
}
#else
int pf_config_start(void *handle, const char *version, const wchar_t *home, char *err,
                    size_t size) {
    (void)handle, (void)version, (void)home, (void)err, (void)size;
    return 1; /* compiled without Python.h: the caller's start-up */
}
#endif
