/*
 * sains FMI 2.0 status shim.
 *
 * pythonfmu 0.7 reports every Python exception as fmi2Fatal, although the
 * Python interpreter and the instance are intact: a bad parameter or a model
 * failure in a sains block is an fmi2Error (the instance cannot continue, the
 * host can free it and go on).  This library is the FMU's exported binary: it
 * loads pythonfmu's library (shipped beside it as <modelIdentifier>_pythonfmu.so),
 * forwards every fmi2 call, and reports fmi2Fatal from the Python layer as
 * fmi2Error.  It also gives the host logger a category when pythonfmu passes
 * NULL, and reports fatal log messages with the error status.
 *
 * Build (done by `orchestrate build`):
 *   gcc -shared -fPIC -O2 -I<fmi2 headers> sains_fmi_shim.c -o <modelIdentifier>.so -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define INNER_SUFFIX "_pythonfmu.so"

static void *inner = NULL;

/* Unload pythonfmu's library with the shim, as a host that unloads the FMU expects:
 * pythonfmu keeps per-load state that must not outlive the load. */
__attribute__((destructor)) static void unload_inner(void)
{
    if (inner) dlclose(inner);
    inner = NULL;
}

#define DECL(name) static name##TYPE *p_##name = NULL;
DECL(fmi2GetTypesPlatform) DECL(fmi2GetVersion) DECL(fmi2SetDebugLogging) DECL(fmi2Instantiate)
DECL(fmi2FreeInstance) DECL(fmi2SetupExperiment) DECL(fmi2EnterInitializationMode)
DECL(fmi2ExitInitializationMode) DECL(fmi2Terminate) DECL(fmi2Reset) DECL(fmi2GetReal) DECL(fmi2GetInteger)
DECL(fmi2GetBoolean) DECL(fmi2GetString) DECL(fmi2SetReal) DECL(fmi2SetInteger) DECL(fmi2SetBoolean)
DECL(fmi2SetString) DECL(fmi2GetFMUstate) DECL(fmi2SetFMUstate) DECL(fmi2FreeFMUstate)
DECL(fmi2SerializedFMUstateSize) DECL(fmi2SerializeFMUstate) DECL(fmi2DeSerializeFMUstate)
DECL(fmi2GetDirectionalDerivative) DECL(fmi2SetRealInputDerivatives) DECL(fmi2GetRealOutputDerivatives)
DECL(fmi2DoStep) DECL(fmi2CancelStep) DECL(fmi2GetStatus) DECL(fmi2GetRealStatus) DECL(fmi2GetIntegerStatus)
DECL(fmi2GetBooleanStatus) DECL(fmi2GetStringStatus)

static int load_inner(void)
{
    if (inner) return 1;
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) return 0;
    size_t n = strlen(info.dli_fname);
    char *path = malloc(n + sizeof(INNER_SUFFIX) + 1);
    if (!path) return 0;
    strcpy(path, info.dli_fname);
    char *dot = strrchr(path, '.');
    if (dot && strcmp(dot, ".so") == 0) *dot = '\0';
    strcat(path, INNER_SUFFIX);
    inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner) {
        fprintf(stderr, "sains shim: cannot load %s: %s\n", path, dlerror());
        free(path);
        return 0;
    }
    free(path);
#define RESOLVE(name) p_##name = (name##TYPE *)dlsym(inner, #name); if (!p_##name) return 0;
    RESOLVE(fmi2GetTypesPlatform) RESOLVE(fmi2GetVersion) RESOLVE(fmi2SetDebugLogging) RESOLVE(fmi2Instantiate)
    RESOLVE(fmi2FreeInstance) RESOLVE(fmi2SetupExperiment) RESOLVE(fmi2EnterInitializationMode)
    RESOLVE(fmi2ExitInitializationMode) RESOLVE(fmi2Terminate) RESOLVE(fmi2Reset) RESOLVE(fmi2GetReal)
    RESOLVE(fmi2GetInteger) RESOLVE(fmi2GetBoolean) RESOLVE(fmi2GetString) RESOLVE(fmi2SetReal)
    RESOLVE(fmi2SetInteger) RESOLVE(fmi2SetBoolean) RESOLVE(fmi2SetString) RESOLVE(fmi2GetFMUstate)
    RESOLVE(fmi2SetFMUstate) RESOLVE(fmi2FreeFMUstate) RESOLVE(fmi2SerializedFMUstateSize)
    RESOLVE(fmi2SerializeFMUstate) RESOLVE(fmi2DeSerializeFMUstate) RESOLVE(fmi2GetDirectionalDerivative)
    RESOLVE(fmi2SetRealInputDerivatives) RESOLVE(fmi2GetRealOutputDerivatives) RESOLVE(fmi2DoStep)
    RESOLVE(fmi2CancelStep) RESOLVE(fmi2GetStatus) RESOLVE(fmi2GetRealStatus) RESOLVE(fmi2GetIntegerStatus)
    RESOLVE(fmi2GetBooleanStatus) RESOLVE(fmi2GetStringStatus)
    return 1;
}

/* The instance: pythonfmu's component plus the host's callbacks. */
typedef struct {
    fmi2Component py;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
} Shim;

static fmi2Status S(fmi2Status s) { return s == fmi2Fatal ? fmi2Error : s; }
#define C(x) (((Shim *)(x))->py)

/* pythonfmu passes every message as the format string, without arguments: take it literally.
 * Pass it on as a format without arguments and with '%' doubled, so that a host logger that
 * formats (a C master) and one that cannot (fmpy's ctypes callback, which receives only this
 * argument) both get the text itself. */
static void shim_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    Shim *sh = (Shim *)env;
    char buf[8192];
    const char *m = message ? message : "";
    size_t j = 0;
    for (size_t i = 0; m[i] && j + 2 < sizeof buf; i++) {
        if (m[i] == '%') buf[j++] = '%';
        buf[j++] = m[i];
    }
    buf[j] = '\0';
    if (!category) category = status >= fmi2Error ? "logStatusError" : "logAll";
    if (sh && sh->host.logger)
        sh->host.logger(sh->host.componentEnvironment, name, S(status), category, buf);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    if (!load_inner()) return NULL;
    Shim *sh = calloc(1, sizeof(Shim));
    if (!sh) return NULL;
    if (cb) sh->host = *cb;
    sh->mine = sh->host;
    sh->mine.logger = shim_logger;
    sh->mine.componentEnvironment = sh;
    sh->py = p_fmi2Instantiate(name, type, guid, resources, &sh->mine, visible, loggingOn);
    if (!sh->py) { free(sh); return NULL; }
    return sh;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    p_fmi2FreeInstance(C(c));
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{ return S(p_fmi2SetDebugLogging(C(c), on, n, cats)); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{ return S(p_fmi2SetupExperiment(C(c), td, tol, t0, sd, t1)); }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return S(p_fmi2EnterInitializationMode(C(c))); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return S(p_fmi2ExitInitializationMode(C(c))); }
fmi2Status fmi2Terminate(fmi2Component c) { return S(p_fmi2Terminate(C(c))); }
fmi2Status fmi2Reset(fmi2Component c) { return S(p_fmi2Reset(C(c))); }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{ return S(p_fmi2GetReal(C(c), vr, n, v)); }
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ return S(p_fmi2GetInteger(C(c), vr, n, v)); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ return S(p_fmi2GetBoolean(C(c), vr, n, v)); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ return S(p_fmi2GetString(C(c), vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{ return S(p_fmi2SetReal(C(c), vr, n, v)); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ return S(p_fmi2SetInteger(C(c), vr, n, v)); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ return S(p_fmi2SetBoolean(C(c), vr, n, v)); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ return S(p_fmi2SetString(C(c), vr, n, v)); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { return S(p_fmi2GetFMUstate(C(c), s)); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { return S(p_fmi2SetFMUstate(C(c), s)); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { return S(p_fmi2FreeFMUstate(C(c), s)); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ return S(p_fmi2SerializedFMUstateSize(C(c), s, n)); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ return S(p_fmi2SerializeFMUstate(C(c), s, b, n)); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ return S(p_fmi2DeSerializeFMUstate(C(c), b, n, s)); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{ return S(p_fmi2GetDirectionalDerivative(C(c), u, nu, z, nz, dv, dz)); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ return S(p_fmi2SetRealInputDerivatives(C(c), vr, n, order, v)); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ return S(p_fmi2GetRealOutputDerivatives(C(c), vr, n, order, v)); }
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noPrior)
{ return S(p_fmi2DoStep(C(c), t, h, noPrior)); }
fmi2Status fmi2CancelStep(fmi2Component c) { return S(p_fmi2CancelStep(C(c))); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return S(p_fmi2GetStatus(C(c), k, v)); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { return S(p_fmi2GetRealStatus(C(c), k, v)); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ return S(p_fmi2GetIntegerStatus(C(c), k, v)); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ return S(p_fmi2GetBooleanStatus(C(c), k, v)); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ return S(p_fmi2GetStringStatus(C(c), k, v)); }
