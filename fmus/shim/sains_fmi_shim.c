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
 * NULL, and reports fatal log messages with the error status.  It serves
 * fmi2Get/Set of Reals, Integers and Booleans straight from the block's stores
 * when the slave has attached them ("Direct access", below), since pythonfmu's
 * conversion to Python objects and back was most of an FMI call's cost.
 *
 * Native hosts.  pythonfmu's library does not link libpython: it expects the
 * host process to contain an initialised Python.  When the process has none
 * (no Py_IsInitialized visible through RTLD_DEFAULT, or it returns 0), the shim
 * starts one before it loads pythonfmu's library:
 *   1. the interpreter: $SAINS_FMU_PYTHON (a python executable), else the one
 *      that built the FMU (python= in resources/sains_fmu.txt) if it exists,
 *      else python3 on PATH;
 *   2. it runs that interpreter once (-c) to learn its shared libpython, its
 *      sys.path and whether the distributions of resources/requirements.txt
 *      are installed;
 *   3. dlopen(libpython, RTLD_NOW | RTLD_GLOBAL), so that pythonfmu's library
 *      resolves its Py* symbols; Py_SetProgramName(that executable) (a venv is
 *      found through its pyvenv.cfg), Py_InitializeEx(0) (no signal handlers),
 *      sys.path set to the probed list, and the GIL released.
 * That interpreter is never finalised: pythonfmu sees it initialised and does
 * not finalise it either, and finalising an interpreter with numpy/scipy loaded
 * from a library destructor crashed hosts at exit (measured: 8 of 10 runs of
 * the vehicle and EKF FMUs segfaulted at exit with libpython preloaded).
 * After each instantiation the shim also resets pythonfmu's static interpreter
 * guard, which pythonfmu's own exit code would otherwise release twice (see
 * fmi2Instantiate).  Every failure is reported
 * through the host's FMI logger (one sentence, fmi2Error) and fmi2Instantiate
 * returns NULL.  In a Python host nothing of this runs.
 *
 * Build (done by `orchestrate build`):
 *   gcc -shared -fPIC -O2 -I<fmi2 headers> sains_fmi_shim.c -o <modelIdentifier>.so -ldl
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
#include <wchar.h>

extern char **environ;

#include "fmi2Functions.h"

#define INNER_SUFFIX "_pythonfmu.so"

static void *inner = NULL;
typedef void (*ResetFn)(void);
static ResetFn p_reset_pystate = NULL; /* pythonfmu's finalizePythonInterpreter (optional) */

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

static int load_inner(char *err, size_t errlen)
{
    if (inner) return 1;
    Dl_info info;
    if (!dladdr((void *)&load_inner, &info) || !info.dli_fname) {
        snprintf(err, errlen, "sains shim: cannot find the FMU binary's own path (dladdr failed)");
        return 0;
    }
    size_t n = strlen(info.dli_fname);
    char *path = malloc(n + sizeof(INNER_SUFFIX) + 1);
    if (!path) { snprintf(err, errlen, "sains shim: out of memory"); return 0; }
    strcpy(path, info.dli_fname);
    char *dot = strrchr(path, '.');
    if (dot && strcmp(dot, ".so") == 0) *dot = '\0';
    strcat(path, INNER_SUFFIX);
    inner = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!inner) {
        snprintf(err, errlen, "cannot load pythonfmu's library %s (%s): the FMU's Python is not usable; "
                 "set SAINS_FMU_PYTHON to a python executable with a shared libpython", path, dlerror());
        free(path);
        return 0;
    }
    free(path);
#define RESOLVE(name) p_##name = (name##TYPE *)dlsym(inner, #name); \
    if (!p_##name) { snprintf(err, errlen, "pythonfmu's library lacks %s", #name); dlclose(inner); inner = NULL; return 0; }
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
    p_reset_pystate = (ResetFn)dlsym(inner, "finalizePythonInterpreter");
    return 1;
}

/* ---- starting Python in a process that has none (native hosts) ------------------------------ */

#include <pthread.h>

static pthread_mutex_t py_lock = PTHREAD_MUTEX_INITIALIZER;
static int py_ready = 0; /* 1: the process has an initialised Python */

/* The probe: run once in the chosen interpreter (argv[1]: requirements.txt, may be absent). */
static const char PROBE[] =
    "import os, sys, sysconfig\n"
    "v = sysconfig.get_config_var\n"
    "libs = []\n"
    "names = [n for n in (v('LDLIBRARY'), v('INSTSONAME')) if n and '.so' in n]\n"
    "dirs = [v('LIBDIR'), v('LIBPL'), os.path.join(sys.base_prefix, 'lib')]\n"
    "if v('MULTIARCH'): dirs += [os.path.join('/usr/lib', v('MULTIARCH')), os.path.join('/lib', v('MULTIARCH'))]\n"
    "for d in dirs:\n"
    "    for n in names:\n"
    "        if d and os.path.isfile(os.path.join(d, n)): libs.append(os.path.join(d, n))\n"
    "libs += names\n"
    "print('version=%d.%d' % sys.version_info[:2])\n"
    "print('shared=%s' % v('Py_ENABLE_SHARED'))\n"
    "for l in dict.fromkeys(libs): print('lib=' + l)\n"
    "print('exe=' + sys.executable)\n"
    "for p in sys.path[1:]:\n"
    "    if p and '\\n' not in p: print('path=' + p)\n"
    "import importlib.metadata as md\n"
    "try:\n"
    "    reqs = open(sys.argv[1]).read().split()\n"
    "except (IndexError, OSError):\n"
    "    reqs = []\n"
    "for r in reqs:\n"
    "    name = r.split('==')[0].split('>=')[0].strip()\n"
    "    try: md.version(name)\n"
    "    except md.PackageNotFoundError: print('missing=' + name)\n"
    "print('end=1')\n";

#define MAXLIBS 8
#define OUTMAX 65536
typedef struct {
    char exe[4096];
    char version[32];
    char *libs[MAXLIBS];
    int nlibs;
    char paths[OUTMAX]; /* sys.path, '\n'-separated */
    char missing[1024];
    int complete;
} Probe;

static int is_executable(const char *p) {
    struct stat st;
    return p && *p && stat(p, &st) == 0 && S_ISREG(st.st_mode) && access(p, X_OK) == 0;
}

/* file:///a/b, file:/a/b, file://localhost/a/b -> /a/b (percent-decoded) */
static void uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri ? uri : "";
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    size_t j = 0;
    for (; *p && j + 1 < n; p++) {
        if (*p == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[j++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else out[j++] = *p;
    }
    while (j > 1 && out[j - 1] == '/') j--;
    out[j] = '\0';
}

/* KEY= from resources/sains_fmu.txt */
static int fmu_record(const char *res, const char *key, char *out, size_t n) {
    char path[4200];
    snprintf(path, sizeof path, "%s/sains_fmu.txt", res);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    char line[4200];
    size_t kl = strlen(key);
    int ok = 0;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, key, kl) == 0 && line[kl] == '=') {
            line[strcspn(line, "\r\n")] = '\0';
            snprintf(out, n, "%s", line + kl + 1);
            ok = 1;
        }
    }
    fclose(f);
    return ok;
}

static int python_on_path(char *out, size_t n) {
    const char *path = getenv("PATH");
    if (!path) return 0;
    const char *p = path;
    while (*p) {
        size_t len = strcspn(p, ":");
        if (len) {
            snprintf(out, n, "%.*s/python3", (int)len, p);
            if (is_executable(out)) return 1;
        }
        p += len;
        if (*p == ':') p++;
    }
    return 0;
}

/* Run the probe; 1 on success.  err gets one sentence on failure. */
static int run_probe(const char *python, const char *res, Probe *pr, char *err, size_t errlen) {
    char reqs[4200];
    snprintf(reqs, sizeof reqs, "%s/requirements.txt", res);
    int fd[2];
    if (pipe(fd)) { snprintf(err, errlen, "cannot create a pipe to run %s (%s)", python, strerror(errno)); return 0; }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 2);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    char *argv[] = {(char *)python, "-c", (char *)PROBE, reqs, NULL};
    pid_t pid;
    int rc = posix_spawn(&pid, python, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc) {
        close(fd[0]);
        snprintf(err, errlen, "cannot run the Python %s (%s): set SAINS_FMU_PYTHON to a working python executable",
                 python, strerror(rc));
        return 0;
    }
    static char buf[OUTMAX];
    size_t used = 0;
    ssize_t got;
    while ((got = read(fd[0], buf + used, sizeof buf - 1 - used)) > 0 || (got < 0 && errno == EINTR))
        if (got > 0) used += (size_t)got;
    close(fd[0]);
    buf[used] = '\0';
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {}
    memset(pr, 0, sizeof *pr);
    char other[600] = "";
    size_t pl = 0;
    for (char *line = strtok(buf, "\n"); line; line = strtok(NULL, "\n")) {
        if (strncmp(line, "lib=", 4) == 0 && pr->nlibs < MAXLIBS) pr->libs[pr->nlibs++] = strdup(line + 4);
        else if (strncmp(line, "exe=", 4) == 0) snprintf(pr->exe, sizeof pr->exe, "%s", line + 4);
        else if (strncmp(line, "version=", 8) == 0) snprintf(pr->version, sizeof pr->version, "%s", line + 8);
        else if (strncmp(line, "path=", 5) == 0) {
            size_t l = strlen(line + 5);
            if (pl + l + 2 < sizeof pr->paths) { memcpy(pr->paths + pl, line + 5, l); pl += l; pr->paths[pl++] = '\n'; }
        } else if (strncmp(line, "missing=", 8) == 0) {
            size_t m = strlen(pr->missing);
            snprintf(pr->missing + m, sizeof pr->missing - m, "%s%s", m ? ", " : "", line + 8);
        } else if (strcmp(line, "end=1") == 0) pr->complete = 1;
        else if (strncmp(line, "shared=", 7) != 0) snprintf(other, sizeof other, "%s", line); /* last stray line */
    }
    pr->paths[pl] = '\0';
    if (!WIFEXITED(status) || WEXITSTATUS(status) || !pr->complete) {
        snprintf(err, errlen, "the Python %s failed to describe itself (%s%s): set SAINS_FMU_PYTHON to a working "
                 "python3 executable", python, other[0] ? "last output: " : "exit status ", other[0] ? other : "nonzero");
        return 0;
    }
    if (!pr->exe[0]) snprintf(pr->exe, sizeof pr->exe, "%s", python);
    return 1;
}

typedef int (*IntVoidFn)(void);
typedef void (*InitExFn)(int);
typedef void (*SetNameFn)(const wchar_t *);
typedef wchar_t *(*DecodeFn)(const char *, size_t *);
typedef int (*RunFn)(const char *);
typedef void *(*SaveFn)(void);

/* Make sure the process has an initialised Python; 1 if so.  err: one sentence on failure. */
static int ensure_python(const char *resources_uri, char *err, size_t errlen) {
    pthread_mutex_lock(&py_lock);
    if (py_ready) { pthread_mutex_unlock(&py_lock); return 1; }
    int ok = 0;
    IntVoidFn is_init = (IntVoidFn)dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (is_init && is_init()) { py_ready = 1; pthread_mutex_unlock(&py_lock); return 1; } /* a Python host */

    char res[4096], python[4096], via[64];
    uri_to_path(resources_uri, res, sizeof res);
    const char *env = getenv("SAINS_FMU_PYTHON");
    if (env && *env) {
        if (!is_executable(env)) {
            snprintf(err, errlen, "SAINS_FMU_PYTHON=%s is not an executable file: set it to a python executable "
                     "that has the packages of %s/requirements.txt, or unset it", env, res);
            goto out;
        }
        snprintf(python, sizeof python, "%s", env);
        snprintf(via, sizeof via, "SAINS_FMU_PYTHON");
    } else if (fmu_record(res, "python", python, sizeof python) && is_executable(python)) {
        snprintf(via, sizeof via, "the interpreter that built the FMU");
    } else if (python_on_path(python, sizeof python)) {
        snprintf(via, sizeof via, "python3 on PATH");
    } else {
        snprintf(err, errlen, "this FMU needs a Python and the host process has none: set SAINS_FMU_PYTHON to a "
                 "python executable that has the packages of %s/requirements.txt, or put such a python3 on PATH", res);
        goto out;
    }
    static Probe pr;
    if (!run_probe(python, res, &pr, err, errlen)) goto out;
    if (pr.missing[0]) {
        snprintf(err, errlen, "the Python %s (%s) lacks %s, listed in %s/requirements.txt: run '%s -m pip install -r "
                 "%s/requirements.txt', or set SAINS_FMU_PYTHON to a python executable that has them",
                 python, via, pr.missing, res, python, res);
        goto out;
    }
    void *lib = NULL;
    if (is_init) lib = RTLD_DEFAULT; /* libpython is loaded (e.g. preloaded) but not initialised */
    else {
        char tried[2048] = "";
        for (int i = 0; i < pr.nlibs && !lib; i++) {
            lib = dlopen(pr.libs[i], RTLD_NOW | RTLD_GLOBAL);
            if (!lib) {
                size_t t = strlen(tried);
                snprintf(tried + t, sizeof tried - t, "%s%s", t ? ", " : "", pr.libs[i]);
            }
        }
        if (!lib) {
            snprintf(err, errlen, "the Python %s (%s, version %s) has no loadable shared libpython (tried: %s): use a "
                     "Python built with --enable-shared or install its libpython package (Debian: libpython%s), "
                     "and point SAINS_FMU_PYTHON at it", python, via, pr.version, tried[0] ? tried : "none found",
                     pr.version);
            goto out;
        }
    }
    InitExFn init = (InitExFn)dlsym(lib, "Py_InitializeEx");
    SetNameFn set_name = (SetNameFn)dlsym(lib, "Py_SetProgramName");
    DecodeFn decode = (DecodeFn)dlsym(lib, "Py_DecodeLocale");
    RunFn run = (RunFn)dlsym(lib, "PyRun_SimpleString");
    SaveFn save = (SaveFn)dlsym(lib, "PyEval_SaveThread");
    is_init = (IntVoidFn)dlsym(lib, "Py_IsInitialized");
    if (!init || !set_name || !decode || !run || !save || !is_init) {
        snprintf(err, errlen, "the libpython of %s (version %s) lacks the embedding functions this FMU uses "
                 "(Py_SetProgramName was removed in Python 3.13): set SAINS_FMU_PYTHON to a Python 3.11 or 3.12",
                 python, pr.version);
        goto out;
    }
    static wchar_t *program = NULL; /* must outlive the interpreter: never freed */
    program = decode(pr.exe, NULL);
    if (program) set_name(program);
    init(0); /* no signal handlers: the host owns them */
    if (!is_init()) {
        snprintf(err, errlen, "Python %s (%s) failed to initialise", python, via);
        goto out;
    }
    /* sys.path exactly as the interpreter has it (hex: no quoting problems) */
    size_t n = strlen(pr.paths);
    char *code = malloc(2 * n + 256);
    if (code) {
        int k = sprintf(code, "import os, sys\nsys.path[:] = [p for p in os.fsdecode(bytes.fromhex('");
        for (size_t i = 0; i < n; i++) k += sprintf(code + k, "%02x", (unsigned char)pr.paths[i]);
        sprintf(code + k, "')).split('\\n') if p]\n");
        if (run(code)) {
            free(code);
            snprintf(err, errlen, "Python %s (%s) initialised but setting its sys.path failed", python, via);
            save();
            goto out;
        }
        free(code);
    }
    save(); /* release the GIL: pythonfmu takes it with PyGILState_Ensure on every call */
    py_ready = 1;
    ok = 1;
out:
    pthread_mutex_unlock(&py_lock);
    return ok;
}

/* The block's stores, for fmi2Get/Set straight from C (see "Direct access" below). */
typedef struct {
    double *r;            /* the block's Real store (a float64 numpy array's data) */
    size_t nr;
    int64_t *i;           /* its Integer and Boolean store (int64) */
    size_t ni;
    size_t nvr;           /* value references 0 .. nvr-1 */
    unsigned char *kind;  /* per value reference: 'r', 'i', 'b', or 0 (a String: never direct) */
    unsigned char *plain; /* 1: may be set directly (not a parameter: those go through Python's checks) */
    int64_t *slot;        /* index into r (kind 'r') or i ('i', 'b') */
} Direct;

/* The instance: pythonfmu's component plus the host's callbacks. */
typedef struct {
    fmi2Component py;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    Direct *direct;       /* NULL: every call goes to pythonfmu */
    void *step;           /* the slave's direct step function (a Python callable the slave keeps), or NULL */
    double last_ok_s;     /* the end of the last step the shim made directly */
    int direct_last;      /* 1: the last successful step was the shim's (fmi2LastSuccessfulTime is last_ok_s) */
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

/* ---- Direct access -------------------------------------------------------------------------
 * pythonfmu turns every fmi2Get/Set into a Python call that builds a list of Python objects
 * and converts them back (measured: 8-33 us per call for the filter's 26-37 values, against
 * 0.1 us for the copy itself).  The sains shell's get_real/set_real and friends only copy
 * between the host's array and the block's stores (sains.block: one float64 and one int64
 * numpy array, allocated once per instance and only ever written in place), so the shim does
 * that copy itself:
 *   - while this shim instantiates (or resets) an instance, the slave's constructor calls
 *     sains_shim_attach (through ctypes, on this thread) with the stores' addresses and, per
 *     value reference, its kind, its slot and whether it may be set directly;
 *   - fmi2GetReal/Integer/Boolean of valid references of the right kind, and fmi2Set* of
 *     valid references that are not parameters, are then served here, without the GIL, with
 *     the conversions of the Python path (Integer: the int64 cast to fmi2Integer; Boolean:
 *     nonzero is fmi2True; a Boolean set stores 1 or 0);
 *   - anything else (a bad reference, a wrong type, a parameter with its checks and retuning,
 *     Strings) goes to pythonfmu as before, with the same messages.
 * The slave keeps the stores alive as long as the instance; fmi2Reset makes a new slave, so
 * the shim forgets the old addresses first.  Results are bit for bit those of the Python path. */
static __thread Shim *attaching = NULL; /* the instance whose slave is being constructed on this thread */

static void direct_free(Shim *sh)
{
    Direct *d = sh->direct;
    sh->direct = NULL;
    sh->step = NULL;
    if (!d) return;
    free(d->kind);
    free(d->plain);
    free(d->slot);
    free(d);
}

/* Called by the slave's constructor (fmus/sains_fmi.py).  Returns 1 if the instance now serves its
 * values directly, 0 if not (no instantiation in progress on this thread, or tables out of range). */
int sains_shim_attach(double *r, size_t nr, int64_t *i, size_t ni, size_t nvr, const unsigned char *kind,
                      const unsigned char *plain, const int64_t *slot)
{
    Shim *sh = attaching;
    if (!sh || sh->direct || (nvr && (!kind || !plain || !slot)) || (nr && !r) || (ni && !i)) return 0;
    for (size_t k = 0; k < nvr; k++) {
        if (kind[k] == 'r' && (slot[k] < 0 || (size_t)slot[k] >= nr)) return 0;
        if ((kind[k] == 'i' || kind[k] == 'b') && (slot[k] < 0 || (size_t)slot[k] >= ni)) return 0;
    }
    Direct *d = calloc(1, sizeof(Direct));
    if (!d) return 0;
    d->kind = malloc(nvr ? nvr : 1);
    d->plain = malloc(nvr ? nvr : 1);
    d->slot = malloc((nvr ? nvr : 1) * sizeof(int64_t));
    if (!d->kind || !d->plain || !d->slot) {
        free(d->kind); free(d->plain); free(d->slot); free(d);
        return 0;
    }
    if (nvr) {
        memcpy(d->plain, plain, nvr);
        memcpy(d->slot, slot, nvr * sizeof(int64_t));
        for (size_t k = 0; k < nvr; k++)
            d->kind[k] = (kind[k] == 'r' || kind[k] == 'i' || kind[k] == 'b') ? kind[k] : 0;
    }
    d->r = r; d->nr = nr; d->i = i; d->ni = ni; d->nvr = nvr;
    sh->direct = d;
    return 1;
}

/* 1 if the instance's Real, Integer and Boolean values are served by the shim (for tests and tools). */
int sains_shim_direct(fmi2Component c) { return c && ((Shim *)c)->direct ? 1 : 0; }

/* ---- Direct steps ---------------------------------------------------------------------------
 * pythonfmu's fmi2DoStep calls the slave's do_step by name with a format string, then builds three
 * strings to look at the log queue (measured: 2.2-3.7 us a step above the slave's own call, against
 * 0.3 us for the call itself; 5.5 steps of six FMUs a communication step).  The slave hands the shim a
 * step function (SainsSlave._step_direct, through sains_shim_attach_step while this shim instantiates
 * it, after its stores): the shim calls it with the GIL taken as pythonfmu takes it.  It returns 0 when
 * the block stepped, 1 when the step failed: the slave then holds the failure and has logged it, and
 * the shim passes the same call on to pythonfmu, whose doStep refuses a failed slave and reports the
 * messages and the failure as before (fmi2Error).  A call that does not reach the slave (the arguments
 * could not be made) goes to pythonfmu too.  The shim keeps the end of its last step for
 * fmi2GetRealStatus(fmi2LastSuccessfulTime), which pythonfmu sets in its own doStep (and keeps, as
 * pythonfmu does, through a failed step). */
typedef int (*GilEnsureFn)(void);
typedef void (*GilReleaseFn)(int);
typedef void *(*CallFunctionFn)(void *, const char *, ...);
typedef long (*AsLongFn)(void *);
typedef void (*DecRefFn)(void *);
typedef void (*ErrClearFn)(void);
static struct {
    GilEnsureFn ensure;
    GilReleaseFn release;
    CallFunctionFn call;
    AsLongFn as_long;
    DecRefFn decref;
    ErrClearFn clear;
} pyc;

/* The Python functions a direct step calls, from the process's interpreter: 1 if all are there. */
static int step_api(void)
{
    if (!pyc.ensure) {
        pyc.release = (GilReleaseFn)dlsym(RTLD_DEFAULT, "PyGILState_Release");
        pyc.call = (CallFunctionFn)dlsym(RTLD_DEFAULT, "PyObject_CallFunction");
        pyc.as_long = (AsLongFn)dlsym(RTLD_DEFAULT, "PyLong_AsLong");
        pyc.decref = (DecRefFn)dlsym(RTLD_DEFAULT, "Py_DecRef");
        pyc.clear = (ErrClearFn)dlsym(RTLD_DEFAULT, "PyErr_Clear");
        if (pyc.release && pyc.call && pyc.as_long && pyc.decref && pyc.clear)
            pyc.ensure = (GilEnsureFn)dlsym(RTLD_DEFAULT, "PyGILState_Ensure"); /* set last: the guard */
    }
    return pyc.ensure != NULL;
}

/* Called by the slave's constructor after sains_shim_attach, with its step function (a borrowed
 * reference: the slave keeps the object for as long as it lives).  Returns 1 if the shim now makes the
 * instance's steps, 0 if not (no instantiation in progress, no direct access, or no Python API). */
int sains_shim_attach_step(void *fn)
{
    Shim *sh = attaching;
    if (!sh || !sh->direct || sh->step || !fn || !step_api()) return 0;
    sh->step = fn;
    return 1;
}

/* 1 if the instance's steps are made by the shim's direct call (for tests and tools). */
int sains_shim_direct_step(fmi2Component c) { return c && ((Shim *)c)->step ? 1 : 0; }

/* The Direct tables if every reference is valid, of kind k, and (for a set) not a parameter. */
static Direct *direct_for(fmi2Component c, const fmi2ValueReference vr[], size_t n, unsigned char k, int set)
{
    Direct *d = c ? ((Shim *)c)->direct : NULL;
    if (!d || (n && !vr)) return NULL;
    for (size_t j = 0; j < n; j++) {
        fmi2ValueReference v = vr[j];
        if (v >= d->nvr || d->kind[v] != k || (set && !d->plain[v])) return NULL;
    }
    return d;
}

static fmi2Status null_values(fmi2Component c, const char *what)
{
    Shim *sh = (Shim *)c;
    shim_logger(sh, "", fmi2Error, "logStatusError", what);
    return fmi2Error;
}
#define VALUES_OR_ERROR(v, n, what) if ((n) && !(v)) return null_values(c, what " with a NULL value array")

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }


/* Forget this build's modules whose files are gone (an earlier copy of the FMU, unzipped into a
 * directory that was deleted, as fmpy's simulate_fmu does).  pythonfmu imports the slave module by
 * name: without this, the next instance gets the stale modules, whose function-level imports then
 * resolve to a mixture of old and new modules (measured: "body must be a sains.bodies.Body"). */
static void purge_stale_modules(const char *resources_uri)
{
    char res[4096], tag[64];
    uri_to_path(resources_uri, res, sizeof res);
    if (!fmu_record(res, "tag", tag, sizeof tag)) return;
    for (const char *p = tag; *p; p++)
        if (!((*p >= '0' && *p <= '9') || (*p >= 'a' && *p <= 'f'))) return; /* a hex tag only */
    GilEnsureFn ensure = (GilEnsureFn)dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    GilReleaseFn release = (GilReleaseFn)dlsym(RTLD_DEFAULT, "PyGILState_Release");
    RunFn run = (RunFn)dlsym(RTLD_DEFAULT, "PyRun_SimpleString");
    if (!ensure || !release || !run) return;
    char code[1024];
    snprintf(code, sizeof code,
             "__import__('builtins').exec(\"import os, sys\\n"
             "for k in [k for k, m in list(sys.modules.items()) if (k == 'sains_%s' or k.startswith('sains_%s.') "
             "or k.endswith('_%s')) and not os.path.exists(getattr(m, '__file__', None) or '')]:\\n"
             "    del sys.modules[k]\\n\", {})\n", tag, tag, tag);
    int g = ensure();
    run(code);
    release(g);
}

/* Report a failure of the shim itself through the host's logger (stderr if it has none). */
static void report(const fmi2CallbackFunctions *cb, fmi2String name, const char *msg)
{
    if (cb && cb->logger) {
        Shim tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.host = *cb;
        shim_logger(&tmp, name ? name : "", fmi2Error, "logStatusError", msg);
    } else {
        fprintf(stderr, "%s: %s\n", name ? name : "FMU", msg);
    }
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[4096] = "";
    if (!ensure_python(resources, err, sizeof err) || !load_inner(err, sizeof err)) {
        report(cb, name, err);
        return NULL;
    }
    purge_stale_modules(resources);
    Shim *sh = calloc(1, sizeof(Shim));
    if (!sh) { report(cb, name, "sains shim: out of memory"); return NULL; }
    if (cb) sh->host = *cb;
    sh->mine = sh->host;
    sh->mine.logger = shim_logger;
    sh->mine.componentEnvironment = sh;
    attaching = sh; /* the slave's constructor calls sains_shim_attach */
    sh->py = p_fmi2Instantiate(name, type, guid, resources, &sh->mine, visible, loggingOn);
    attaching = NULL;
    /* Exit-time heap corruption (measured: "corrupted double-linked list", rc 134, in 3 of 20 runs of
     * a six-FMU fmpy script; valgrind: an invalid read in finalizePythonInterpreter at exit).  pythonfmu
     * keeps its interpreter guard in a static std::shared_ptr.  Its library has GNU_UNIQUE symbols, so
     * dlclose never unloads it; at process exit the C++ static destructor frees the guard first
     * (__cxa_atexit), then the library's destructor finalizePythonInterpreter assigns to the destroyed
     * shared_ptr, releasing the freed control block again.  Reset the guard now, while it is alive:
     * the Python interpreter was initialised before (by the host or by ensure_python), so the guard
     * owns nothing and its destructor only joins pythonfmu's idle worker thread; at exit both
     * destructors then see an empty pointer.  pythonfmu makes a new guard at the next instantiation. */
    if (p_reset_pystate) p_reset_pystate();
    if (!sh->py) {
        direct_free(sh);
        free(sh);
        report(cb, name, "pythonfmu could not instantiate the model (see its messages, if logging was on): "
               "check that the FMU's Python has the packages of resources/requirements.txt");
        return NULL;
    }
    return sh;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (!c) return;
    p_fmi2FreeInstance(C(c));
    direct_free((Shim *)c);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[])
{ return S(p_fmi2SetDebugLogging(C(c), on, n, cats)); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1)
{ return S(p_fmi2SetupExperiment(C(c), td, tol, t0, sd, t1)); }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return S(p_fmi2EnterInitializationMode(C(c))); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return S(p_fmi2ExitInitializationMode(C(c))); }
fmi2Status fmi2Terminate(fmi2Component c) { return S(p_fmi2Terminate(C(c))); }
fmi2Status fmi2Reset(fmi2Component c)
{
    if (!c) return fmi2Error;
    Shim *sh = (Shim *)c;
    direct_free(sh); /* pythonfmu makes a new slave: its stores are new, and it attaches them */
    attaching = sh;
    fmi2Status s = S(p_fmi2Reset(sh->py));
    attaching = NULL;
    return s;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Direct *d = direct_for(c, vr, n, 'r', 0);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2GetReal");
        for (size_t j = 0; j < n; j++) v[j] = d->r[d->slot[vr[j]]];
        return fmi2OK;
    }
    return S(p_fmi2GetReal(C(c), vr, n, v));
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    Direct *d = direct_for(c, vr, n, 'i', 0);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2GetInteger");
        for (size_t j = 0; j < n; j++) v[j] = (fmi2Integer)d->i[d->slot[vr[j]]]; /* pythonfmu's cast */
        return fmi2OK;
    }
    return S(p_fmi2GetInteger(C(c), vr, n, v));
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    Direct *d = direct_for(c, vr, n, 'b', 0);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2GetBoolean");
        for (size_t j = 0; j < n; j++) v[j] = d->i[d->slot[vr[j]]] != 0 ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return S(p_fmi2GetBoolean(C(c), vr, n, v));
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ return S(p_fmi2GetString(C(c), vr, n, v)); }
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    Direct *d = direct_for(c, vr, n, 'r', 1);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2SetReal");
        for (size_t j = 0; j < n; j++) d->r[d->slot[vr[j]]] = v[j];
        return fmi2OK;
    }
    return S(p_fmi2SetReal(C(c), vr, n, v));
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{
    Direct *d = direct_for(c, vr, n, 'i', 1);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2SetInteger");
        for (size_t j = 0; j < n; j++) d->i[d->slot[vr[j]]] = (int64_t)v[j];
        return fmi2OK;
    }
    return S(p_fmi2SetInteger(C(c), vr, n, v));
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{
    Direct *d = direct_for(c, vr, n, 'b', 1);
    if (d) {
        VALUES_OR_ERROR(v, n, "fmi2SetBoolean");
        for (size_t j = 0; j < n; j++) d->i[d->slot[vr[j]]] = v[j] ? 1 : 0;
        return fmi2OK;
    }
    return S(p_fmi2SetBoolean(C(c), vr, n, v));
}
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
{
    Shim *sh = (Shim *)c;
    if (!sh) return fmi2Error;
    if (sh->step) { /* see "Direct steps" */
        int g = pyc.ensure();
        void *r = pyc.call(sh->step, "dd", (double)t, (double)h);
        long code = 1;
        if (r) {
            code = pyc.as_long(r);
            pyc.decref(r);
        }
        if (!r || code == -1) pyc.clear();
        pyc.release(g);
        if (r && code == 0) {
            sh->last_ok_s = t + h;
            sh->direct_last = 1;
            return fmi2OK;
        }
    }
    fmi2Status s = S(p_fmi2DoStep(sh->py, t, h, noPrior));
    if (s != fmi2Error) sh->direct_last = 0; /* pythonfmu made (or discarded) the step: its record is the newer */
    return s;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return S(p_fmi2CancelStep(C(c))); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return S(p_fmi2GetStatus(C(c), k, v)); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{
    if (c && v && k == fmi2LastSuccessfulTime && ((Shim *)c)->direct_last) {
        *v = ((Shim *)c)->last_ok_s;
        return fmi2OK;
    }
    return S(p_fmi2GetRealStatus(C(c), k, v));
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ return S(p_fmi2GetIntegerStatus(C(c), k, v)); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ return S(p_fmi2GetBooleanStatus(C(c), k, v)); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ return S(p_fmi2GetStringStatus(C(c), k, v)); }
