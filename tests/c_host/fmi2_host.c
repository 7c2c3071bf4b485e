/* A minimal FMI 2.0 co-simulation host in C, for the tests: it uses the C API only (dlopen the
 * binary, instantiate, set up, step, get outputs, free) and preloads nothing.
 *
 *   fmi2_host UNZIPPED_DIR MODEL_IDENTIFIER GUID STOP STEP OUT_VRS [IN_VRS INPUT_FILE] [--set VR=VALUE]... [--free-twice 1]
 *
 * OUT_VRS and IN_VRS are comma-separated value references of Reals. INPUT_FILE holds one row per
 * communication point (t0, t0+h, ...): the input values, applied before each step (FMI semantics).
 * Prints a CSV: time, then the outputs, after initialisation and after every step.
 * Exit status: 0, or 1 with the FMI status and the FMU's log on stderr.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s %d %s] ", name, (int)status, category);
    vfprintf(stderr, message, ap);
    fprintf(stderr, "\n");
    va_end(ap);
}

static int parse_vrs(const char *text, fmi2ValueReference *out, int max) {
    int n = 0;
    char *copy = strdup(text), *tok = strtok(copy, ",");
    while (tok && n < max) { out[n++] = (fmi2ValueReference)strtoul(tok, NULL, 10); tok = strtok(NULL, ","); }
    free(copy);
    return n;
}

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
    if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }
#define CHECK(call) do { fmi2Status st_ = (call); if (st_ > fmi2Warning) { \
    fprintf(stderr, "%s failed with status %d\n", #call, (int)st_); return 1; } } while (0)

int main(int argc, char **argv) {
    if (argc < 7) { fprintf(stderr, "usage: see fmi2_host.c\n"); return 2; }
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    double stop = atof(argv[4]), h = atof(argv[5]);
    fmi2ValueReference out[256], in[256], setvr[256];
    double setv[256];
    int n_out = parse_vrs(argv[6], out, 256), n_in = 0, n_set = 0;
    FILE *input = NULL;
    int i = 7;
    if (argc > 8 && strncmp(argv[7], "--", 2) != 0) {
        n_in = parse_vrs(argv[7], in, 256);
        input = fopen(argv[8], "r");
        if (!input) { fprintf(stderr, "cannot open %s\n", argv[8]); return 2; }
        i = 9;
    }
    int free_twice = 0;
    for (; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--free-twice") == 0) free_twice = atoi(argv[i + 1]);
        if (strcmp(argv[i], "--set") == 0) {
            setvr[n_set] = (fmi2ValueReference)strtoul(argv[i + 1], NULL, 10);
            setv[n_set++] = atof(strchr(argv[i + 1], '=') + 1);
        }
    }
    char path[4096], uri[4200];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, model);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen failed: %s\n", dlerror()); return 1; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2SetReal) LOAD(fmi2GetReal) LOAD(fmi2DoStep)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    snprintf(uri, sizeof uri, "file://%s/resources", dir);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("c_host", fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "fmi2Instantiate returned NULL\n"); return 1; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    if (n_set) CHECK(fmi2SetReal(c, setvr, n_set, setv));
    double u[256], y[256];
    int have_row = 0;
    if (input) {
        for (int k = 0; k < n_in; k++) if (fscanf(input, "%lf", &u[k]) != 1) { fprintf(stderr, "short input\n"); return 2; }
        have_row = 1;
        CHECK(fmi2SetReal(c, in, n_in, u));
    }
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));
    int steps = (int)(stop / h + 0.5);
    for (int k = 0; k <= steps; k++) {
        double t = k * h;
        CHECK(fmi2GetReal(c, out, n_out, y));
        printf("%.17g", t);
        for (int j = 0; j < n_out; j++) printf(",%.17g", y[j]);
        printf("\n");
        if (k == steps) break;
        if (input && k > 0) {
            have_row = 1;
            for (int j = 0; j < n_in; j++) if (fscanf(input, "%lf", &u[j]) != 1) have_row = 0;
            if (have_row) CHECK(fmi2SetReal(c, in, n_in, u));
        }
        CHECK(fmi2DoStep(c, t, h, fmi2True));
    }
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    if (free_twice) {       /* undefined in FMI: the launcher must neither crash nor step a freed instance */
        fmi2FreeInstance(c);
        fprintf(stderr, "after free: fmi2DoStep %d\n", (int)fmi2DoStep(c, 0.0, h, fmi2True));
    }
    if (input) fclose(input);
    return 0;
}
