/*
 * fmi3_host: a minimal FMI 3.0 co-simulation host in C, with no Python in it.
 *
 * It proves that an FMU loads and runs in a non-Python process the way OpenModelica, Simulink or
 * any C program would load it (dlopen of binaries/<platform>/<id>.so), and prints the results:
 *
 *   fmi3_host DIR ID TOKEN STOP STEP [instances N] [set VR VALUE]... [out VR]...
 *
 * DIR is an extracted FMU, ID its modelIdentifier, TOKEN its instantiationToken. Real variables only: "set"
 * gives a start value before initialisation, "out" a value reference to print; "instances N"
 * runs N instances of the FMU side by side in this process. Output: one CSV row per step,
 * "time,out1,out2,..." (instance 1's outputs, then instance 2's ...). Each instance logs under
 * its own name (host1, host2, ...). Exit status 0 on success, 1 on any failure (message on
 * stderr). `kneecosim doctor` and the tests run every FMU in it with an empty environment.
 * fmi2_host.c is the same host for FMI 2.0.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define MAX_VARS 256
#define MAX_INSTANCES 8

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    fprintf(stderr, "[%s|%d|%s] %s\n", env ? (const char *)env : "", (int)status,
            category ? category : "", message ? message : "");
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (f == NULL) {
        fprintf(stderr, "fmi3_host: the FMU does not export %s\n", name);
        exit(1);
    }
    return f;
}

static int check(fmi3Status status, const char *call) {
    if (status > fmi3Warning) {
        fprintf(stderr, "fmi3_host: %s returned status %d\n", call, (int)status);
        return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    char path[4096], resources[4096];
    fmi3ValueReference set_vr[MAX_VARS], out_vr[MAX_VARS];
    fmi3Float64 set_value[MAX_VARS], out_value[MAX_VARS];
    size_t n_set = 0, n_out = 0, n_inst = 1;
    char names[MAX_INSTANCES][16];
    double stop, step, t = 0.0;
    long n_steps, k;
    void *lib;
    fmi3Instance cs[MAX_INSTANCES];
    fmi3Boolean event, terminate_flag, early;
    fmi3Float64 last;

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
                fprintf(stderr, "fmi3_host: instances must be 1..%d\n", MAX_INSTANCES);
                return 1;
            }
        } else if (strcmp(argv[i], "set") == 0 && i + 2 < argc && n_set < MAX_VARS) {
            set_vr[n_set] = (fmi3ValueReference)strtoul(argv[i + 1], NULL, 10);
            set_value[n_set++] = strtod(argv[i + 2], NULL);
            i += 2;
        } else if (strcmp(argv[i], "out") == 0 && i + 1 < argc && n_out < MAX_VARS) {
            out_vr[n_out++] = (fmi3ValueReference)strtoul(argv[++i], NULL, 10);
        } else {
            fprintf(stderr, "fmi3_host: bad argument '%s'\n", argv[i]);
            return 1;
        }
    }
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", argv[1], argv[2]);
    snprintf(resources, sizeof resources, "%s/resources/", argv[1]); /* a path in FMI 3 */
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "fmi3_host: cannot load %s: %s\n", path, dlerror());
        return 1;
    }
    fmi3InstantiateCoSimulationTYPE *instantiate =
        (fmi3InstantiateCoSimulationTYPE *)symbol(lib, "fmi3InstantiateCoSimulation");
    fmi3EnterInitializationModeTYPE *enter =
        (fmi3EnterInitializationModeTYPE *)symbol(lib, "fmi3EnterInitializationMode");
    fmi3ExitInitializationModeTYPE *exit_init =
        (fmi3ExitInitializationModeTYPE *)symbol(lib, "fmi3ExitInitializationMode");
    fmi3SetFloat64TYPE *set_real = (fmi3SetFloat64TYPE *)symbol(lib, "fmi3SetFloat64");
    fmi3GetFloat64TYPE *get_real = (fmi3GetFloat64TYPE *)symbol(lib, "fmi3GetFloat64");
    fmi3DoStepTYPE *do_step = (fmi3DoStepTYPE *)symbol(lib, "fmi3DoStep");
    fmi3TerminateTYPE *terminate = (fmi3TerminateTYPE *)symbol(lib, "fmi3Terminate");
    fmi3FreeInstanceTYPE *free_instance = (fmi3FreeInstanceTYPE *)symbol(lib, "fmi3FreeInstance");

    for (size_t j = 0; j < n_inst; j++) {
        snprintf(names[j], sizeof names[j], "host%zu", j + 1);
        cs[j] = instantiate(names[j], argv[3], resources, fmi3False, fmi3False, fmi3False,
                            fmi3False, NULL, 0, names[j], logger, NULL);
        if (cs[j] == NULL) {
            fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation failed\n");
            return 1;
        }
    }
    for (size_t j = 0; j < n_inst; j++) {
        fmi3Instance c = cs[j];
        if (n_set && !check(set_real(c, set_vr, n_set, set_value, n_set), "fmi3SetFloat64"))
            return 1;
        if (!check(enter(c, fmi3False, 0.0, 0.0, fmi3True, stop), "fmi3EnterInitializationMode"))
            return 1;
        if (!check(exit_init(c), "fmi3ExitInitializationMode")) return 1;
    }
    n_steps = (long)(stop / step + 0.5);
    for (k = 0; k <= n_steps; k++) {
        double t_next = (double)k * step;
        printf("%.17g", k > 0 ? t_next : t);
        for (size_t j = 0; j < n_inst; j++) {
            fmi3Instance c = cs[j];
            if (k > 0 && !check(do_step(c, t, step, fmi3True, &event, &terminate_flag, &early,
                                        &last), "fmi3DoStep"))
                return 1;
            if (k > 0 && terminate_flag) {
                fprintf(stderr, "fmi3_host: the FMU asked to terminate at t=%g\n", last);
                return 1;
            }
            if (n_out && !check(get_real(c, out_vr, n_out, out_value, n_out), "fmi3GetFloat64"))
                return 1;
            for (size_t i = 0; i < n_out; i++) printf(",%.17g", out_value[i]);
        }
        putchar('\n');
        t = t_next;
    }
    for (size_t j = 0; j < n_inst; j++) {
        if (!check(terminate(cs[j]), "fmi3Terminate")) return 1;
        free_instance(cs[j]);
    }
    dlclose(lib);
    return 0;
}
