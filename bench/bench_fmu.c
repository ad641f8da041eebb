/* Micro-benchmark of the two FMUs through the FMI 2.0 C API, loaded with dlopen.
 *
 *   bench_fmu CONTROLLER_SO CONTROLLER_GUID PLANT_SO PLANT_GUID
 *   bench_fmu CONTROLLER_SO CONTROLLER_GUID PLANT_SO PLANT_GUID LOOP N
 *
 * The first form times the three loops below and prints one JSON object: controller_ns_per_update,
 * plant_us_per_step and plant_smooth_us_per_step, each the median of REPEATS timed repetitions (min and max
 * printed too), and a checksum of the outputs.
 *
 * The second form runs one loop, LOOP = controller, plant or plant_smooth, N times (N >= 1) on one fresh
 * instance, untimed, and prints the checksum: the program that `python -m harness bench` runs under valgrind's
 * cachegrind to count instructions (a run of N less a run of 1, divided by N - 1, is the loop body alone).
 *
 * The loops, the same in both forms:
 *   controller    fmi2SetReal of the six inputs + fmi2GetReal of u + fmi2DoStep, per update
 *   plant         fmi2SetReal of u + fmi2DoStep at h = 1 ms + fmi2GetReal of the four outputs, per step, with u
 *                 alternating +-0.16 V every step: the chattering worst case of the closed loop
 *   plant_smooth  the same with u = 0.4 sin(2 pi 2 t) V
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define REPEATS 7

typedef struct {
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
} Api;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)category;
    fprintf(stderr, "[%s %d] %s\n", name, (int)status, message);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static int load(const char *path, Api *api) {
    api->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (api->lib == NULL) { fprintf(stderr, "dlopen %s: %s\n", path, dlerror()); return 1; }
#define SYM(field, name) *(void **)(&api->field) = dlsym(api->lib, name); if (api->field == NULL) return 1
    SYM(instantiate, "fmi2Instantiate"); SYM(free_instance, "fmi2FreeInstance"); SYM(setup, "fmi2SetupExperiment");
    SYM(enter_init, "fmi2EnterInitializationMode"); SYM(exit_init, "fmi2ExitInitializationMode");
    SYM(set_real, "fmi2SetReal"); SYM(get_real, "fmi2GetReal"); SYM(do_step, "fmi2DoStep");
#undef SYM
    return 0;
}

static fmi2Component start(const Api *api, const char *guid) {
    fmi2Component c = api->instantiate("bench", fmi2CoSimulation, guid, NULL, &callbacks, fmi2False, fmi2False);
    if (c == NULL || api->setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK ||
        api->enter_init(c) != fmi2OK || api->exit_init(c) != fmi2OK) {
        fprintf(stderr, "could not initialize %s\n", guid);
        exit(1);
    }
    return c;
}

/* n controller updates from t = 0; adds u of each to *sink; 0 on success */
static int controller_loop(const Api *api, fmi2Component c, long n, double *sink) {
    static const fmi2ValueReference c_in[6] = {1, 2, 3, 4, 5, 6}, c_u = 10;
    double in[6] = {0.07, 0.0, 0.0, 0.144, 0.0, 0.0}, u = 0.0;
    long k;
    for (k = 0; k < n; k++) {
        in[3] = 0.144 - 1e-9 * (double)(k & 1023);
        if (api->set_real(c, c_in, 6, in) != fmi2OK || api->get_real(c, &c_u, 1, &u) != fmi2OK ||
            api->do_step(c, 1e-3 * (double)k, 1e-3, fmi2True) != fmi2OK) return 1;
        *sink += u;
    }
    return 0;
}

/* n plant steps of 1 ms from t = 0, u alternating (smooth = 0) or sinusoidal (smooth = 1); adds x of each to
 * *sink; 0 on success */
static int plant_loop(const Api *api, fmi2Component p, long n, int smooth, double *sink) {
    static const fmi2ValueReference p_u = 1, p_out[4] = {10, 11, 12, 13};
    double out[4];
    long k;
    for (k = 0; k < n; k++) {
        const double u = smooth ? 0.4 * sin(2.0 * 3.14159265358979 * 2.0 * 1e-3 * (double)k)
                                : ((k & 1) ? 0.16 : -0.16);
        if (api->set_real(p, &p_u, 1, &u) != fmi2OK || api->do_step(p, 1e-3 * (double)k, 1e-3, fmi2True) != fmi2OK ||
            api->get_real(p, p_out, 4, out) != fmi2OK) return 1;
        *sink += out[0];
    }
    return 0;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void summary(const char *key, double *samples) {
    qsort(samples, REPEATS, sizeof samples[0], cmp);
    printf("  \"%s\": {\"median\": %.6g, \"min\": %.6g, \"max\": %.6g}", key, samples[REPEATS / 2], samples[0],
           samples[REPEATS - 1]);
}

/* The second form: LOOP run n times on one instance, untimed. */
static int count_run(const char *loop, const char *n_text, char **argv) {
    char *end;
    const long n = strtol(n_text, &end, 10);
    const int is_controller = strcmp(loop, "controller") == 0, smooth = strcmp(loop, "plant_smooth") == 0;
    Api api;
    fmi2Component c;
    double sink = 0.0;
    int failed;
    if (*n_text == '\0' || *end != '\0' || n < 1) { fprintf(stderr, "N must be a whole number >= 1\n"); return 2; }
    if (!is_controller && !smooth && strcmp(loop, "plant") != 0) {
        fprintf(stderr, "LOOP must be controller, plant or plant_smooth, not %s\n", loop);
        return 2;
    }
    if (load(is_controller ? argv[1] : argv[3], &api)) return 1;
    c = start(&api, is_controller ? argv[2] : argv[4]);
    failed = is_controller ? controller_loop(&api, c, n, &sink) : plant_loop(&api, c, n, smooth, &sink);
    api.free_instance(c);
    if (failed) { fprintf(stderr, "%s: a call failed\n", loop); return 1; }
    printf("{\"loop\": \"%s\", \"n\": %ld, \"checksum\": %.17g}\n", loop, n, sink);
    return 0;
}

int main(int argc, char **argv) {
    Api ctrl, plant;
    double ctrl_ns[REPEATS], plant_us[REPEATS], smooth_us[REPEATS], sink = 0.0;
    int smooth;
    const long n_updates = 1000000, n_steps = 20000;
    int r;
    if (argc == 7) return count_run(argv[5], argv[6], argv);
    if (argc != 5) {
        fprintf(stderr, "usage: %s CONTROLLER_SO GUID PLANT_SO GUID [controller|plant|plant_smooth N]\n", argv[0]);
        return 2;
    }
    if (load(argv[1], &ctrl) || load(argv[3], &plant)) return 1;
    for (r = 0; r < REPEATS; r++) {
        fmi2Component c = start(&ctrl, argv[2]);
        const double t0 = now();
        if (controller_loop(&ctrl, c, n_updates, &sink)) return 1;
        ctrl_ns[r] = (now() - t0) / (double)n_updates * 1e9;
        ctrl.free_instance(c);
    }
    for (smooth = 0; smooth < 2; smooth++) {
        for (r = 0; r < REPEATS; r++) {
            fmi2Component p = start(&plant, argv[4]);
            const double t0 = now();
            if (plant_loop(&plant, p, n_steps, smooth, &sink)) return 1;
            (smooth ? smooth_us : plant_us)[r] = (now() - t0) / (double)n_steps * 1e6;
            plant.free_instance(p);
        }
    }
    printf("{\n");
    summary("controller_ns_per_update", ctrl_ns);
    printf(",\n");
    summary("plant_us_per_step", plant_us);
    printf(",\n");
    summary("plant_smooth_us_per_step", smooth_us);
    printf(",\n  \"checksum\": %.17g\n}\n", sink);
    return 0;
}
