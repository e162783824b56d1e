/*
 * fmi2_host: a minimal FMI 2.0 co-simulation host in C, with no Python in it.
 *
 * It proves that an FMU loads and runs in a non-Python process the way OpenModelica, Simulink or
 * any C program would load it (dlopen of binaries/<platform>/<id>.so), and prints the results:
 *
 *   fmi2_host DIR ID GUID STOP STEP [instances N] [set VR VALUE]... [out VR]...
 *
 * DIR is an extracted FMU, ID its modelIdentifier, GUID its guid. Real variables only: "set"
 * gives a start value before initialisation, "out" a value reference to print; "instances N"
 * runs N instances of the FMU side by side in this process. Output: one CSV row per step,
 * "time,out1,out2,..." (instance 1's outputs, then instance 2's ...). Each instance logs under
 * its own name (host1, host2, ...). Exit status 0 on success, 1 on any failure (message on
 * stderr). `kneecosim doctor` and the tests run every FMU in it with an empty environment.
 * fmi3_host.c is the same host for FMI 3.0.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 256
#define MAX_INSTANCES 8

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list ap;
    (void)env;
    fprintf(stderr, "[%s|%d|%s] ", instance ? instance : "", (int)status,
            category ? category : "");
    va_start(ap, message);
    vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

/* file:// URI of a path, percent-encoding everything but unreserved characters and '/'. */
static void file_uri(char *out, size_t size, const char *path, const char *suffix) {
    static const char *hex = "0123456789ABCDEF";
    size_t k = snprintf(out, size, "file://");
    for (const unsigned char *p = (const unsigned char *)path; *p && k + 4 < size; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') ||
            strchr("/-._~", *p)) {
            out[k++] = (char)*p;
        } else {
            out[k++] = '%';
            out[k++] = hex[*p >> 4];
            out[k++] = hex[*p & 15];
        }
    }
    snprintf(out + k, size - k, "%s", suffix);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmi2_host: the FMU does not export %s\n", name);
        exit(1);
    }
    return f;
}

static int check(fmi2Status status, const char *call) {
    if (status > fmi2Warning) {
        fprintf(stderr, "fmi2_host: %s returned status %d\n", call, (int)status);
        return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    char path[4096], resources[4096];
    fmi2ValueReference set_vr[MAX_VARS], out_vr[MAX_VARS];
    fmi2Real set_value[MAX_VARS], out_value[MAX_VARS];
    size_t n_set = 0, n_out = 0, n_inst = 1;
    char names[MAX_INSTANCES][16];
    double stop, step, t = 0.0;
    long n_steps, k;
    void *lib;
    fmi2Component cs[MAX_INSTANCES];
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR ID GUID STOP STEP [instances N] [set VR VALUE]... [out VR]...\n",
                argv[0]);
        return 1;
    }
    stop = atof(argv[4]);
    step = atof(argv[5]);
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "instances") == 0 && i + 1 < argc) {
            n_inst = (size_t)strtoul(argv[++i], NULL, 10);
            if (n_inst < 1 || n_inst > MAX_INSTANCES) {
                fprintf(stderr, "fmi2_host: instances must be 1..%d\n", MAX_INSTANCES);
                return 1;
            }
        } else if (strcmp(argv[i], "set") == 0 && i + 2 < argc && n_set < MAX_VARS) {
            set_vr[n_set] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            set_value[n_set++] = strtod(argv[i + 2], NULL);
            i += 2;
        } else if (strcmp(argv[i], "out") == 0 && i + 1 < argc && n_out < MAX_VARS) {
            out_vr[n_out++] = (fmi2ValueReference)strtoul(argv[++i], NULL, 10);
        } else {
            fprintf(stderr, "fmi2_host: bad argument '%s'\n", argv[i]);
            return 1;
        }
    }
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", argv[1], argv[2]);
    file_uri(resources, sizeof resources, argv[1], "/resources");
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmi2_host: cannot load %s: %s\n", path, dlerror());
        return 1;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init =
        (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");

    for (size_t j = 0; j < n_inst; j++) {
        snprintf(names[j], sizeof names[j], "host%zu", j + 1);
        cs[j] = instantiate(names[j], fmi2CoSimulation, argv[3], resources, &callbacks, fmi2False,
                            fmi2False);
        if (cs[j] == NULL) {
            fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
            return 1;
        }
    }
    for (size_t j = 0; j < n_inst; j++) {
        fmi2Component c = cs[j];
        if (n_set && !check(set_real(c, set_vr, n_set, set_value), "fmi2SetReal")) return 1;
        if (!check(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop), "fmi2SetupExperiment")) return 1;
        if (!check(enter(c), "fmi2EnterInitializationMode")) return 1;
        if (!check(exit_init(c), "fmi2ExitInitializationMode")) return 1;
    }
    n_steps = (long)(stop / step + 0.5);
    for (k = 0; k <= n_steps; k++) {
        double t_next = (double)k * step;
        printf("%.17g", k > 0 ? t_next : t);
        for (size_t j = 0; j < n_inst; j++) {
            fmi2Component c = cs[j];
            if (k > 0 && !check(do_step(c, t, step, fmi2True), "fmi2DoStep")) return 1;
            if (n_out && !check(get_real(c, out_vr, n_out, out_value), "fmi2GetReal")) return 1;
            for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        }
        putchar('\n');
        t = t_next;
    }
    for (size_t j = 0; j < n_inst; j++) {
        if (!check(terminate(cs[j]), "fmi2Terminate")) return 1;
        free_instance(cs[j]);
    }
    dlclose(lib);
    return 0;
}
