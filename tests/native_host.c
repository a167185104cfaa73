/*
 * A minimal native FMI 2.0 co-simulation host (no Python in the process), for tests/test_native_host.py.
 *
 *   native_host UNZIPPED_DIR MODEL_IDENTIFIER GUID [STEPS [STEP_SIZE [REAL_VRS]]]
 *
 * dlopen(binaries/linux64/<id>.so, RTLD_NOW | RTLD_LOCAL), fmi2Instantiate (loggingOn), setup experiment,
 * enter/exit initialisation, STEPS doSteps, read the Real value references REAL_VRS ("0,3,7"), terminate,
 * free, dlclose.  Log messages go to stdout as "LOG <status> <category>: <message>"; "DIRECT 1" if the sains
 * shim serves the instance's gets and sets from the block's stores (sains_shim_direct).  Exit status: 0 if every
 * call returned fmi2OK/fmi2Warning, 3 if fmi2Instantiate returned NULL, 4 if a call failed, 2 on usage/load.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    va_list ap;
    va_start(ap, message);
    printf("LOG %d %s %s: ", (int)status, name ? name : "?", category ? category : "-");
    vprintf(message ? message : "", ap);
    printf("\n");
    fflush(stdout);
    va_end(ap);
}

#define GET(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { printf("MISSING %s\n", #name); return 2; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ > fmi2Warning) { printf("FAILED %s -> %d\n", #call, s_); \
    fflush(stdout); return 4; } } while (0)

int main(int argc, char **argv)
{
    if (argc < 4) { fprintf(stderr, "usage: %s DIR MODEL_IDENTIFIER GUID [STEPS [STEP_SIZE [REAL_VRS]]]\n", argv[0]); return 2; }
    const char *dir = argv[1], *ident = argv[2], *guid = argv[3];
    int steps = argc > 4 ? atoi(argv[4]) : 100;
    double h = argc > 5 ? atof(argv[5]) : 0.1;
    char path[4096], res[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, ident);
    snprintf(res, sizeof res, "file://%s/resources", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("DLOPEN %s\n", dlerror()); return 2; }
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) printf("PYTHON IN PROCESS BEFORE INSTANTIATE\n");
    GET(fmi2Instantiate) GET(fmi2SetupExperiment) GET(fmi2EnterInitializationMode) GET(fmi2ExitInitializationMode)
    GET(fmi2DoStep) GET(fmi2GetReal) GET(fmi2Terminate) GET(fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", fmi2CoSimulation, guid, res, &cb, fmi2False, fmi2True);
    if (!c) { printf("INSTANTIATE NULL\n"); fflush(stdout); return 3; }
    int (*direct)(fmi2Component) = (int (*)(fmi2Component))dlsym(lib, "sains_shim_direct"); /* optional */
    if (direct) printf("DIRECT %d\n", direct(c));
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    double t = 0.0;
    for (int k = 0; k < steps; k++) {
        CHECK(fmi2DoStep(c, t, h, fmi2True));
        t = (k + 1) * h; /* as fmpy does: no accumulated rounding */
    }
    for (const char *p = argc > 6 ? argv[6] : ""; *p;) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(p, (char **)&p, 10);
        fmi2Real v;
        CHECK(fmi2GetReal(c, &vr, 1, &v));
        printf("REAL %u %.17g\n", vr, v);
        if (*p == ',') p++; else break;
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    dlclose(lib);
    printf("DONE %d steps t=%g\n", steps, t);
    fflush(stdout);
    return 0;
}
