/* flapfsi FMU launcher: the FMU's binary as FMI hosts see it.
 *
 * pythonfmu's binary needs a running Python (its Python symbols unresolved until libpython is in
 * the process) and reports errors only through its log. This library has no Python dependency:
 * on the first fmi2Instantiate it
 *   1. loads libpython with RTLD_GLOBAL if the process has none yet (a C or C++ host) - the path
 *      comes from $FLAPFSI_LIBPYTHON or from resources/flapfsi_runtime.txt, written at build
 *      time - with PYTHONHOME (unless set) from the same file, and sets FLAPFSI_EMBEDDED_PYTHON=1
 *      so the FMU's Python code adds the recorded environment (or $FLAPFSI_PYTHONPATH) to sys.path;
 *   2. loads pythonfmu's binary, shipped beside this one as <modelIdentifier>.pythonfmu.so,
 * and forwards every FMI call to it. It also watches the FMU's log (pythonfmu's logging stays on;
 * debug messages reach the host only if it asked for them, warnings and errors always): a call
 * during which the FMU logged an error returns fmi2Error (pythonfmu itself returns fmi2OK from
 * initialisation and fmi2Discard from a failed step).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef struct {
    fmi2Component real;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int worst;                 /* worst status logged during the current call */
    int host_logging;          /* the host's loggingOn: debug messages are passed on only then */
    char name[512];
} Shim;

static void *real_lib = NULL;

#define REAL(fn) ((fn##TYPE *)real_symbol(#fn))

static void *real_symbol(const char *name) { return real_lib ? dlsym(real_lib, name) : NULL; }

/* The message is a printf format for the host, and some hosts (fmpy) print it unformatted: pass
 * it formatted already, with every '%' doubled, as its own format. */
static const char *escape_percent(const char *text) {
    static __thread char out[16384];
    size_t j = 0;
    for (size_t i = 0; text[i] && j + 2 < sizeof out; i++) {
        if (text[i] == '%') out[j++] = '%';
        out[j++] = text[i];
    }
    out[j] = 0;
    return out;
}

static void shim_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    Shim *s = (Shim *)env;
    char text[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message ? message : "", ap);
    va_end(ap);
    if ((int)status > s->worst) s->worst = (int)status;
    if (s->host.logger && (s->host_logging || status >= fmi2Warning))
        s->host.logger(s->host.componentEnvironment, instance, status, category, escape_percent(text));
}

static void report(const fmi2CallbackFunctions *cb, fmi2String instance, const char *fmt, const char *a, const char *b) {
    char text[4096];
    snprintf(text, sizeof text, fmt, a, b);
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, instance, fmi2Error, "logStatusError", escape_percent(text));
    else fprintf(stderr, "%s\n", text);
}

/* file:///a%20b/resources -> /a b/resources */
static void uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri;
    size_t i = 0;
    if (strncmp(p, "file://", 7) == 0) p += 7;
    if (strncmp(p, "localhost/", 10) == 0) p += 9;
    for (; *p && i + 1 < n; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[i++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            out[i++] = *p;
        }
    }
    out[i] = 0;
    if (i > 1 && out[i - 1] == '/') out[i - 1] = 0;
}

static int read_setting(const char *resources, const char *key, char *out, size_t n) {
    char path[4096], line[4096];
    size_t klen = strlen(key);
    snprintf(path, sizeof path, "%s/flapfsi_runtime.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) return 0;
    int found = 0;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, key, klen) == 0 && line[klen] == '=') {
            line[strcspn(line, "\r\n")] = 0;
            snprintf(out, n, "%s", line + klen + 1);
            found = 1;
            break;
        }
    }
    fclose(f);
    return found;
}

/* pythonfmu keeps its interpreter guard in a global shared_ptr and also releases it from an
 * exported destructor function, finalizePythonInterpreter, that runs after the shared_ptr's own
 * static destructor at exit and then writes into the freed control block (heap corruption at
 * exit). Calling it first, while the shared_ptr is alive, releases the guard once and nulls it.
 * Registered with atexit from this library, it also runs when the host unloads this library. */
static void release_runtime(void) {
    if (!real_lib) return;
    void (*fin)(void) = (void (*)(void))dlsym(real_lib, "finalizePythonInterpreter");
    if (fin) fin();
}

static int load_runtime(fmi2String instance, fmi2String resourceLocation, const fmi2CallbackFunctions *cb) {
    if (real_lib) return 1;
    char resources[4096] = "";
    if (resourceLocation) uri_to_path(resourceLocation, resources, sizeof resources);
    if (!dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        char libpython[4096] = "";
        const char *env = getenv("FLAPFSI_LIBPYTHON");
        if (env && *env) snprintf(libpython, sizeof libpython, "%s", env);
        else if (!read_setting(resources, "libpython", libpython, sizeof libpython)) {
            report(cb, instance, "flapfsi: no Python runtime: set FLAPFSI_LIBPYTHON to a libpython3.so "
                   "(%s/flapfsi_runtime.txt has none)%s", resources, "");
            return 0;
        }
        /* the interpreter would otherwise look for its standard library next to whatever
         * "python3" is on PATH, which may be another installation */
        char home[4096];
        if (!getenv("PYTHONHOME") && read_setting(resources, "pythonhome", home, sizeof home) && *home)
            setenv("PYTHONHOME", home, 1);
        void *py = dlopen(libpython, RTLD_NOW | RTLD_GLOBAL);
        if (!py) {
            report(cb, instance, "flapfsi: cannot load the Python runtime %s: %s (set FLAPFSI_LIBPYTHON)",
                   libpython, dlerror());
            return 0;
        }
        setenv("FLAPFSI_EMBEDDED_PYTHON", "1", 1);
        /* Start the interpreter here, and release its lock, so that pythonfmu finds it running and
         * never owns it: pythonfmu would finalise it at process exit, which crashes with numpy
         * loaded. The interpreter lives as long as the process. */
        int (*is_init)(void) = (int (*)(void))dlsym(py, "Py_IsInitialized");
        void (*init)(int) = (void (*)(int))dlsym(py, "Py_InitializeEx");
        void *(*save)(void) = (void *(*)(void))dlsym(py, "PyEval_SaveThread");
        if (!is_init || !init || !save) {
            report(cb, instance, "flapfsi: %s is not a Python runtime%s", libpython, "");
            return 0;
        }
        if (!is_init()) {
            init(0);
            save();
        }
    }
    Dl_info info;
    if (!dladdr((void *)&load_runtime, &info) || !info.dli_fname) {
        report(cb, instance, "flapfsi: cannot locate the FMU binary%s%s", "", "");
        return 0;
    }
    char path[4096];
    snprintf(path, sizeof path, "%s", info.dli_fname);
    char *dot = strrchr(path, '.');
    if (dot && strcmp(dot, ".so") == 0) *dot = 0;
    strncat(path, ".pythonfmu.so", sizeof path - strlen(path) - 1);
    real_lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!real_lib) {
        report(cb, instance, "flapfsi: cannot load %s: %s", path, dlerror());
        return 0;
    }
    atexit(release_runtime);   /* runs before pythonfmu's own exit-time destructors */
    return 1;
}

static fmi2Status finish(Shim *s, fmi2Status st) {
    if (s->worst >= fmi2Error && st < fmi2Error) return fmi2Error;
    return st;
}

FMI2_Export const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char *fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (!load_runtime(instanceName, fmuResourceLocation, functions)) return NULL;
    fmi2InstantiateTYPE *inst = REAL(fmi2Instantiate);
    if (!inst) return NULL;
    Shim *s = (Shim *)calloc(1, sizeof(Shim));
    if (!s) return NULL;
    memcpy(&s->host, functions, sizeof *functions);
    fmi2CallbackFunctions mine = {shim_logger, functions->allocateMemory, functions->freeMemory,
                                  functions->stepFinished, (fmi2ComponentEnvironment)s};
    memcpy(&s->mine, &mine, sizeof mine);
    snprintf(s->name, sizeof s->name, "%s", instanceName ? instanceName : "");
    s->host_logging = loggingOn;
    /* pythonfmu drops every message unless logging is on: keep it on, filter here */
    s->real = inst(instanceName, fmuType, fmuGUID, fmuResourceLocation, &s->mine, visible, fmi2True);
    if (!s->real) {
        free(s);
        return NULL;
    }
    return (fmi2Component)s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    Shim *s = (Shim *)c;
    if (!s) return;
    fmi2FreeInstanceTYPE *f = REAL(fmi2FreeInstance);
    if (f) f(s->real);
    free(s);
}

/* Forward a call that returns fmi2Status: fmi2Error if the FMU logged an error meanwhile. */
#define FORWARD(fn, params, args)                                        \
    FMI2_Export fmi2Status fn params {                                   \
        Shim *s = (Shim *)c;                                             \
        fn##TYPE *f = REAL(fn);                                          \
        if (!s || !f) return fmi2Error;                                  \
        s->worst = fmi2OK;                                               \
        return finish(s, f args);                                        \
    }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)n;
    (void)cat;
    Shim *s = (Shim *)c;
    if (!s) return fmi2Error;
    s->host_logging = on;      /* the FMU itself keeps logging to this launcher */
    return fmi2OK;
}
FORWARD(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop),
        (s->real, tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (s->real))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (s->real))
FORWARD(fmi2Terminate, (fmi2Component c), (s->real))
FORWARD(fmi2Reset, (fmi2Component c), (s->real))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (s->real, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (s->real, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (s->real, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (s->real, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (s->real, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (s->real, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (s->real, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (s->real, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *st), (s->real, st))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate st), (s->real, st))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *st), (s->real, st))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate st, size_t *n), (s->real, st, n))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n), (s->real, st, b, n))

/* A blob the FMU cannot read comes back from pythonfmu as a state object that serialises to the
 * INVALID marker followed by the reason (fmus/slaves/_state.py): refuse it here with fmi2Error,
 * since pythonfmu's class-level deserialiser has no other way to fail without fmi2Fatal. */
static const char INVALID_STATE[] = "FLAPFSI\0INVALID\0";
#define INVALID_STATE_LEN (sizeof INVALID_STATE - 1)

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *st) {
    Shim *s = (Shim *)c;
    fmi2DeSerializeFMUstateTYPE *f = REAL(fmi2DeSerializeFMUstate);
    fmi2SerializedFMUstateSizeTYPE *size = REAL(fmi2SerializedFMUstateSize);
    fmi2SerializeFMUstateTYPE *ser = REAL(fmi2SerializeFMUstate);
    fmi2FreeFMUstateTYPE *release = REAL(fmi2FreeFMUstate);
    if (!s || !f || !size || !ser || !release || !st) return fmi2Error;
    s->worst = fmi2OK;
    fmi2Status status = finish(s, f(s->real, b, n, st));
    if (status > fmi2Warning) return status;
    size_t len = 0;
    if (size(s->real, *st, &len) > fmi2Warning || len < INVALID_STATE_LEN) return status;
    char *copy = (char *)malloc(len + 1);
    if (!copy) return status;
    if (ser(s->real, *st, (fmi2Byte *)copy, len) <= fmi2Warning && memcmp(copy, INVALID_STATE, INVALID_STATE_LEN) == 0) {
        copy[len] = 0;
        char text[4096];
        snprintf(text, sizeof text, "%s: fmi2DeSerializeFMUstate: %s", s->name, copy + INVALID_STATE_LEN);
        if (s->host.logger)
            s->host.logger(s->host.componentEnvironment, s->name, fmi2Error, "logStatusError", escape_percent(text));
        release(s->real, st);
        *st = NULL;
        status = fmi2Error;
    }
    free(copy);
    return status;
}
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
                                       size_t nz, const fmi2Real dz[], fmi2Real du[]), (s->real, u, nu, z, nz, dz, du))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]),
        (s->real, vr, n, o, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]),
        (s->real, vr, n, o, v))
FORWARD(fmi2DoStep, (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior), (s->real, t, h, noSetPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (s->real))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (s->real, k, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (s->real, k, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (s->real, k, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (s->real, k, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (s->real, k, v))
