/*
 * fmi2_host: a minimal FMI 2.0 co-simulation host in C, with no Python in it.
 *
 * It proves that an FMU loads and runs in a non-Python process the way OpenModelica, Simulink or
 * any C program would load it (dlopen of binaries/<platform>/<id>.so), and prints the results:
 *
 *   fmi2_host DIR ID GUID STOP STEP [set VR VALUE]... [out VR]...
 *
 * DIR is an extracted FMU, ID its modelIdentifier, GUID its guid. Real variables only: "set"
 * gives a start value before initialisation, "out" a value reference to print. Output: one CSV
 * row per step, "time,out1,out2,...". Exit status 0 on success, 1 on any failure (message on
 * stderr). `kneecosim doctor --check` uses it on a pythonfmu FMU to check the settings it prints.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_VARS 256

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
    size_t n_set = 0, n_out = 0;
    double stop, step, t = 0.0;
    long n_steps, k;
    void *lib;
    fmi2Component c;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

    if (argc < 6) {
        fprintf(stderr, "usage: %s DIR ID GUID STOP STEP [set VR VALUE]... [out VR]...\n", argv[0]);
        return 1;
    }
    stop = atof(argv[4]);
    step = atof(argv[5]);
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "set") == 0 && i + 2 < argc && n_set < MAX_VARS) {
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
    snprintf(resources, sizeof resources, "file://%s/resources", argv[1]);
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

    c = instantiate("host", fmi2CoSimulation, argv[3], resources, &callbacks, fmi2False, fmi2False);
    if (c == NULL) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 1;
    }
    if (n_set && !check(set_real(c, set_vr, n_set, set_value), "fmi2SetReal")) return 1;
    if (!check(setup(c, fmi2False, 0.0, 0.0, fmi2True, stop), "fmi2SetupExperiment")) return 1;
    if (!check(enter(c), "fmi2EnterInitializationMode")) return 1;
    if (!check(exit_init(c), "fmi2ExitInitializationMode")) return 1;
    n_steps = (long)(stop / step + 0.5);
    for (k = 0; k <= n_steps; k++) {
        if (k > 0) {
            if (!check(do_step(c, t, step, fmi2True), "fmi2DoStep")) return 1;
            t = (double)k * step;
        }
        if (n_out && !check(get_real(c, out_vr, n_out, out_value), "fmi2GetReal")) return 1;
        printf("%.17g", t);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        putchar('\n');
    }
    terminate(c);
    free_instance(c);
    return 0;
}
