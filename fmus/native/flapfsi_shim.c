/* flapfsi FMU launcher: the FMU's binary as FMI hosts see it.
 *
 * pythonfmu's binary needs a running Python (its Python symbols unresolved until libpython is in
 * the process) and reports errors only through its log. This library has no Python dependency:
 * on the first fmi2Instantiate it
 *   1. loads libpython with RTLD_GLOBAL if the process has none yet (a C or C++ host): the first
 *      that loads of $FLAPFSI_LIBPYTHON, the runtime recorded at build time in
 *      resources/flapfsi_runtime.txt, libpython3.X.so.1.0 by the loader's path and the usual
 *      prefixes, and the one beside python3.X on PATH (load_runtime says in which order and why),
 *      with PYTHONHOME (unless set) of the installation it came from; it sets
 *      FLAPFSI_EMBEDDED_PYTHON=1 and FLAPFSI_PYTHONPATH (where numpy is) for the FMU's Python code;
 *   2. loads pythonfmu's binary, shipped beside this one as <modelIdentifier>.pythonfmu.so,
 * and forwards every FMI call to it. It also watches the FMU's log (pythonfmu's logging stays on;
 * debug messages reach the host only if it asked for them, warnings and errors always): a call
 * during which the FMU logged an error returns fmi2Error (pythonfmu itself returns fmi2OK from
 * initialisation and fmi2Discard from a failed step).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

typedef struct Shim {
    fmi2Component real;
    fmi2CallbackFunctions host;
    fmi2CallbackFunctions mine;
    int worst;                 /* worst status logged during the current call */
    int host_logging;          /* the host's loggingOn: debug messages are passed on only then */
    int end_logged;            /* the FMU logged in category terminateSimulation during this step */
    int terminated;            /* fmi2Terminated: the FMU ended the simulation */
    fmi2Real last_successful;  /* fmi2LastSuccessfulTime */
    char name[512];
    struct Shim *next_live;    /* the instances not yet freed (live_instances) */
} Shim;

static void *real_lib = NULL;

/* The instances this launcher made and has not freed: a second fmi2FreeInstance (undefined in
 * FMI, and a crash of the host before) or a call on a freed instance finds its pointer gone and
 * does nothing but fail. A few instances at most: a list is enough. */
static Shim *live_instances = NULL;
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;

static int is_live(const Shim *s) {
    int found = 0;
    pthread_mutex_lock(&live_lock);
    for (Shim *p = live_instances; p && !found; p = p->next_live) found = (p == s);
    pthread_mutex_unlock(&live_lock);
    return found;
}

static int forget(Shim *s) {   /* 1 if s was live (now no more) */
    int found = 0;
    pthread_mutex_lock(&live_lock);
    for (Shim **p = &live_instances; *p; p = &(*p)->next_live) {
        if (*p == s) {
            *p = s->next_live;
            found = 1;
            break;
        }
    }
    pthread_mutex_unlock(&live_lock);
    return found;
}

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
    if (category && strcmp(category, "terminateSimulation") == 0) s->end_logged = 1;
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

/* Append one attempt to the list the failure message gives (and log it when the host logs). */
static void tried(char *list, size_t n, const fmi2CallbackFunctions *cb, fmi2String instance, int log,
                  const char *what, const char *path, const char *why) {
    size_t len = strlen(list);
    snprintf(list + len, n - len, "%s%s %s (%s)", len ? "; " : "", what, path, why);
    if (log && cb && cb->logger) {
        char text[4600];
        snprintf(text, sizeof text, "flapfsi: Python runtime: %s %s: %s", what, path, why);
        cb->logger(cb->componentEnvironment, instance, fmi2OK, "logAll", escape_percent(text));
    }
}

static void *open_python(const char *path, char *list, size_t n, const fmi2CallbackFunctions *cb, fmi2String instance,
                         int log, const char *what) {
    if (!*path) return NULL;
    if (strchr(path, '/') && access(path, R_OK) != 0) {
        tried(list, n, cb, instance, log, what, path, "no such file");
        return NULL;
    }
    void *py = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
    if (!py) {
        const char *e = dlerror();
        tried(list, n, cb, instance, log, what, path, e ? e : "cannot be loaded");
        return NULL;
    }
    if (!dlsym(py, "Py_InitializeEx")) {
        tried(list, n, cb, instance, log, what, path, "not a Python runtime");
        return NULL;
    }
    tried(list, n, cb, instance, log, what, path, "loaded");
    return py;
}

/* <prefix> of a runtime <prefix>/lib[/<multiarch>]/libpython3.X.so.1.0: the folder above it that
 * holds lib/python3.X/os.py (the standard library); empty if there is none. */
static void home_of(const char *lib, const char *version, char *home, size_t n) {
    char real[4096], probe[4600];
    home[0] = 0;
    if (!realpath(lib, real)) return;
    for (int up = 0; up < 3; up++) {
        char *slash = strrchr(real, '/');
        if (!slash || slash == real) return;
        *slash = 0;
        snprintf(probe, sizeof probe, "%s/lib/python%s/os.py", real, version);
        if (access(probe, R_OK) == 0) {
            snprintf(home, n, "%s", real);
            return;
        }
    }
}

/* The folder above python3.X's bin/ if it is a virtual environment (pyvenv.cfg), and its base
 * installation (pyvenv.cfg's home, one up); else the installation of the interpreter itself. */
static int installation(const char *dir, const char *version, char *base, size_t base_n, char *venv, size_t venv_n) {
    char exe[4600], cfg[4600], line[4096];
    base[0] = 0;
    if (venv) venv[0] = 0;
    snprintf(exe, sizeof exe, "%s/python%s", dir, version);
    if (access(exe, X_OK) != 0) return 0;
    snprintf(cfg, sizeof cfg, "%s/../pyvenv.cfg", dir);
    FILE *f = fopen(cfg, "r");
    if (f) {
        while (fgets(line, sizeof line, f)) {
            char *eq = strchr(line, '=');
            if (strncmp(line, "home", 4) == 0 && eq) {
                char *v = eq + 1;
                while (*v == ' ') v++;
                v[strcspn(v, "\r\n")] = 0;
                snprintf(base, base_n, "%s/..", v);
            }
        }
        fclose(f);
        if (venv) snprintf(venv, venv_n, "%s/..", dir);
    } else {
        char real[4096];
        if (realpath(exe, real)) {
            char *slash = strrchr(real, '/');
            if (slash) *slash = 0;
            snprintf(base, base_n, "%s/..", real);
        }
    }
    return base[0] != 0;
}

/* The site-packages of the first virtual environment of Python 3.X on PATH (where numpy is). */
static void venv_site(const char *version, char *site, size_t n) {
    const char *path = getenv("PATH");
    char dirs[8192], base[4200], venv[4700];
    site[0] = 0;
    if (!path) return;
    snprintf(dirs, sizeof dirs, "%s", path);
    for (char *save = NULL, *dir = strtok_r(dirs, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
        if (installation(dir, version, base, sizeof base, venv, sizeof venv) && venv[0]) {
            snprintf(site, n, "%s/lib/python%s/site-packages", venv, version);
            return;
        }
    }
}

/* The runtime beside python3.X on PATH (a virtual environment's: its base installation's). */
static void *python_on_path(const char *version, const char *soname, char *list, size_t n,
                            const fmi2CallbackFunctions *cb, fmi2String instance, int log, char *lib_out, size_t lib_n) {
    const char *path = getenv("PATH");
    char dirs[8192], base[4200], candidate[4400], what[4700];
    if (!path) return NULL;
    snprintf(dirs, sizeof dirs, "%s", path);
    for (char *save = NULL, *dir = strtok_r(dirs, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
        if (!installation(dir, version, base, sizeof base, NULL, 0)) continue;
        const char *libdirs[] = {"lib", "lib/x86_64-linux-gnu", "lib64"};
        snprintf(what, sizeof what, "beside %s/python%s on PATH:", dir, version);
        int any = 0;
        for (size_t i = 0; i < sizeof libdirs / sizeof *libdirs; i++) {
            snprintf(candidate, sizeof candidate, "%s/%s/%s", base, libdirs[i], soname);
            if (access(candidate, R_OK) != 0) continue;
            any = 1;
            void *py = open_python(candidate, list, n, cb, instance, log, what);
            if (py) {
                snprintf(lib_out, lib_n, "%s", candidate);
                return py;
            }
        }
        if (!any) tried(list, n, cb, instance, log, what, base, "no runtime in its lib/");
    }
    tried(list, n, cb, instance, log, "PATH:", path, strlen(list) ? "searched" : "no python in it");
    return NULL;
}

/* The Python runtime, in this order: $FLAPFSI_LIBPYTHON; the one the build recorded; the build's
 * libpython3.X.so.1.0 by the system's loader path, then in the usual prefixes; the one beside
 * python3.X on PATH. PYTHONHOME (unless set) is the recorded home for the recorded runtime, else
 * the installation the runtime was found in; $FLAPFSI_PYTHONPATH (unless set) the recorded
 * environment's folders that exist and the site-packages of a virtual environment on PATH. */
static int load_runtime(fmi2String instance, fmi2String resourceLocation, const fmi2CallbackFunctions *cb, int log) {
    if (real_lib) return 1;
    char resources[4096] = "";
    if (resourceLocation) uri_to_path(resourceLocation, resources, sizeof resources);
    if (!dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        char list[16384] = "", recorded[4096] = "", lib[4600] = "", full[64] = "", version[32] = "", soname[96];
        char site[4800] = "";
        read_setting(resources, "python_version", full, sizeof full);
        char *dot = strchr(full, '.');
        char *dot2 = dot ? strchr(dot + 1, '.') : NULL;
        snprintf(version, sizeof version, "%.*s", dot2 ? (int)(dot2 - full) : (int)strlen(full), full);
        if (!version[0]) snprintf(version, sizeof version, "3");
        snprintf(soname, sizeof soname, "libpython%s.so.1.0", version);
        read_setting(resources, "libpython", recorded, sizeof recorded);
        void *py = NULL;
        const char *env = getenv("FLAPFSI_LIBPYTHON");
        int from_record = 0;
        if (env && *env) {
            py = open_python(env, list, sizeof list, cb, instance, log, "$FLAPFSI_LIBPYTHON");
            if (py) snprintf(lib, sizeof lib, "%s", env);
        } else {
            if (recorded[0] && (py = open_python(recorded, list, sizeof list, cb, instance, log, "recorded at build:"))) {
                snprintf(lib, sizeof lib, "%s", recorded);
                from_record = 1;
            }
            if (!py && (py = open_python(soname, list, sizeof list, cb, instance, log, "the system's loader path:"))) {
                Dl_info where;
                void *sym = dlsym(py, "Py_InitializeEx");
                snprintf(lib, sizeof lib, "%s", sym && dladdr(sym, &where) && where.dli_fname ? where.dli_fname : soname);
            }
            const char *prefixes[] = {"/usr/lib/x86_64-linux-gnu", "/usr/lib64", "/usr/lib", "/usr/local/lib", "/opt/python/lib"};
            for (size_t i = 0; !py && i < sizeof prefixes / sizeof *prefixes; i++) {
                char candidate[4600];
                snprintf(candidate, sizeof candidate, "%s/%s", prefixes[i], soname);
                if (access(candidate, R_OK) != 0) continue;
                if ((py = open_python(candidate, list, sizeof list, cb, instance, log, "usual prefix:")))
                    snprintf(lib, sizeof lib, "%s", candidate);
            }
            if (!py) {
                char searched[1024] = "";
                for (size_t i = 0; i < sizeof prefixes / sizeof *prefixes; i++)
                    snprintf(searched + strlen(searched), sizeof searched - strlen(searched), "%s%s", i ? ", " : "", prefixes[i]);
                tried(list, sizeof list, cb, instance, log, "the usual prefixes:", searched, "none loads it");
            }
            if (!py)
                py = python_on_path(version, soname, list, sizeof list, cb, instance, log, lib, sizeof lib);
        }
        if (!py) {
            char text[16384 + 512];
            snprintf(text, sizeof text, "flapfsi: no Python %s runtime (%s) found: tried %s. Install Python %s with numpy, "
                     "or set FLAPFSI_LIBPYTHON to its libpython and FLAPFSI_PYTHONPATH to the folder with numpy",
                     version, soname, list[0] ? list : "nothing", version);
            report(cb, instance, "%s%s", text, "");
            return 0;
        }
        char home[4096] = "";
        if (!getenv("PYTHONHOME")) {
            if (from_record && read_setting(resources, "pythonhome", home, sizeof home) && *home) {
                char probe[4200];
                snprintf(probe, sizeof probe, "%s/lib/python%s/os.py", home, version);
                if (access(probe, R_OK) != 0) home[0] = 0;
            } else {
                home[0] = 0;
            }
            if (!home[0]) home_of(lib, version, home, sizeof home);
            if (home[0]) setenv("PYTHONHOME", home, 1);
        } else {
            /* A PYTHONHOME without this Python's standard library ends Py_InitializeEx with a fatal
             * error ("init_fs_encoding") that kills the host: say so and return NULL instead. */
            char given[4096], probe[4200];
            snprintf(given, sizeof given, "%s", getenv("PYTHONHOME"));
            char *colon = strchr(given, ':');        /* "prefix:exec_prefix": the library is under prefix */
            if (colon) *colon = 0;
            snprintf(probe, sizeof probe, "%s/lib/python%s/encodings/__init__.py", given, version);
            if (access(probe, R_OK) != 0) {
                char text[8600];
                snprintf(text, sizeof text, "flapfsi: PYTHONHOME=%s holds no Python %s standard library (no %s): the "
                         "runtime %s cannot start with it. Unset PYTHONHOME (the FMU finds its Python's own) or set it "
                         "to that Python's installation", getenv("PYTHONHOME"), version, probe, lib);
                report(cb, instance, "%s%s", text, "");
                return 0;
            }
        }
        if (!getenv("FLAPFSI_PYTHONPATH")) {
            char recorded_path[8192] = "", paths[16384] = "";
            read_setting(resources, "pythonpath", recorded_path, sizeof recorded_path);
            for (char *save = NULL, *d = strtok_r(recorded_path, ":", &save); d; d = strtok_r(NULL, ":", &save)) {
                if (access(d, R_OK) == 0 && strlen(paths) + strlen(d) + 2 < sizeof paths) {
                    if (paths[0]) strcat(paths, ":");
                    strcat(paths, d);
                }
            }
            venv_site(version, site, sizeof site);
            if (site[0] && access(site, R_OK) == 0 && strlen(paths) + strlen(site) + 2 < sizeof paths) {
                if (paths[0]) strcat(paths, ":");
                strcat(paths, site);
            }
            setenv("FLAPFSI_PYTHONPATH", paths[0] ? paths : ":", 1);
        }
        setenv("FLAPFSI_EMBEDDED_PYTHON", "1", 1);
        /* Start the interpreter here, and release its lock, so that pythonfmu finds it running and
         * never owns it: pythonfmu would finalise it at process exit, which crashes with numpy
         * loaded. The interpreter lives as long as the process. */
        int (*is_init)(void) = (int (*)(void))dlsym(py, "Py_IsInitialized");
        void (*init)(int) = (void (*)(int))dlsym(py, "Py_InitializeEx");
        void *(*save)(void) = (void *(*)(void))dlsym(py, "PyEval_SaveThread");
        if (!is_init || !init || !save) {
            report(cb, instance, "flapfsi: %s is not a Python runtime%s", lib, "");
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
    if (!load_runtime(instanceName, fmuResourceLocation, functions, loggingOn)) return NULL;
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
    pthread_mutex_lock(&live_lock);
    s->next_live = live_instances;
    live_instances = s;
    pthread_mutex_unlock(&live_lock);
    return (fmi2Component)s;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c) {
    Shim *s = (Shim *)c;
    if (!s || !forget(s)) return;             /* freed already, or never ours */
    fmi2FreeInstanceTYPE *f = REAL(fmi2FreeInstance);
    if (f) f(s->real);
    free(s);
}

/* Forward a call that returns fmi2Status: fmi2Error if the FMU logged an error meanwhile. */
#define FORWARD(fn, params, args)                                        \
    FMI2_Export fmi2Status fn params {                                   \
        Shim *s = (Shim *)c;                                             \
        fn##TYPE *f = REAL(fn);                                          \
        if (!s || !f || !is_live(s)) return fmi2Error;                   \
        s->worst = fmi2OK;                                               \
        return finish(s, f args);                                        \
    }

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)n;
    (void)cat;
    Shim *s = (Shim *)c;
    if (!s || !is_live(s)) return fmi2Error;
    s->host_logging = on;      /* the FMU itself keeps logging to this launcher */
    return fmi2OK;
}
FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                                          fmi2Boolean stopDef, fmi2Real stop) {
    Shim *s = (Shim *)c;
    fmi2SetupExperimentTYPE *f = REAL(fmi2SetupExperiment);
    if (!s || !f || !is_live(s)) return fmi2Error;
    s->worst = fmi2OK;
    s->last_successful = start;
    return finish(s, f(s->real, tolDef, tol, start, stopDef, stop));
}
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (s->real))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (s->real))
FORWARD(fmi2Terminate, (fmi2Component c), (s->real))
FMI2_Export fmi2Status fmi2Reset(fmi2Component c) {
    Shim *s = (Shim *)c;
    fmi2ResetTYPE *f = REAL(fmi2Reset);
    if (!s || !f || !is_live(s)) return fmi2Error;
    s->worst = fmi2OK;
    s->terminated = 0;
    s->last_successful = 0.0;
    return finish(s, f(s->real));
}
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (s->real, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (s->real, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (s->real, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (s->real, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]), (s->real, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]), (s->real, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]), (s->real, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]), (s->real, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *st), (s->real, st))
/* A state set is one saved before the end (a master repeating a step): the simulation goes on. */
FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    Shim *s = (Shim *)c;
    fmi2SetFMUstateTYPE *f = REAL(fmi2SetFMUstate);
    if (!s || !f || !is_live(s)) return fmi2Error;
    s->worst = fmi2OK;
    fmi2Status status = finish(s, f(s->real, st));
    if (status <= fmi2Warning) s->terminated = 0;
    return status;
}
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
    if (!s || !f || !size || !ser || !release || !st || !is_live(s)) return fmi2Error;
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
/* A pythonfmu slave ends the simulation by logging in category "terminateSimulation" during
 * do_step (pythonfmu has no fmi2Terminated of its own): the step returns fmi2Discard and
 * fmi2GetBooleanStatus(fmi2Terminated) is then true, the standard FMI 2 way that any master
 * reads; fmi2LastSuccessfulTime is the step's end if do_step succeeded, else its start. */
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Shim *s = (Shim *)c;
    fmi2DoStepTYPE *f = REAL(fmi2DoStep);
    if (!s || !f || !is_live(s)) return fmi2Error;
    if (s->terminated) {
        char text[512];
        snprintf(text, sizeof text, "%s: fmi2DoStep at t = %.17g s after the FMU ended the simulation at t = %.17g s",
                 s->name, t, s->last_successful);
        if (s->host.logger)
            s->host.logger(s->host.componentEnvironment, s->name, fmi2Error, "logStatusError", escape_percent(text));
        return fmi2Error;
    }
    s->worst = fmi2OK;
    s->end_logged = 0;
    fmi2Status status = finish(s, f(s->real, t, h, noSetPrior));
    if (status <= fmi2Warning) s->last_successful = t + h;
    if (s->end_logged && status <= fmi2Discard) {
        s->terminated = 1;
        return fmi2Discard;
    }
    return status;
}
FORWARD(fmi2CancelStep, (fmi2Component c), (s->real))
FORWARD(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (s->real, k, v))
FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    Shim *s = (Shim *)c;
    fmi2GetRealStatusTYPE *f = REAL(fmi2GetRealStatus);
    if (!s || !is_live(s) || !v) return fmi2Error;
    if (k == fmi2LastSuccessfulTime) {
        *v = s->last_successful;
        return fmi2OK;
    }
    if (!f) return fmi2Error;
    s->worst = fmi2OK;
    return finish(s, f(s->real, k, v));
}
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (s->real, k, v))
FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    Shim *s = (Shim *)c;
    fmi2GetBooleanStatusTYPE *f = REAL(fmi2GetBooleanStatus);
    if (!s || !is_live(s) || !v) return fmi2Error;
    if (k == fmi2Terminated) {
        *v = s->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    if (!f) return fmi2Error;
    s->worst = fmi2OK;
    return finish(s, f(s->real, k, v));
}
FORWARD(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (s->real, k, v))
