/*
 * pyfmu_python: the CPython C API as function pointers (the loader is not linked against
 * libpython), the FMU's record of its Python (resources/kneecosim_loader.txt) and starting or
 * reusing an interpreter. See pyfmu_python.c.
 */
#ifndef PYFMU_PYTHON_H
#define PYFMU_PYTHON_H

#include <sys/types.h>
#include <wchar.h>

#include "pyfmu_core.h"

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
    X(PyObject *, PyList_GetSlice, (PyObject *, Py_ssize_t, Py_ssize_t))                   \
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
struct pf_python_api {
    PF_PYTHON_API(PF_DECLARE)
    PyObject *none;
    /* Optional (exported by CPython 3.9+, stable ABI from 3.12): calls without a tuple. NULL
     * where the library lacks it; the loader then builds the argument tuple. */
    PyObject *(*PyObject_Vectorcall)(PyObject *, PyObject *const *, size_t, PyObject *);
};
extern struct pf_python_api P;

#define MAX_PATHS 64
typedef struct {
    char token[128], module[256], cls[256], library[4096], home[4096], version[32];
    char *paths[MAX_PATHS];
    size_t n_paths;
} pf_config;

#define PF_SETTINGS "set KNEECOSIM_LIBPYTHON, KNEECOSIM_PYTHONHOME and KNEECOSIM_PYTHONPATH"

int pf_read_config(pf_instance *inst, const char *resources, pf_config *cfg);
void pf_free_config(pf_config *cfg);
/* Resolve the API from the running interpreter or load and start the recorded one (0 / -1);
 * once per loader, under the process-wide start-up lock (see pyfmu_python.c). */
int pf_start_python(pf_instance *inst, const pf_config *cfg);
/* Start the library's interpreter with PyConfig (pyfmu_config.c): 0, -1 (err says why), or 1
 * when PyConfig cannot be used for that Python here. */
int pf_config_start(void *handle, const char *version, const wchar_t *home, char *err,
                    size_t size);
/* 1 once pf_start_python found the host's own interpreter (a Python host: KNEECOSIM_* unused),
 * 0 for one that a kneecosim loader started (this FMU's or another's). */
extern int pf_host_interpreter;

/* Helpers (GIL held): */
const char *pf_utf8(PyObject *obj);
const char *pf_exception_text(char *buf, size_t size);
PyObject *pf_attr(PyObject *obj, const char *name);
PyObject *pf_pair(PyObject *a, PyObject *b);
int pf_drain_log(pf_instance *inst);
int pf_failed(pf_instance *inst, const char *call);
int pf_call_method(pf_instance *inst, const char *method, const char *call, PyObject *args);

#endif
