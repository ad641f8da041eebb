/* Robustness test of one FMI 2.0 Co-Simulation FMU of this project, driven through the C API of its shared library.
 *
 *   fmi_robustness [--quick] MODEL LIBRARY GUID [OTHER_MODEL OTHER_LIBRARY OTHER_GUID]
 *   fmi_robustness --list MODEL
 *
 * MODEL is fsmc, hydraulic_axis or axis_sensors. The optional second FMU is used for the cross-FMU checks (an instance or an FMU
 * state of one FMU handed to the other). --list prints the program's variable table so that the test wrapper can compare it with the
 * modelDescription.xml of the FMU. Exit status 0 when every check passed; each failed check prints one FAIL line.
 * --quick differs from the full run only in the plant's input grid: it leaves out the combinations that rest on an
 * end stop with a large |u| over long steps (stiff: a 1 s step at |u| = 100 V costs seconds of CPU).
 *
 * Every check compares a returned status, a value, or the logger's record of the call: an error status must come with
 * a logged message (status fmi2Error, or fmi2Discard/fmi2Warning) that names the FMI function.
 */
#define _POSIX_C_SOURCE 200809L

#include <float.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dynlib.h"
#include "fmi2FunctionTypes.h"
#include "state_format.h"

/* ============================================================================================ checks */

static long n_checks, n_failed;
static const char *current_section = "";

static int check_impl(int ok, int line, const char *fmt, ...) {
    n_checks++;
    if (!ok) {
        va_list ap;
        n_failed++;
        fprintf(stdout, "FAIL [%s] line %d: ", current_section, line);
        va_start(ap, fmt);
        vfprintf(stdout, fmt, ap);
        va_end(ap);
        fputc('\n', stdout);
        fflush(stdout);
    }
    return ok;
}

/* The condition is evaluated before the message arguments (comma operator), so that a message may show the state the
 * condition's calls left behind. CHECK is used by the main thread only. */
static int check_cond;
#define CHECK(cond, ...) (check_cond = (cond) ? 1 : 0, check_impl(check_cond, __LINE__, __VA_ARGS__))

static double now_seconds(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double t_program_start;

static void section(const char *name) {
    current_section = name;
    printf("-- %s (at %.2f s)\n", name, now_seconds() - t_program_start);
    fflush(stdout);
}

static const char *status_name(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "fmi2OK";
    case fmi2Warning: return "fmi2Warning";
    case fmi2Discard: return "fmi2Discard";
    case fmi2Error: return "fmi2Error";
    case fmi2Fatal: return "fmi2Fatal";
    case fmi2Pending: return "fmi2Pending";
    }
    return "(invalid status)";
}

/* ============================================================================================ memory callbacks */

/* Counted allocator shared by all instances (the FMI allocator has no environment argument). fail_countdown > 0
 * makes the fail_countdown-th following allocation fail (single-threaded sections only). */
static pthread_mutex_t alloc_lock = PTHREAD_MUTEX_INITIALIZER;
static long n_alloc, n_free, fail_countdown;

static void *test_calloc(size_t nobj, size_t size) {
    int fail_now = 0;
    pthread_mutex_lock(&alloc_lock);
    if (fail_countdown > 0 && --fail_countdown == 0) fail_now = 1;
    if (!fail_now) n_alloc++;
    pthread_mutex_unlock(&alloc_lock);
    if (fail_now) return NULL;
    return calloc(nobj, size);
}

static void test_free(void *p) {
    if (p == NULL) return;
    pthread_mutex_lock(&alloc_lock);
    n_free++;
    pthread_mutex_unlock(&alloc_lock);
    free(p);
}

static long allocations(void) {
    long n;
    pthread_mutex_lock(&alloc_lock);
    n = n_alloc;
    pthread_mutex_unlock(&alloc_lock);
    return n;
}

static long live_blocks(void) {
    long n;
    pthread_mutex_lock(&alloc_lock);
    n = n_alloc - n_free;
    pthread_mutex_unlock(&alloc_lock);
    return n;
}

/* ============================================================================================ logger */

#define LOG_MAX 64
#define LOG_TEXT 600

typedef struct {
    int count;      /* calls since the last log_clear */
    int total;      /* calls ever */
    int overflow;   /* records dropped */
    int bad_calls;  /* NULL name/category/message, or an unescaped '%' in a message */
    struct {
        fmi2Status status;
        char category[40];
        char text[LOG_TEXT];
    } rec[LOG_MAX];
} LogCtx;

static void logger(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    LogCtx *log = (LogCtx *)env;
    if (log == NULL) return; /* instances made with componentEnvironment = NULL on purpose */
    log->total++;
    if (instance_name == NULL || category == NULL || message == NULL || strchr(message, '%') != NULL) log->bad_calls++;
    if (log->count >= LOG_MAX) {
        log->overflow++;
        return;
    }
    log->rec[log->count].status = status;
    snprintf(log->rec[log->count].category, sizeof log->rec[0].category, "%s", category ? category : "(NULL)");
    snprintf(log->rec[log->count].text, LOG_TEXT, "%s", message ? message : "(NULL)");
    log->count++;
}

static void log_clear(LogCtx *log) { log->count = 0; }

/* 1 if a message logged since the last log_clear has the given status and contains every non-NULL needle. */
static int log_has(const LogCtx *log, fmi2Status status, const char *needle1, const char *needle2) {
    int k;
    for (k = 0; k < log->count; k++) {
        if (log->rec[k].status != status) continue;
        if (needle1 != NULL && strstr(log->rec[k].text, needle1) == NULL) continue;
        if (needle2 != NULL && strstr(log->rec[k].text, needle2) == NULL) continue;
        return 1;
    }
    return 0;
}

static const char *log_last(const LogCtx *log) { return log->count > 0 ? log->rec[log->count - 1].text : "(nothing logged)"; }

/* ============================================================================================ the FMU library */

typedef struct {
    DynLib handle;
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
    /* Model Exchange: NULL when the library does not export them (a Co-Simulation-only FMU) */
    fmi2EnterEventModeTYPE *EnterEventMode;
    fmi2NewDiscreteStatesTYPE *NewDiscreteStates;
    fmi2EnterContinuousTimeModeTYPE *EnterContinuousTimeMode;
    fmi2CompletedIntegratorStepTYPE *CompletedIntegratorStep;
    fmi2SetTimeTYPE *SetTime;
    fmi2SetContinuousStatesTYPE *SetContinuousStates;
    fmi2GetDerivativesTYPE *GetDerivatives;
    fmi2GetEventIndicatorsTYPE *GetEventIndicators;
    fmi2GetContinuousStatesTYPE *GetContinuousStates;
    fmi2GetNominalsOfContinuousStatesTYPE *GetNominalsOfContinuousStates;
} Api;

static int load_symbol(DynLib handle, const char *name, void *fp, size_t fp_size) {
    if (dynlib_symbol(handle, name, fp, fp_size) == NULL) {
        printf("FAIL: symbol %s not found in the library\n", name);
        return 0;
    }
    return 1;
}

#define LOAD(fn) ok &= load_symbol(api->handle, "fmi2" #fn, (void *)&api->fn, sizeof api->fn)

static int load_api(Api *api, const char *path) {
    int ok = 1;
    char err[64];
    memset(api, 0, sizeof *api);
    api->handle = dynlib_open(path);
    if (api->handle == NULL) {
        printf("FAIL: loading %s: %s\n", path, dynlib_error(err));
        return 0;
    }
    LOAD(GetTypesPlatform); LOAD(GetVersion); LOAD(SetDebugLogging); LOAD(Instantiate); LOAD(FreeInstance);
    LOAD(SetupExperiment); LOAD(EnterInitializationMode); LOAD(ExitInitializationMode); LOAD(Terminate); LOAD(Reset);
    LOAD(GetReal); LOAD(GetInteger); LOAD(GetBoolean); LOAD(GetString);
    LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean); LOAD(SetString);
    LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate);
    LOAD(SerializedFMUstateSize); LOAD(SerializeFMUstate); LOAD(DeSerializeFMUstate);
    LOAD(GetDirectionalDerivative); LOAD(SetRealInputDerivatives); LOAD(GetRealOutputDerivatives);
    LOAD(DoStep); LOAD(CancelStep);
    LOAD(GetStatus); LOAD(GetRealStatus); LOAD(GetIntegerStatus); LOAD(GetBooleanStatus); LOAD(GetStringStatus);
#define LOAD_ME(fn) dynlib_symbol(api->handle, "fmi2" #fn, (void *)&api->fn, sizeof api->fn)
    LOAD_ME(EnterEventMode); LOAD_ME(NewDiscreteStates); LOAD_ME(EnterContinuousTimeMode);
    LOAD_ME(CompletedIntegratorStep); LOAD_ME(SetTime); LOAD_ME(SetContinuousStates); LOAD_ME(GetDerivatives);
    LOAD_ME(GetEventIndicators); LOAD_ME(GetContinuousStates); LOAD_ME(GetNominalsOfContinuousStates);
#undef LOAD_ME
    return ok;
}

/* ============================================================================================ the models */

typedef struct {
    const char *name;
    unsigned int vr;
    const char *type;        /* Real, Integer */
    const char *causality;   /* input, output, parameter */
    const char *variability; /* continuous, fixed, tunable */
    int has_start;
    double start;
    int has_min, min_excl;
    double min;
    int has_max, max_excl;
    double max;
} Var;

#define IN(name, vr, start) {name, vr, "Real", "input", "continuous", 1, start, 0, 0, 0, 0, 0, 0}
#define OUT(name, vr) {name, vr, "Real", "output", "continuous", 0, 0, 0, 0, 0, 0, 0, 0}
#define LOCAL(name, vr) {name, vr, "Real", "local", "continuous", 0, 0, 0, 0, 0, 0, 0, 0}
#define PAR(name, vr, var, start) {name, vr, "Real", "parameter", var, 1, start, 0, 0, 0, 0, 0, 0}
#define PAR_GT0(name, vr, var, start) {name, vr, "Real", "parameter", var, 1, start, 1, 1, 0.0, 0, 0, 0}
#define PAR_GE0(name, vr, var, start) {name, vr, "Real", "parameter", var, 1, start, 1, 0, 0.0, 0, 0, 0}

static const Var PLANT_VARS[] = {
    IN("u", 1, 0.0), IN("F_ext", 2, 0.0),
    OUT("x", 10), OUT("v", 11), OUT("a", 12), OUT("p_L", 13), OUT("x_spool", 14),
    PAR_GT0("A_p", 20, "fixed", 0.0013), PAR_GE0("B_v", 21, "fixed", 6400.0), PAR_GT0("C_d", 22, "fixed", 0.67),
    PAR_GE0("F_c", 23, "fixed", 120.0), PAR_GE0("G", 24, "fixed", 100.0), PAR_GT0("M", 25, "fixed", 30.0),
    PAR_GE0("C_ip", 26, "fixed", 2.4e-13), PAR_GT0("K_v", 27, "fixed", 2.0e-5), PAR_GT0("P_s", 28, "fixed", 1.86e7),
    PAR_GT0("L", 29, "fixed", 0.442), PAR_GT0("beta", 30, "fixed", 3.45e8), PAR_GT0("rho", 31, "fixed", 850.0),
    PAR_GE0("x0", 32, "fixed", 0.144), PAR_GT0("v_s", 33, "fixed", 1.0e-3),
    PAR_GT0("dp_t", 34, "fixed", 1.0e5),
    {"valve_wn", 35, "Real", "parameter", "fixed", 1, 0.0, 1, 0, 0.0, 1, 0, 1.0e5},
    {"valve_zeta", 36, "Real", "parameter", "fixed", 1, 0.7, 1, 1, 0.0, 1, 0, 10.0},
    PAR_GT0("valve_u_rated", 37, "fixed", 10.0),
    LOCAL("dp_L", 40), LOCAL("z_lower", 41), LOCAL("z_upper", 42),
};

static const Var FSMC_VARS[] = {
    IN("x_ref", 1, 0.07), IN("v_ref", 2, 0.0), IN("a_ref", 3, 0.0), IN("x", 4, 0.144), IN("v", 5, 0.0),
    IN("a", 6, 0.0),
    OUT("u", 10), OUT("u_eq", 11), OUT("u_sw", 12), OUT("u_fuzzy", 13), OUT("s", 14),
    PAR_GT0("c1", 20, "tunable", 100.0), PAR_GT0("c2", 21, "tunable", 20.0),
    PAR("a1_hat", 22, "tunable", 1.921336581970066), PAR("a2_hat", 23, "tunable", 135420.41652163825),
    PAR("a3_hat", 24, "tunable", 213.90973430792437), PAR_GT0("b_hat", 25, "tunable", 206294.3672391279),
    PAR_GE0("delta1", 26, "tunable", 2.794070348624108e-06), PAR_GE0("delta2", 27, "tunable", 0.19693278832668928),
    PAR_GE0("delta3", 28, "tunable", 0.0003110745152725897),
    {"epsilon", 29, "Real", "parameter", "tunable", 1, 0.3, 1, 0, 0.0, 1, 1, 1.0},
    PAR_GE0("v_bound", 30, "tunable", 0.11), PAR_GE0("u_Fm", 31, "tunable", 0.3),
    PAR_GT0("sigma_phi", 32, "tunable", 100.0), PAR_GE0("gamma_m", 33, "tunable", 1.9651792282601504e-07),
    PAR_GT0("sigma_s", 34, "tunable", 1.0), PAR_GT0("sigma_ds", 35, "tunable", 0.05),
    PAR_GE0("phi_bl", 36, "tunable", 0.0), PAR_GT0("u_max", 37, "tunable", 10.0),
    {"fuzzy_mode", 38, "Integer", "parameter", "tunable", 1, 1.0, 1, 0, 0.0, 1, 0, 3.0},
};

#define INT_PAR(name, vr, start, has_max, max) {name, vr, "Integer", "parameter", "fixed", 1, start, 1, 0, 0.0, has_max, 0, max}

/* The sensor block (Section III-D): the plant's true values in, what the controller receives out. */
static const Var SENSOR_VARS[] = {
    IN("x", 1, 0.144), IN("v", 2, 0.0), IN("a", 3, 0.0), IN("p_L", 4, 0.0),
    OUT("x_meas", 10), OUT("v_est", 11), OUT("a_est", 12), OUT("p_L_meas", 13),
    PAR_GE0("x_resolution", 20, "fixed", 0.0), PAR_GE0("p_resolution", 21, "fixed", 0.0),
    PAR_GE0("p_noise_std", 22, "fixed", 0.0), INT_PAR("seed", 23, 0.0, 0, 0.0), INT_PAR("estimator", 24, 0.0, 1, 3.0),
    PAR_GE0("filter_cutoff", 25, "fixed", 0.0), INT_PAR("delay_samples", 26, 0.0, 1, 16.0),
    PAR_GT0("observer_pole", 27, "fixed", 50.0),
    PAR_GT0("M", 30, "fixed", 30.0), PAR_GT0("A_p", 31, "fixed", 0.0013), PAR_GE0("B_v", 32, "fixed", 6400.0),
    PAR_GE0("F_c", 33, "fixed", 120.0), PAR_GE0("G", 34, "fixed", 100.0),
};

typedef enum { KIND_FSMC, KIND_PLANT, KIND_SENSORS } Kind;

typedef struct {
    const char *id;
    const Var *vars;
    size_t n_vars;
    Kind kind;               /* selects the model-specific inputs, named cases and numerics */
    unsigned int n_internal; /* N_INTERNAL of the model's generated model_vars.h */
    int model_exchange;      /* the FMU provides Model Exchange too */
} Model;

static const Model MODELS[] = {
    {"hydraulic_axis", PLANT_VARS, sizeof PLANT_VARS / sizeof PLANT_VARS[0], KIND_PLANT, 3, 1},
    {"fsmc", FSMC_VARS, sizeof FSMC_VARS / sizeof FSMC_VARS[0], KIND_FSMC, 2, 0},
    /* rng 2, noise, h_prev, x_prev, vf_prev, af_prev, obs 3, obs_w, obs_phi 9, obs_gamma 3, obs_gain 3, latched,
     * head, line 16 x 4 */
    {"axis_sensors", SENSOR_VARS, sizeof SENSOR_VARS / sizeof SENSOR_VARS[0], KIND_SENSORS, 92, 0},
};

static const Model *find_model(const char *id) {
    size_t k;
    for (k = 0; k < sizeof MODELS / sizeof MODELS[0]; k++)
        if (strcmp(MODELS[k].id, id) == 0) return &MODELS[k];
    return NULL;
}

static const Var *var_by_name(const Model *m, const char *name) {
    size_t k;
    for (k = 0; k < m->n_vars; k++)
        if (strcmp(m->vars[k].name, name) == 0) return &m->vars[k];
    fprintf(stderr, "internal error: no variable %s in %s\n", name, m->id);
    exit(2);
}

static unsigned int vr_of(const Model *m, const char *name) { return var_by_name(m, name)->vr; }

static int is_real(const Var *v) { return strcmp(v->type, "Real") == 0; }
/* outputs and locals alike: read, never set */
static int is_output(const Var *v) { return strcmp(v->causality, "output") == 0 || strcmp(v->causality, "local") == 0; }
static int is_input(const Var *v) { return strcmp(v->causality, "input") == 0; }
static int is_fixed(const Var *v) { return strcmp(v->variability, "fixed") == 0; }

/* Index of a variable in the serialized Real or Integer array (declaration order within its type). */
static size_t data_index(const Model *m, const Var *var) {
    size_t k, index = 0;
    for (k = 0; k < m->n_vars && &m->vars[k] != var; k++)
        if (strcmp(m->vars[k].type, var->type) == 0) index++;
    return index;
}

static size_t n_of_type(const Model *m, const char *type) {
    size_t k, n = 0;
    for (k = 0; k < m->n_vars; k++) n += strcmp(m->vars[k].type, type) == 0;
    return n;
}

/* All Real output value references of the model. */
static size_t output_vrs(const Model *m, fmi2ValueReference vr[]) {
    size_t k, n = 0;
    for (k = 0; k < m->n_vars; k++)
        if (is_output(&m->vars[k])) vr[n++] = m->vars[k].vr;
    return n;
}

static int all_finite(const double *x, size_t n) {
    size_t k;
    for (k = 0; k < n; k++)
        if (!isfinite(x[k])) return 0;
    return 1;
}

/* ============================================================================================ instances */

typedef struct {
    const Api *api;
    const Model *model;
    const char *guid;
    LogCtx log;
    fmi2CallbackFunctions cb;
    fmi2Component c;
} Inst;

typedef struct {
    const Api *api;
    const Model *model;
    const char *guid;
} Fmu;

static fmi2Component inst_new(Inst *I, const Fmu *fmu, const char *name, int logging_on) {
    memset(I, 0, sizeof *I);
    I->api = fmu->api;
    I->model = fmu->model;
    I->guid = fmu->guid;
    I->cb.logger = logger;
    I->cb.allocateMemory = test_calloc;
    I->cb.freeMemory = test_free;
    I->cb.stepFinished = NULL;
    I->cb.componentEnvironment = &I->log;
    I->c = fmu->api->Instantiate(name, fmi2CoSimulation, fmu->guid, "file:///nonexistent", &I->cb, fmi2False,
                                 logging_on ? fmi2True : fmi2False);
    return I->c;
}

static void inst_free(Inst *I) {
    if (I->c != NULL) I->api->FreeInstance(I->c);
    I->c = NULL;
}

/* Setup, enter and exit initialization: returns 1 if every call returned fmi2OK. */
static int inst_init(Inst *I, double start, int stop_defined, double stop) {
    return I->api->SetupExperiment(I->c, fmi2False, 0.0, start, stop_defined ? fmi2True : fmi2False, stop) == fmi2OK &&
           I->api->EnterInitializationMode(I->c) == fmi2OK && I->api->ExitInitializationMode(I->c) == fmi2OK;
}

/* A fresh instance in step mode, or a failed check. */
static int inst_step_mode(Inst *I, const Fmu *fmu, const char *name) {
    if (!CHECK(inst_new(I, fmu, name, 0) != NULL, "%s: fmi2Instantiate failed: %s", name, log_last(&I->log))) return 0;
    return CHECK(inst_init(I, 0.0, 0, 0.0), "%s: initialization failed: %s", name, log_last(&I->log));
}

/* Checks that status is `want` and, unless want is fmi2OK, that the logger reported it naming fn (and sub).
 * Failures are reported at the caller's line. */
static int expect_at(int line, Inst *I, fmi2Status got, fmi2Status want, const char *fn, const char *sub,
                     const char *what) {
    int ok = check_impl(got == want, line, "%s: %s returned %s, expected %s (log: %s)", what, fn, status_name(got),
                        status_name(want), log_last(&I->log));
    if (want != fmi2OK)
        ok &= check_impl(log_has(&I->log, want, fn, sub), line,
                         "%s: %s: no %s message naming %s%s%s was logged (log: %s)", what, fn, status_name(want), fn,
                         sub ? " and containing " : "", sub ? sub : "", log_last(&I->log));
    log_clear(&I->log);
    return ok;
}

#define expect(...) expect_at(__LINE__, __VA_ARGS__)

static fmi2Status set_real1(Inst *I, unsigned int vr, double value) {
    fmi2ValueReference r = vr;
    return I->api->SetReal(I->c, &r, 1, &value);
}

static fmi2Status set_int1(Inst *I, unsigned int vr, int value) {
    fmi2ValueReference r = vr;
    fmi2Integer v = value;
    return I->api->SetInteger(I->c, &r, 1, &v);
}

static double get_real1(Inst *I, unsigned int vr, fmi2Status *status) {
    fmi2ValueReference r = vr;
    double value = NAN;
    fmi2Status s = I->api->GetReal(I->c, &r, 1, &value);
    if (status != NULL) *status = s;
    return value;
}

/* Deterministic inputs for step i of sequence `seed`: plausible signals for each model. */
static void inputs_for(const Model *m, unsigned seed, int i, fmi2ValueReference vr[], double value[], size_t *n) {
    double ph = 0.37 * seed, t = 0.001 * i;
    if (m->kind == KIND_PLANT) {
        vr[0] = 1; value[0] = 8.0 * sin(40.0 * t + ph);
        vr[1] = 2; value[1] = 3000.0 * cos(7.0 * t + 2.0 * ph);
        *n = 2;
    } else if (m->kind == KIND_SENSORS) {
        vr[0] = 1; value[0] = 0.144 + 0.05 * sin(3.0 * t + ph);
        vr[1] = 2; value[1] = 0.15 * cos(3.0 * t + ph);
        vr[2] = 3; value[2] = -0.45 * sin(3.0 * t + ph);
        vr[3] = 4; value[3] = 2.0e6 * sin(5.0 * t + 2.0 * ph);
        *n = 4;
    } else {
        vr[0] = 1; value[0] = 0.07 + 0.02 * sin(3.0 * t + ph);
        vr[1] = 2; value[1] = 0.06 * cos(3.0 * t + ph);
        vr[2] = 3; value[2] = -0.18 * sin(3.0 * t + ph);
        vr[3] = 4; value[3] = 0.144 - 0.05 * t + 0.001 * sin(50.0 * t + ph);
        vr[4] = 5; value[4] = -0.05 + 0.05 * cos(50.0 * t + ph);
        vr[5] = 6; value[5] = -2.5 * sin(50.0 * t + ph);
        *n = 6;
    }
}

/* ============================================================================================ serialized layout */

/* The layout documented in fmu_glue.c (version 1); the test knows it so that it can forge buffers with a valid
 * checksum and check that the content validation, not only the CRC, rejects them. */
#define SER_HEADER 96u

static size_t ser_size(const Model *m) {
    return SER_HEADER + 8u * n_of_type(m, "Real") + 4u * n_of_type(m, "Integer") + 8u * m->n_internal + 4u;
}


static void put_u32(unsigned char *p, uint32_t v) {
    int k;
    for (k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
}

static void put_f64(unsigned char *p, double v) {
    uint64_t bits;
    int k;
    memcpy(&bits, &v, sizeof bits);
    for (k = 0; k < 8; k++) p[k] = (unsigned char)(bits >> (8 * k));
}

static void fix_crc(unsigned char *buf, size_t size) { put_u32(buf + size - 4, crc32_ieee(buf, size - 4)); }

/* ============================================================================================ sections */

typedef struct {
    Fmu fmu;
    int has_other;
    Fmu other;
    int quick;
} Ctx;

static void test_platform(const Ctx *X) {
    section("version and platform");
    CHECK(strcmp(X->fmu.api->GetVersion(), "2.0") == 0, "fmi2GetVersion = %s", X->fmu.api->GetVersion());
    CHECK(strcmp(X->fmu.api->GetTypesPlatform(), "default") == 0, "fmi2GetTypesPlatform = %s",
          X->fmu.api->GetTypesPlatform());
}

static void test_instantiate(const Ctx *X) {
    const Api *api = X->fmu.api;
    Inst I;
    fmi2Component c;
    fmi2CallbackFunctions cb;
    LogCtx log;
    char wrong_guid[64];
    long live_before = live_blocks();
    section("fmi2Instantiate");

    memset(&log, 0, sizeof log);
    cb.logger = logger; cb.allocateMemory = test_calloc; cb.freeMemory = test_free; cb.stepFinished = NULL;
    cb.componentEnvironment = &log;

    snprintf(wrong_guid, sizeof wrong_guid, "%s", X->fmu.guid);
    wrong_guid[1] = wrong_guid[1] == '0' ? '1' : '0';
    c = api->Instantiate("wrong_guid", fmi2CoSimulation, wrong_guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "wrong GUID accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "GUID"), "wrong GUID: no message (%s)", log_last(&log));
    log_clear(&log);

    c = api->Instantiate("empty_guid", fmi2CoSimulation, "", "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "empty GUID accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "GUID"), "empty GUID: no message (%s)", log_last(&log));
    log_clear(&log);

    if (X->has_other) {
        c = api->Instantiate("other_guid", fmi2CoSimulation, X->other.guid, "", &cb, fmi2False, fmi2False);
        CHECK(c == NULL, "the other FMU's GUID accepted");
        CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "GUID"), "other GUID: no message (%s)", log_last(&log));
        log_clear(&log);
    }

    c = api->Instantiate("null_guid", fmi2CoSimulation, NULL, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL GUID accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", NULL), "NULL GUID: no message (%s)", log_last(&log));
    log_clear(&log);

    c = api->Instantiate("model_exchange", fmi2ModelExchange, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    if (X->fmu.model->model_exchange) {
        CHECK(c != NULL, "fmi2ModelExchange refused: %s", log_last(&log));
        if (c != NULL) api->FreeInstance(c);
    } else {
        CHECK(c == NULL, "fmi2ModelExchange accepted by a Co-Simulation-only FMU");
        CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "fmuType"), "ModelExchange: no message (%s)", log_last(&log));
    }
    log_clear(&log);

    c = api->Instantiate("bad_type", (fmi2Type)7, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "fmuType 7 accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "fmuType"), "fmuType 7: no message (%s)", log_last(&log));
    log_clear(&log);

    c = api->Instantiate(NULL, fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL instanceName accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "instanceName"), "NULL name: no message (%s)", log_last(&log));
    log_clear(&log);

    c = api->Instantiate("null_functions", fmi2CoSimulation, X->fmu.guid, "", NULL, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL functions accepted");

    cb.allocateMemory = NULL;
    c = api->Instantiate("null_allocate", fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL allocateMemory accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "allocateMemory"), "NULL allocateMemory: no message (%s)",
          log_last(&log));
    log_clear(&log);
    cb.allocateMemory = test_calloc;

    cb.freeMemory = NULL;
    c = api->Instantiate("null_free", fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "NULL freeMemory accepted");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "freeMemory"), "NULL freeMemory: no message (%s)",
          log_last(&log));
    log_clear(&log);
    cb.freeMemory = test_free;

    /* allocation failures: first allocation, second allocation */
    fail_countdown = 1;
    c = api->Instantiate("oom1", fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "instance returned although allocation 1 failed");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "memory"), "oom 1: no message (%s)", log_last(&log));
    log_clear(&log);
    fail_countdown = 2;
    c = api->Instantiate("oom2", fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "instance returned although allocation 2 failed");
    CHECK(log_has(&log, fmi2Error, "fmi2Instantiate", "memory"), "oom 2: no message (%s)", log_last(&log));
    log_clear(&log);
    fail_countdown = 0;
    CHECK(live_blocks() == live_before, "failed instantiations leaked %ld blocks", live_blocks() - live_before);

    /* without a logger, every error path still works */
    cb.logger = NULL;
    c = api->Instantiate("no_logger", fmi2CoSimulation, wrong_guid, "", &cb, fmi2False, fmi2False);
    CHECK(c == NULL, "wrong GUID accepted (no logger)");
    c = api->Instantiate("no_logger", fmi2CoSimulation, X->fmu.guid, "", &cb, fmi2True, fmi2True);
    if (CHECK(c != NULL, "instantiation without a logger failed")) {
        fmi2ValueReference vr = 999999u;
        double value = 0.0;
        CHECK(api->SetReal(c, &vr, 1, &value) == fmi2Error, "unknown vr accepted (no logger)");
        CHECK(api->DoStep(c, 0.0, 1e-3, fmi2True) == fmi2Error, "doStep in error state (no logger)");
        CHECK(api->Reset(c) == fmi2OK, "reset (no logger)");
        api->FreeInstance(c);
    }
    cb.logger = logger;

    /* a valid instance with logging on reports informational messages; names with '%' are harmless */
    if (CHECK(inst_new(&I, &X->fmu, "name with %s %n %% in it", 1) != NULL, "instantiation failed: %s",
              log_last(&I.log))) {
        CHECK(I.log.bad_calls == 0, "logger called with NULL strings or an unescaped '%%'");
        CHECK(I.api->SetDebugLogging(I.c, fmi2False, 0, NULL) == fmi2OK, "fmi2SetDebugLogging(off)");
        inst_free(&I);
    }
    /* many instances at once, freed in a different order */
    {
        Inst many[8];
        int k, made = 0;
        for (k = 0; k < 8; k++) made += inst_new(&many[k], &X->fmu, "many", 0) != NULL;
        CHECK(made == 8, "only %d of 8 instances could be made", made);
        for (k = 0; k < 8; k += 2) inst_free(&many[k]);
        for (k = 1; k < 8; k += 2) inst_free(&many[k]);
    }
    CHECK(live_blocks() == live_before, "instances leaked %ld blocks", live_blocks() - live_before);
}

/* Every function taking a component, called with NULL: fmi2Error (or nothing, for fmi2FreeInstance), no crash. */
static void test_null_instance(const Ctx *X) {
    const Api *a = X->fmu.api;
    fmi2ValueReference vr = 1;
    double r = 0.0;
    fmi2Integer i = 0;
    fmi2Boolean b = 0;
    fmi2String s = "";
    fmi2FMUstate st = NULL;
    size_t size = 0;
    fmi2Byte buf[16] = {0};
    fmi2Status status;
    section("NULL instance");
    a->FreeInstance(NULL);
    CHECK(a->SetDebugLogging(NULL, fmi2True, 0, NULL) == fmi2Error, "SetDebugLogging(NULL)");
    CHECK(a->SetupExperiment(NULL, fmi2False, 0, 0, fmi2False, 0) == fmi2Error, "SetupExperiment(NULL)");
    CHECK(a->EnterInitializationMode(NULL) == fmi2Error, "EnterInitializationMode(NULL)");
    CHECK(a->ExitInitializationMode(NULL) == fmi2Error, "ExitInitializationMode(NULL)");
    CHECK(a->Terminate(NULL) == fmi2Error, "Terminate(NULL)");
    CHECK(a->Reset(NULL) == fmi2Error, "Reset(NULL)");
    CHECK(a->GetReal(NULL, &vr, 1, &r) == fmi2Error, "GetReal(NULL)");
    CHECK(a->GetInteger(NULL, &vr, 1, &i) == fmi2Error, "GetInteger(NULL)");
    CHECK(a->GetBoolean(NULL, &vr, 1, &b) == fmi2Error, "GetBoolean(NULL)");
    CHECK(a->GetString(NULL, &vr, 1, &s) == fmi2Error, "GetString(NULL)");
    CHECK(a->SetReal(NULL, &vr, 1, &r) == fmi2Error, "SetReal(NULL)");
    CHECK(a->SetInteger(NULL, &vr, 1, &i) == fmi2Error, "SetInteger(NULL)");
    CHECK(a->SetBoolean(NULL, &vr, 1, &b) == fmi2Error, "SetBoolean(NULL)");
    CHECK(a->SetString(NULL, &vr, 1, &s) == fmi2Error, "SetString(NULL)");
    CHECK(a->GetFMUstate(NULL, &st) == fmi2Error && st == NULL, "GetFMUstate(NULL)");
    CHECK(a->SetFMUstate(NULL, st) == fmi2Error, "SetFMUstate(NULL)");
    CHECK(a->FreeFMUstate(NULL, &st) == fmi2Error, "FreeFMUstate(NULL)");
    CHECK(a->SerializedFMUstateSize(NULL, st, &size) == fmi2Error, "SerializedFMUstateSize(NULL)");
    CHECK(a->SerializeFMUstate(NULL, st, buf, sizeof buf) == fmi2Error, "SerializeFMUstate(NULL)");
    CHECK(a->DeSerializeFMUstate(NULL, buf, sizeof buf, &st) == fmi2Error && st == NULL, "DeSerializeFMUstate(NULL)");
    CHECK(a->GetDirectionalDerivative(NULL, &vr, 1, &vr, 1, &r, &r) == fmi2Error, "GetDirectionalDerivative(NULL)");
    CHECK(a->SetRealInputDerivatives(NULL, &vr, 1, &i, &r) == fmi2Error, "SetRealInputDerivatives(NULL)");
    CHECK(a->GetRealOutputDerivatives(NULL, &vr, 1, &i, &r) == fmi2Error, "GetRealOutputDerivatives(NULL)");
    CHECK(a->DoStep(NULL, 0.0, 1e-3, fmi2True) == fmi2Error, "DoStep(NULL)");
    CHECK(a->CancelStep(NULL) == fmi2Error, "CancelStep(NULL)");
    status = fmi2OK;
    CHECK(a->GetStatus(NULL, fmi2DoStepStatus, &status) == fmi2Error, "GetStatus(NULL)");
    CHECK(a->GetRealStatus(NULL, fmi2LastSuccessfulTime, &r) == fmi2Error, "GetRealStatus(NULL)");
    CHECK(a->GetIntegerStatus(NULL, fmi2DoStepStatus, &i) == fmi2Error, "GetIntegerStatus(NULL)");
    CHECK(a->GetBooleanStatus(NULL, fmi2Terminated, &b) == fmi2Error, "GetBooleanStatus(NULL)");
    CHECK(a->GetStringStatus(NULL, fmi2PendingStatus, &s) == fmi2Error, "GetStringStatus(NULL)");
}

/* NULL arrays with nvr > 0 are errors naming the function; NULL with nvr = 0 is fine. */
static void test_null_arrays(const Ctx *X) {
    Inst I;
    fmi2ValueReference vr = 1;
    double r = 0.0;
    fmi2Integer i = 0;
    fmi2Boolean b = 0;
    fmi2String s = "";
    fmi2FMUstate st = NULL;
    size_t size = 0;
    fmi2Status status = fmi2OK;
    const Api *a = X->fmu.api;
    section("NULL arguments");

#define NULL_CASE(call, fn, sub)                                                     \
    do {                                                                             \
        if (inst_step_mode(&I, &X->fmu, "nullarg")) {                                \
            log_clear(&I.log);                                                       \
            expect(&I, (call), fmi2Error, fn, sub, #call);                           \
            expect(&I, a->Reset(I.c), fmi2OK, "fmi2Reset", NULL, "reset after " fn); \
        }                                                                            \
        inst_free(&I);                                                               \
    } while (0)

    NULL_CASE(a->GetReal(I.c, NULL, 1, &r), "fmi2GetReal", "NULL");
    NULL_CASE(a->GetReal(I.c, &vr, 1, NULL), "fmi2GetReal", "NULL");
    NULL_CASE(a->GetInteger(I.c, NULL, 1, &i), "fmi2GetInteger", "NULL");
    NULL_CASE(a->GetInteger(I.c, &vr, 1, NULL), "fmi2GetInteger", "NULL");
    NULL_CASE(a->GetBoolean(I.c, NULL, 1, &b), "fmi2GetBoolean", "NULL");
    NULL_CASE(a->GetBoolean(I.c, &vr, 1, NULL), "fmi2GetBoolean", "NULL");
    NULL_CASE(a->GetString(I.c, NULL, 1, &s), "fmi2GetString", "NULL");
    NULL_CASE(a->GetString(I.c, &vr, 1, NULL), "fmi2GetString", "NULL");
    NULL_CASE(a->SetReal(I.c, NULL, 1, &r), "fmi2SetReal", "NULL");
    NULL_CASE(a->SetReal(I.c, &vr, 1, NULL), "fmi2SetReal", "NULL");
    NULL_CASE(a->SetInteger(I.c, NULL, 1, &i), "fmi2SetInteger", "NULL");
    NULL_CASE(a->SetInteger(I.c, &vr, 1, NULL), "fmi2SetInteger", "NULL");
    NULL_CASE(a->SetBoolean(I.c, NULL, 1, &b), "fmi2SetBoolean", "NULL");
    NULL_CASE(a->SetBoolean(I.c, &vr, 1, NULL), "fmi2SetBoolean", "NULL");
    NULL_CASE(a->SetString(I.c, NULL, 1, &s), "fmi2SetString", "NULL");
    NULL_CASE(a->SetString(I.c, &vr, 1, NULL), "fmi2SetString", "NULL");
    NULL_CASE(a->GetFMUstate(I.c, NULL), "fmi2GetFMUstate", "NULL");
    NULL_CASE(a->SetFMUstate(I.c, NULL), "fmi2SetFMUstate", "NULL");
    NULL_CASE(a->FreeFMUstate(I.c, NULL), "fmi2FreeFMUstate", "NULL");
    NULL_CASE(a->SerializedFMUstateSize(I.c, NULL, &size), "fmi2SerializedFMUstateSize", "NULL");
    NULL_CASE(a->SerializeFMUstate(I.c, NULL, NULL, 0), "fmi2SerializeFMUstate", "NULL");
    NULL_CASE(a->DeSerializeFMUstate(I.c, NULL, 100, &st), "fmi2DeSerializeFMUstate", "NULL");
    NULL_CASE(a->GetStatus(I.c, fmi2DoStepStatus, NULL), "fmi2GetStatus", "NULL");
    NULL_CASE(a->GetRealStatus(I.c, fmi2LastSuccessfulTime, NULL), "fmi2GetRealStatus", "NULL");
    NULL_CASE(a->GetIntegerStatus(I.c, fmi2DoStepStatus, NULL), "fmi2GetIntegerStatus", "NULL");
    NULL_CASE(a->GetBooleanStatus(I.c, fmi2Terminated, NULL), "fmi2GetBooleanStatus", "NULL");
    NULL_CASE(a->GetStringStatus(I.c, fmi2PendingStatus, NULL), "fmi2GetStringStatus", "NULL");
    NULL_CASE(a->SetDebugLogging(I.c, fmi2True, 2, NULL), "fmi2SetDebugLogging", "NULL");
    {
        fmi2String cats[2] = {"logAll", NULL};
        NULL_CASE(a->SetDebugLogging(I.c, fmi2True, 2, cats), "fmi2SetDebugLogging", "NULL");
    }
    {
        fmi2String cats[1] = {"no such category %s%n"};
        NULL_CASE(a->SetDebugLogging(I.c, fmi2True, 1, cats), "fmi2SetDebugLogging", "category");
    }
    NULL_CASE(a->SetRealInputDerivatives(I.c, NULL, 1, NULL, NULL), "fmi2SetRealInputDerivatives", NULL);
    NULL_CASE(a->GetRealOutputDerivatives(I.c, NULL, 1, NULL, NULL), "fmi2GetRealOutputDerivatives", NULL);
    NULL_CASE(a->GetDirectionalDerivative(I.c, NULL, 1, NULL, 1, NULL, NULL), "fmi2GetDirectionalDerivative", NULL);
    if (inst_step_mode(&I, &X->fmu, "small_buffer")) {
        fmi2Byte small[8];
        st = NULL;
        expect(&I, a->GetFMUstate(I.c, &st), fmi2OK, "fmi2GetFMUstate", NULL, "get");
        expect(&I, a->SerializeFMUstate(I.c, st, small, sizeof small), fmi2Error, "fmi2SerializeFMUstate", "size",
               "buffer too small");
        expect(&I, a->FreeFMUstate(I.c, &st), fmi2OK, "fmi2FreeFMUstate", NULL, "free in the error state");
    }
    inst_free(&I);

    /* nvr = 0 with NULL arrays is a no-op that returns fmi2OK, in every mode where the call is allowed */
    if (inst_new(&I, &X->fmu, "nvr0", 0) != NULL) {
        fmi2String cats[1] = {"logAll"};
        expect(&I, a->SetReal(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetReal", NULL, "nvr=0 instantiated");
        expect(&I, a->SetInteger(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetInteger", NULL, "nvr=0 instantiated");
        expect(&I, a->SetBoolean(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetBoolean", NULL, "nvr=0 instantiated");
        expect(&I, a->SetString(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetString", NULL, "nvr=0 instantiated");
        expect(&I, a->SetDebugLogging(I.c, fmi2True, 0, NULL), fmi2OK, "fmi2SetDebugLogging", NULL, "n=0");
        expect(&I, a->SetDebugLogging(I.c, fmi2False, 1, cats), fmi2OK, "fmi2SetDebugLogging", NULL, "known category");
        CHECK(inst_init(&I, 0.0, 0, 0.0), "init failed: %s", log_last(&I.log));
        log_clear(&I.log);
        expect(&I, a->GetReal(I.c, NULL, 0, NULL), fmi2OK, "fmi2GetReal", NULL, "nvr=0");
        expect(&I, a->GetInteger(I.c, NULL, 0, NULL), fmi2OK, "fmi2GetInteger", NULL, "nvr=0");
        expect(&I, a->GetBoolean(I.c, NULL, 0, NULL), fmi2OK, "fmi2GetBoolean", NULL, "nvr=0");
        expect(&I, a->GetString(I.c, NULL, 0, NULL), fmi2OK, "fmi2GetString", NULL, "nvr=0");
        expect(&I, a->SetReal(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetReal", NULL, "nvr=0 step mode");
        expect(&I, a->SetInteger(I.c, NULL, 0, NULL), fmi2OK, "fmi2SetInteger", NULL, "nvr=0 step mode");
        expect(&I, a->SetRealInputDerivatives(I.c, NULL, 0, NULL, NULL), fmi2OK, "fmi2SetRealInputDerivatives",
               NULL, "nvr=0");
        expect(&I, a->GetRealOutputDerivatives(I.c, NULL, 0, NULL, NULL), fmi2OK, "fmi2GetRealOutputDerivatives",
               NULL, "nvr=0");
        st = NULL;
        expect(&I, a->FreeFMUstate(I.c, &st), fmi2OK, "fmi2FreeFMUstate", NULL, "*FMUstate = NULL");
        expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2OK, "fmi2DoStep", NULL, "still usable");
        CHECK(I.log.bad_calls == 0, "logger called with NULL strings or an unescaped '%%'");
        inst_free(&I);
    }
    (void)status;
#undef NULL_CASE
}

/* Illegal call sequences: fmi2Error with "illegal call sequence" naming the function; the instance is in the error
 * state afterwards. */
static void test_call_sequences(const Ctx *X) {
    const Api *a = X->fmu.api;
    Inst I;
    fmi2ValueReference vr = X->fmu.model->vars[0].vr, out_vr;
    double r = 0.0;
    fmi2Integer i = 0;
    fmi2Status st = fmi2OK;
    fmi2Boolean b = 0;
    size_t k;
    section("illegal call sequences");
    for (k = 0; k < X->fmu.model->n_vars; k++)
        if (is_output(&X->fmu.model->vars[k])) break;
    out_vr = X->fmu.model->vars[k].vr;

#define SEQ_CASE(prepare, call, fn)                                                                      \
    do {                                                                                                 \
        if (inst_new(&I, &X->fmu, "sequence", 0) != NULL) {                                              \
            int prepared = (prepare);                                                                    \
            CHECK(prepared, "%s: preparation failed: %s", #prepare, log_last(&I.log));                   \
            log_clear(&I.log);                                                                           \
            expect(&I, (call), fmi2Error, fn, "illegal call sequence", #prepare ": " #call);             \
            /* now in the error state: stepping is illegal, getters and reset work */                   \
            expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2Error, "fmi2DoStep", "illegal call sequence", \
                   "doStep after " #call);                                                               \
            expect(&I, a->Reset(I.c), fmi2OK, "fmi2Reset", NULL, "reset after " #call);                 \
            CHECK(inst_init(&I, 0.0, 0, 0.0), "init after reset failed (%s)", log_last(&I.log));         \
            expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2OK, "fmi2DoStep", NULL,                 \
                   "doStep after reset, " #call);                                                        \
        }                                                                                                \
        inst_free(&I);                                                                                   \
    } while (0)

#define P_INST 1
#define P_INIT (a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0) == fmi2OK && a->EnterInitializationMode(I.c) == fmi2OK)
#define P_STEP inst_init(&I, 0.0, 0, 0.0)
#define P_TERM (inst_init(&I, 0.0, 0, 0.0) && a->Terminate(I.c) == fmi2OK)

    /* instantiated */
    SEQ_CASE(P_INST, a->DoStep(I.c, 0.0, 1e-3, fmi2True), "fmi2DoStep");
    SEQ_CASE(P_INST, a->ExitInitializationMode(I.c), "fmi2ExitInitializationMode");
    SEQ_CASE(P_INST, a->GetReal(I.c, &vr, 1, &r), "fmi2GetReal");
    SEQ_CASE(P_INST, a->GetInteger(I.c, &vr, 1, &i), "fmi2GetInteger");
    SEQ_CASE(P_INST, a->GetBoolean(I.c, &vr, 1, &b), "fmi2GetBoolean");
    SEQ_CASE(P_INST, a->Terminate(I.c), "fmi2Terminate");
    SEQ_CASE(P_INST, a->GetStatus(I.c, fmi2DoStepStatus, &st), "fmi2GetStatus");
    SEQ_CASE(P_INST, a->GetRealStatus(I.c, fmi2LastSuccessfulTime, &r), "fmi2GetRealStatus");
    SEQ_CASE(P_INST, a->GetRealOutputDerivatives(I.c, NULL, 0, NULL, NULL), "fmi2GetRealOutputDerivatives");
    SEQ_CASE(P_INST, a->GetDirectionalDerivative(I.c, NULL, 0, NULL, 0, NULL, NULL), "fmi2GetDirectionalDerivative");
    SEQ_CASE(P_INST, a->CancelStep(I.c), "fmi2CancelStep");
    /* initialization mode */
    SEQ_CASE(P_INIT, a->DoStep(I.c, 0.0, 1e-3, fmi2True), "fmi2DoStep");
    SEQ_CASE(P_INIT, a->EnterInitializationMode(I.c), "fmi2EnterInitializationMode");
    SEQ_CASE(P_INIT, a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0), "fmi2SetupExperiment");
    SEQ_CASE(P_INIT, a->Terminate(I.c), "fmi2Terminate");
    SEQ_CASE(P_INIT, a->GetStatus(I.c, fmi2DoStepStatus, &st), "fmi2GetStatus");
    /* step mode */
    SEQ_CASE(P_STEP, a->EnterInitializationMode(I.c), "fmi2EnterInitializationMode");
    SEQ_CASE(P_STEP, a->ExitInitializationMode(I.c), "fmi2ExitInitializationMode");
    SEQ_CASE(P_STEP, a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0), "fmi2SetupExperiment");
    SEQ_CASE(P_STEP, a->CancelStep(I.c), "fmi2CancelStep");
    /* terminated */
    SEQ_CASE(P_TERM, a->DoStep(I.c, 0.0, 1e-3, fmi2True), "fmi2DoStep");
    SEQ_CASE(P_TERM, a->Terminate(I.c), "fmi2Terminate");
    SEQ_CASE(P_TERM, a->SetReal(I.c, &vr, 1, &r), "fmi2SetReal");
    SEQ_CASE(P_TERM, a->ExitInitializationMode(I.c), "fmi2ExitInitializationMode");
    SEQ_CASE(P_TERM, a->EnterInitializationMode(I.c), "fmi2EnterInitializationMode");

    /* legal in terminated: getters, status, state, reset */
    if (inst_new(&I, &X->fmu, "terminated", 0) != NULL) {
        fmi2FMUstate s = NULL;
        CHECK(P_TERM, "terminate failed: %s", log_last(&I.log));
        log_clear(&I.log);
        get_real1(&I, out_vr, &st);
        expect(&I, st, fmi2OK, "fmi2GetReal", NULL, "getReal in terminated");
        expect(&I, a->GetStatus(I.c, fmi2DoStepStatus, &st), fmi2OK, "fmi2GetStatus", NULL, "terminated");
        expect(&I, a->GetFMUstate(I.c, &s), fmi2OK, "fmi2GetFMUstate", NULL, "terminated");
        expect(&I, a->SetFMUstate(I.c, s), fmi2OK, "fmi2SetFMUstate", NULL, "terminated");
        expect(&I, a->FreeFMUstate(I.c, &s), fmi2OK, "fmi2FreeFMUstate", NULL, "terminated");
        expect(&I, a->Reset(I.c), fmi2OK, "fmi2Reset", NULL, "reset in terminated");
        inst_free(&I);
    }

    /* after fmi2Error: only what FMI 2.0 allows */
    if (inst_step_mode(&I, &X->fmu, "error_state")) {
        fmi2FMUstate good = NULL, none = NULL;
        double before, after;
        before = get_real1(&I, out_vr, NULL);
        expect(&I, a->GetFMUstate(I.c, &good), fmi2OK, "fmi2GetFMUstate", NULL, "state before the error");
        expect(&I, a->DoStep(I.c, 0.0, -1.0, fmi2True), fmi2Error, "fmi2DoStep", "communicationStepSize",
               "provoke the error state");
        after = get_real1(&I, out_vr, &st);
        expect(&I, st, fmi2OK, "fmi2GetReal", NULL, "getReal in the error state");
        CHECK(memcmp(&before, &after, sizeof before) == 0, "output changed by the failed call: %.17g -> %.17g",
              before, after);
        expect(&I, a->GetInteger(I.c, NULL, 0, NULL), fmi2OK, "fmi2GetInteger", NULL, "getInteger in error");
        expect(&I, a->SetDebugLogging(I.c, fmi2True, 0, NULL), fmi2OK, "fmi2SetDebugLogging", NULL, "in error");
        expect(&I, a->SetReal(I.c, &vr, 1, &r), fmi2Error, "fmi2SetReal", "illegal call sequence", "in error");
        expect(&I, a->SetInteger(I.c, NULL, 0, NULL), fmi2Error, "fmi2SetInteger", "illegal call sequence",
               "in error");
        expect(&I, a->GetFMUstate(I.c, &none), fmi2Error, "fmi2GetFMUstate", "illegal call sequence", "in error");
        CHECK(none == NULL, "fmi2GetFMUstate in the error state returned a state");
        expect(&I, a->Terminate(I.c), fmi2Error, "fmi2Terminate", "illegal call sequence", "in error");
        expect(&I, a->EnterInitializationMode(I.c), fmi2Error, "fmi2EnterInitializationMode",
               "illegal call sequence", "in error");
        expect(&I, a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0), fmi2Error, "fmi2SetupExperiment",
               "illegal call sequence", "in error");
        /* setFMUstate leaves the error state */
        expect(&I, a->SetFMUstate(I.c, good), fmi2OK, "fmi2SetFMUstate", NULL, "setFMUstate in error");
        expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2OK, "fmi2DoStep", NULL, "doStep after setFMUstate");
        expect(&I, a->FreeFMUstate(I.c, &good), fmi2OK, "fmi2FreeFMUstate", NULL, "free");
        CHECK(good == NULL, "fmi2FreeFMUstate did not clear the pointer");
        expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2Error, "fmi2DoStep", "does not match",
               "second error");
        inst_free(&I); /* free in the error state */
    }
#undef SEQ_CASE
}

/* Unknown and wrong-type value references, outputs, and atomicity of a rejected multi-value set. */
static void test_value_references(const Ctx *X) {
    const Api *a = X->fmu.api;
    const Model *m = X->fmu.model;
    Inst I;
    static const unsigned int unknown[] = {0u, 3u, 7u, 9u, 15u, 19u, 39u, 40u, 99u, 1000u, 65535u, 0x7fffffffu,
                                           0xfffffffeu, 0xffffffffu};
    size_t k, j;
    double r = 0.0;
    fmi2Integer iv = 0;
    fmi2Boolean b = 0;
    fmi2String s = "x";
    section("value references");

    for (k = 0; k < sizeof unknown / sizeof unknown[0]; k++) {
        fmi2ValueReference vr = unknown[k];
        int used = 0;
        for (j = 0; j < m->n_vars; j++) used |= m->vars[j].vr == vr;
        if (used) continue;
        if (inst_step_mode(&I, &X->fmu, "unknown_vr")) {
            expect(&I, a->GetReal(I.c, &vr, 1, &r), fmi2Error, "fmi2GetReal", "value reference", "unknown vr");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->SetReal(I.c, &vr, 1, &r), fmi2Error, "fmi2SetReal", "value reference", "unknown vr");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->GetInteger(I.c, &vr, 1, &iv), fmi2Error, "fmi2GetInteger", "value reference", "unknown vr");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->SetInteger(I.c, &vr, 1, &iv), fmi2Error, "fmi2SetInteger", "value reference", "unknown vr");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->GetBoolean(I.c, &vr, 1, &b), fmi2Error, "fmi2GetBoolean", NULL, "no Boolean variables");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->SetString(I.c, &vr, 1, &s), fmi2Error, "fmi2SetString", NULL, "no String variables");
        }
        inst_free(&I);
    }

    /* wrong type: each variable through the other type's getter and setter */
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        fmi2ValueReference vr = v->vr;
        if (!inst_step_mode(&I, &X->fmu, "wrong_type")) { inst_free(&I); continue; }
        if (is_real(v)) {
            expect(&I, a->GetInteger(I.c, &vr, 1, &iv), fmi2Error, "fmi2GetInteger", v->name, "Real via GetInteger");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->SetInteger(I.c, &vr, 1, &iv), fmi2Error, "fmi2SetInteger", v->name, "Real via SetInteger");
        } else {
            expect(&I, a->GetReal(I.c, &vr, 1, &r), fmi2Error, "fmi2GetReal", v->name, "Integer via GetReal");
            a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
            expect(&I, a->SetReal(I.c, &vr, 1, &r), fmi2Error, "fmi2SetReal", v->name, "Integer via SetReal");
        }
        a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
        expect(&I, a->GetBoolean(I.c, &vr, 1, &b), fmi2Error, "fmi2GetBoolean", NULL, "via GetBoolean");
        a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
        expect(&I, a->SetBoolean(I.c, &vr, 1, &b), fmi2Error, "fmi2SetBoolean", NULL, "via SetBoolean");
        a->Reset(I.c); inst_init(&I, 0, 0, 0); log_clear(&I.log);
        expect(&I, a->GetString(I.c, &vr, 1, &s), fmi2Error, "fmi2GetString", NULL, "via GetString");
        inst_free(&I);
    }

    /* outputs may never be set, in any mode */
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        int mode;
        if (!is_output(v)) continue;
        for (mode = 0; mode < 3; mode++) {
            if (inst_new(&I, &X->fmu, "set_output", 0) == NULL) continue;
            if (mode >= 1) { a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0); a->EnterInitializationMode(I.c); }
            if (mode == 2) a->ExitInitializationMode(I.c);
            log_clear(&I.log);
            expect(&I, set_real1(&I, v->vr, 1.0), fmi2Error, "fmi2SetReal", v->name, "set an output");
            inst_free(&I);
        }
    }

    /* a rejected multi-value call changes nothing, even the values before the bad element */
    if (inst_step_mode(&I, &X->fmu, "atomic")) {
        fmi2ValueReference vrs[3];
        double vals[3], before[2], after[2];
        size_t n_in = 0;
        for (k = 0; k < m->n_vars && n_in < 2; k++)
            if (is_input(&m->vars[k])) vrs[n_in++] = m->vars[k].vr;
        a->GetReal(I.c, vrs, 2, before);
        vals[0] = before[0] + 1.0; vals[1] = before[1] + 2.0; vals[2] = 1.0;
        vrs[2] = 999999u;
        expect(&I, a->SetReal(I.c, vrs, 3, vals), fmi2Error, "fmi2SetReal", "vr[2]", "mixed valid/unknown");
        a->GetReal(I.c, vrs, 2, after);
        CHECK(before[0] == after[0] && before[1] == after[1], "a rejected fmi2SetReal changed values: %g,%g -> %g,%g",
              before[0], before[1], after[0], after[1]);
        inst_free(&I);
    }
}

/* Parameter rules per mode: fixed parameters only before/during initialization; tunable ones also in step mode. */
static void test_parameter_rules(const Ctx *X) {
    const Api *a = X->fmu.api;
    const Model *m = X->fmu.model;
    Inst I;
    size_t k;
    section("parameters per mode");
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        fmi2Status st;
        if (strcmp(v->causality, "parameter") != 0) continue;
        /* instantiated and initialization mode: settable to its start value (and readable back in init) */
        if (inst_new(&I, &X->fmu, "param_rules", 0) != NULL) {
            if (is_real(v)) expect(&I, set_real1(&I, v->vr, v->start), fmi2OK, "fmi2SetReal", NULL, v->name);
            else expect(&I, set_int1(&I, v->vr, (int)v->start), fmi2OK, "fmi2SetInteger", NULL, v->name);
            a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
            a->EnterInitializationMode(I.c);
            if (is_real(v)) {
                double got;
                expect(&I, set_real1(&I, v->vr, v->start), fmi2OK, "fmi2SetReal", NULL, v->name);
                got = get_real1(&I, v->vr, &st);
                CHECK(st == fmi2OK && got == v->start, "%s: read back %.17g, start %.17g", v->name, got, v->start);
            } else {
                expect(&I, set_int1(&I, v->vr, (int)v->start), fmi2OK, "fmi2SetInteger", NULL, v->name);
            }
            CHECK(a->ExitInitializationMode(I.c) == fmi2OK, "exit init: %s", log_last(&I.log));
            log_clear(&I.log);
            if (is_fixed(v)) {
                if (is_real(v))
                    expect(&I, set_real1(&I, v->vr, v->start), fmi2Error, "fmi2SetReal", v->name,
                           "fixed parameter in step mode");
                else
                    expect(&I, set_int1(&I, v->vr, (int)v->start), fmi2Error, "fmi2SetInteger", v->name,
                           "fixed parameter in step mode");
            } else {
                if (is_real(v))
                    expect(&I, set_real1(&I, v->vr, v->start), fmi2OK, "fmi2SetReal", NULL, "tunable in step mode");
                else
                    expect(&I, set_int1(&I, v->vr, (int)v->start), fmi2OK, "fmi2SetInteger", NULL,
                           "tunable in step mode");
                expect(&I, a->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2OK, "fmi2DoStep", NULL, "after tuning");
            }
            inst_free(&I);
        }
    }
    /* a tunable parameter changed in step mode takes effect at once */
    if (m->kind == KIND_FSMC && inst_step_mode(&I, &X->fmu, "tune")) {
        unsigned int u = vr_of(m, "u"), umax = vr_of(m, "u_max");
        double u0 = get_real1(&I, u, NULL), u1;
        expect(&I, set_real1(&I, umax, 1e-3), fmi2OK, "fmi2SetReal", NULL, "u_max = 1e-3");
        u1 = get_real1(&I, u, NULL);
        CHECK(fabs(u1) <= 1e-3 && u1 != u0, "u = %g did not follow u_max = 1e-3 (was %g)", u1, u0);
        inst_free(&I);
    }
}

/* Non-finite values for every Real input and parameter, in each mode where the variable may be set. */
static void test_nonfinite(const Ctx *X) {
    const Model *m = X->fmu.model;
    double values[3];
    Inst I;
    size_t k;
    int j, mode;
    section("non-finite values");
    values[0] = NAN; values[1] = INFINITY; values[2] = -INFINITY;
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        if (!is_real(v) || is_output(v)) continue;
        for (mode = 0; mode < 3; mode++) {
            if (mode == 2 && is_fixed(v)) continue;
            for (j = 0; j < 3; j++) {
                double before, after;
                fmi2Status st;
                if (inst_new(&I, &X->fmu, "nonfinite", 0) == NULL) continue;
                if (mode >= 1) { I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0); I.api->EnterInitializationMode(I.c); }
                if (mode == 2) I.api->ExitInitializationMode(I.c);
                log_clear(&I.log);
                before = mode >= 1 ? get_real1(&I, v->vr, NULL) : v->start;
                expect(&I, set_real1(&I, v->vr, values[j]), fmi2Error, "fmi2SetReal", "not finite", v->name);
                if (mode >= 1) {
                    after = get_real1(&I, v->vr, &st);
                    CHECK(st == fmi2OK && memcmp(&before, &after, sizeof before) == 0,
                          "%s changed by a rejected non-finite value: %g -> %g", v->name, before, after);
                }
                inst_free(&I);
            }
        }
    }
}

/* Out-of-range values: one just beyond each bound is rejected, the bound itself (if inclusive) accepted. */
static void test_bounds(const Ctx *X) {
    const Model *m = X->fmu.model;
    Inst I;
    size_t k;
    section("parameter bounds");
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        double rejected[6], accepted[3];
        int n_rej = 0, n_acc = 0, j;
        if (strcmp(v->causality, "parameter") != 0) continue;
        if (v->has_min) {
            if (v->min_excl) { rejected[n_rej++] = v->min; accepted[n_acc++] = is_real(v) ? nextafter(v->min, INFINITY) : v->min + 1; }
            else { rejected[n_rej++] = is_real(v) ? nextafter(v->min, -INFINITY) : v->min - 1; accepted[n_acc++] = v->min; }
            rejected[n_rej++] = v->min - 1.0;
            rejected[n_rej++] = is_real(v) ? -DBL_MAX : (double)INT_MIN;
        }
        if (v->has_max) {
            if (v->max_excl) { rejected[n_rej++] = v->max; accepted[n_acc++] = is_real(v) ? nextafter(v->max, -INFINITY) : v->max - 1; }
            else { rejected[n_rej++] = is_real(v) ? nextafter(v->max, INFINITY) : v->max + 1; accepted[n_acc++] = v->max; }
            rejected[n_rej++] = is_real(v) ? DBL_MAX : (double)INT_MAX;
        }
        for (j = 0; j < n_rej; j++) {
            int mode;
            for (mode = 0; mode < 3; mode++) {
                fmi2Status st;
                if (mode == 2 && is_fixed(v)) continue;
                if (inst_new(&I, &X->fmu, "bounds", 0) == NULL) continue;
                if (mode >= 1) { I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0); I.api->EnterInitializationMode(I.c); }
                if (mode == 2) I.api->ExitInitializationMode(I.c);
                log_clear(&I.log);
                st = is_real(v) ? set_real1(&I, v->vr, rejected[j]) : set_int1(&I, v->vr, (int)rejected[j]);
                expect(&I, st, fmi2Error, is_real(v) ? "fmi2SetReal" : "fmi2SetInteger", "out of range", v->name);
                inst_free(&I);
            }
        }
        for (j = 0; j < n_acc; j++) {
            fmi2Status st;
            if (inst_new(&I, &X->fmu, "bounds_ok", 0) == NULL) continue;
            st = is_real(v) ? set_real1(&I, v->vr, accepted[j]) : set_int1(&I, v->vr, (int)accepted[j]);
            expect(&I, st, fmi2OK, is_real(v) ? "fmi2SetReal" : "fmi2SetInteger", NULL, v->name);
            inst_free(&I);
        }
    }

    /* named cases of the issue, each with the variable's name in the message */
    if (m->kind == KIND_SENSORS) {
        static const struct { const char *name; double value; } cases[] = {
            {"M", 0.0}, {"M", -30.0}, {"A_p", -0.0}, {"observer_pole", 0.0}, {"x_resolution", -1e-9},
            {"p_resolution", -1.0}, {"p_noise_std", -1e-300}, {"filter_cutoff", -1.0}, {"B_v", -1.0}, {"G", -1.0},
        };
        static const struct { const char *name; int value; } int_cases[] = {
            {"estimator", -1}, {"estimator", 4}, {"estimator", INT_MAX}, {"delay_samples", -1}, {"delay_samples", 17},
            {"delay_samples", INT_MIN}, {"seed", -1}, {"seed", INT_MIN},
        };
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            if (inst_new(&I, &X->fmu, "sensor_case", 0) == NULL) continue;
            expect(&I, set_real1(&I, vr_of(m, cases[k].name), cases[k].value), fmi2Error, "fmi2SetReal",
                   cases[k].name, "named bound case");
            inst_free(&I);
        }
        for (k = 0; k < sizeof int_cases / sizeof int_cases[0]; k++) {
            if (inst_new(&I, &X->fmu, "sensor_int_case", 0) == NULL) continue;
            expect(&I, set_int1(&I, vr_of(m, int_cases[k].name), int_cases[k].value), fmi2Error, "fmi2SetInteger",
                   int_cases[k].name, "named bound case");
            inst_free(&I);
        }
        /* every estimator and the longest delay initialize and step */
        for (k = 0; k <= 3; k++) {
            if (inst_new(&I, &X->fmu, "estimator_ok", 0) == NULL) continue;
            expect(&I, set_int1(&I, vr_of(m, "estimator"), (int)k), fmi2OK, "fmi2SetInteger", NULL, "estimator");
            expect(&I, set_int1(&I, vr_of(m, "delay_samples"), 16), fmi2OK, "fmi2SetInteger", NULL, "delay 16");
            CHECK(inst_init(&I, 0, 0, 0), "estimator %u rejected: %s", (unsigned)k, log_last(&I.log));
            expect(&I, I.api->DoStep(I.c, 0.0, 1e-2, fmi2True), fmi2OK, "fmi2DoStep", NULL, "estimator step");
            inst_free(&I);
        }
    } else if (m->kind == KIND_PLANT) {
        static const struct { const char *name; double value; } cases[] = {
            {"M", 0.0}, {"M", -30.0}, {"P_s", 0.0}, {"P_s", -1.0}, {"L", 0.0}, {"A_p", -0.0}, {"beta", 0.0},
            {"rho", 0.0}, {"v_s", 0.0}, {"dp_t", 0.0}, {"x0", -1e-9}, {"K_v", 0.0}, {"C_d", 0.0}, {"B_v", -1.0}, {"C_ip", -1e-20},
        };
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            if (inst_new(&I, &X->fmu, "plant_case", 0) == NULL) continue;
            expect(&I, set_real1(&I, vr_of(m, cases[k].name), cases[k].value), fmi2Error, "fmi2SetReal",
                   cases[k].name, "named bound case");
            inst_free(&I);
        }
        /* cross-parameter rule x0 <= L, checked on exiting initialization */
        if (inst_new(&I, &X->fmu, "x0_gt_L", 0) != NULL) {
            set_real1(&I, vr_of(m, "L"), 0.2);
            set_real1(&I, vr_of(m, "x0"), 0.3);
            I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
            I.api->EnterInitializationMode(I.c);
            log_clear(&I.log);
            expect(&I, I.api->ExitInitializationMode(I.c), fmi2Error, "fmi2ExitInitializationMode", "x0",
                   "x0 > L");
            expect(&I, I.api->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2Error, "fmi2DoStep", "illegal call sequence",
                   "doStep after rejected init");
            inst_free(&I);
        }
        if (inst_new(&I, &X->fmu, "x0_eq_L", 0) != NULL) {
            fmi2Status st;
            double x;
            set_real1(&I, vr_of(m, "L"), 0.2);
            set_real1(&I, vr_of(m, "x0"), 0.2);
            CHECK(inst_init(&I, 0, 0, 0), "x0 = L rejected: %s", log_last(&I.log));
            x = get_real1(&I, vr_of(m, "x"), &st);
            CHECK(st == fmi2OK && x == 0.2, "x = %g at x0 = L = 0.2", x);
            inst_free(&I);
        }
        /* x0 > L set in initialization mode, then fixed again before exiting: accepted */
        if (inst_new(&I, &X->fmu, "x0_fixed_up", 0) != NULL) {
            I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
            I.api->EnterInitializationMode(I.c);
            set_real1(&I, vr_of(m, "x0"), 1.0);
            set_real1(&I, vr_of(m, "x0"), 0.1);
            expect(&I, I.api->ExitInitializationMode(I.c), fmi2OK, "fmi2ExitInitializationMode", NULL,
                   "x0 corrected");
            inst_free(&I);
        }
    } else {
        static const struct { const char *name; double value; } cases[] = {
            {"epsilon", 1.0}, {"epsilon", 1.5}, {"epsilon", -1e-300}, {"u_max", 0.0}, {"u_max", -10.0},
            {"b_hat", 0.0}, {"c1", 0.0}, {"c2", -1.0}, {"sigma_phi", 0.0}, {"sigma_s", 0.0}, {"sigma_ds", -0.0},
            {"delta1", -1e-9}, {"v_bound", -0.1}, {"phi_bl", -1.0}, {"gamma_m", -1.0}, {"u_Fm", -0.3},
        };
        static const int modes[] = {-1, 4, 100, INT_MIN, INT_MAX};
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            if (!inst_step_mode(&I, &X->fmu, "fsmc_case")) { inst_free(&I); continue; }
            expect(&I, set_real1(&I, vr_of(m, cases[k].name), cases[k].value), fmi2Error, "fmi2SetReal",
                   cases[k].name, "named bound case in step mode");
            inst_free(&I);
        }
        for (k = 0; k < sizeof modes / sizeof modes[0]; k++) {
            if (!inst_step_mode(&I, &X->fmu, "fuzzy_mode")) { inst_free(&I); continue; }
            expect(&I, set_int1(&I, vr_of(m, "fuzzy_mode"), modes[k]), fmi2Error, "fmi2SetInteger", "fuzzy_mode",
                   "fuzzy_mode out of range");
            inst_free(&I);
        }
        for (k = 0; k <= 3; k++) {
            if (!inst_step_mode(&I, &X->fmu, "fuzzy_mode_ok")) { inst_free(&I); continue; }
            expect(&I, set_int1(&I, vr_of(m, "fuzzy_mode"), (int)k), fmi2OK, "fmi2SetInteger", NULL, "fuzzy_mode");
            expect(&I, I.api->DoStep(I.c, 0.0, 1e-3, fmi2True), fmi2OK, "fmi2DoStep", NULL, "fuzzy_mode step");
            inst_free(&I);
        }
    }
}

/* fmi2SetupExperiment and fmi2DoStep arguments. */
static void test_step_arguments(const Ctx *X) {
    const Api *a = X->fmu.api;
    Inst I;
    static const double bad_h[] = {0.0, -0.0, -1e-3, -INFINITY, INFINITY, DBL_MAX * 0.0 - 1.0};
    size_t k;
    section("step and experiment arguments");
    for (k = 0; k < sizeof bad_h / sizeof bad_h[0] + 1; k++) {
        double h = k < sizeof bad_h / sizeof bad_h[0] ? bad_h[k] : NAN;
        if (!inst_step_mode(&I, &X->fmu, "bad_h")) { inst_free(&I); continue; }
        expect(&I, a->DoStep(I.c, 0.0, h, fmi2True), fmi2Error, "fmi2DoStep", "communicationStepSize", "bad h");
        inst_free(&I);
    }
    {
        static const double bad_t[] = {1e-3, -1e-3, 1.0, -1.0, 1e300, -INFINITY, INFINITY};
        for (k = 0; k < sizeof bad_t / sizeof bad_t[0] + 1; k++) {
            double t = k < sizeof bad_t / sizeof bad_t[0] ? bad_t[k] : NAN;
            if (!inst_step_mode(&I, &X->fmu, "bad_t")) { inst_free(&I); continue; }
            expect(&I, a->DoStep(I.c, t, 1e-3, fmi2True), fmi2Error, "fmi2DoStep", "currentCommunicationPoint",
                   "t mismatch");
            inst_free(&I);
        }
    }
    /* the FMU time is the sum of the steps; a non-zero start time is honoured */
    if (inst_new(&I, &X->fmu, "start_time", 0) != NULL) {
        double t;
        CHECK(inst_init(&I, 5.0, 0, 0.0), "init at 5 s: %s", log_last(&I.log));
        expect(&I, a->DoStep(I.c, 5.0, 0.25, fmi2True), fmi2OK, "fmi2DoStep", NULL, "step from 5 s");
        expect(&I, a->GetRealStatus(I.c, fmi2LastSuccessfulTime, &t), fmi2OK, "fmi2GetRealStatus", NULL, "time");
        CHECK(t == 5.25, "lastSuccessfulTime = %.17g, expected 5.25", t);
        expect(&I, a->DoStep(I.c, 5.0, 0.25, fmi2True), fmi2Error, "fmi2DoStep", "does not match", "old time");
        inst_free(&I);
    }
    /* stopTime: steps up to it are accepted, beyond it rejected */
    if (inst_new(&I, &X->fmu, "stop_time", 0) != NULL) {
        CHECK(inst_init(&I, 0.0, 1, 0.01), "init with stop time: %s", log_last(&I.log));
        expect(&I, a->DoStep(I.c, 0.0, 0.005, fmi2True), fmi2OK, "fmi2DoStep", NULL, "step 1 of 2");
        expect(&I, a->DoStep(I.c, 0.005, 0.005, fmi2True), fmi2OK, "fmi2DoStep", NULL, "step 2 of 2 (to stopTime)");
        expect(&I, a->DoStep(I.c, 0.01, 0.005, fmi2True), fmi2Error, "fmi2DoStep", "stopTime", "beyond stopTime");
        inst_free(&I);
    }
    if (inst_new(&I, &X->fmu, "stop_time2", 0) != NULL) {
        CHECK(inst_init(&I, 0.0, 1, 0.01), "init with stop time: %s", log_last(&I.log));
        expect(&I, a->DoStep(I.c, 0.0, 0.02, fmi2True), fmi2Error, "fmi2DoStep", "stopTime", "one step beyond");
        inst_free(&I);
    }
    /* a step too small to advance the time at this magnitude is an error, not a silent no-op */
    if (inst_new(&I, &X->fmu, "time_resolution", 0) != NULL) {
        CHECK(inst_init(&I, 1e20, 0, 0.0), "init at 1e20 s: %s", log_last(&I.log));
        expect(&I, a->DoStep(I.c, 1e20, 1e-6, fmi2True), fmi2Error, "fmi2DoStep", NULL, "t + h == t");
        inst_free(&I);
    }
    /* t + h overflowing */
    if (inst_new(&I, &X->fmu, "overflow", 0) != NULL) {
        CHECK(inst_init(&I, DBL_MAX, 0, 0.0), "init at DBL_MAX: %s", log_last(&I.log));
        expect(&I, a->DoStep(I.c, DBL_MAX, DBL_MAX, fmi2True), fmi2Error, "fmi2DoStep", "not finite", "t + h = inf");
        inst_free(&I);
    }
    /* fmi2SetupExperiment arguments */
    {
        static const struct { int tol_def; double tol, start; int stop_def; double stop; const char *sub; } cases[] = {
            {1, 0.0, 0.0, 0, 0.0, "tolerance"}, {1, -1e-6, 0.0, 0, 0.0, "tolerance"},
            {1, NAN, 0.0, 0, 0.0, "tolerance"}, {1, INFINITY, 0.0, 0, 0.0, "tolerance"},
            {0, 0.0, NAN, 0, 0.0, "startTime"}, {0, 0.0, INFINITY, 0, 0.0, "startTime"},
            {0, 0.0, -INFINITY, 0, 0.0, "startTime"}, {0, 0.0, 1.0, 1, 0.5, "stopTime"},
            {0, 0.0, 0.0, 1, NAN, "stopTime"}, {0, 0.0, 0.0, 1, INFINITY, "stopTime"},
        };
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            if (inst_new(&I, &X->fmu, "setup", 0) == NULL) continue;
            expect(&I, a->SetupExperiment(I.c, cases[k].tol_def, cases[k].tol, cases[k].start, cases[k].stop_def,
                                          cases[k].stop),
                   fmi2Error, "fmi2SetupExperiment", cases[k].sub, "bad experiment");
            inst_free(&I);
        }
        if (inst_new(&I, &X->fmu, "setup_ok", 0) != NULL) {
            expect(&I, a->SetupExperiment(I.c, fmi2False, NAN, 0.0, fmi2False, NAN), fmi2OK, "fmi2SetupExperiment",
                   NULL, "undefined tolerance/stop time may be NaN");
            expect(&I, a->SetupExperiment(I.c, fmi2True, 1e-6, -3.0, fmi2True, -3.0), fmi2OK, "fmi2SetupExperiment",
                   NULL, "negative start, stop = start");
            inst_free(&I);
        }
    }
}

/* Status queries. */
static void test_status(const Ctx *X) {
    const Api *a = X->fmu.api;
    Inst I;
    fmi2Status st = fmi2Error;
    fmi2Real r = -1.0;
    fmi2Integer i = 0;
    fmi2Boolean b = fmi2True;
    fmi2String s = NULL;
    section("status queries");
    if (!inst_step_mode(&I, &X->fmu, "status")) { inst_free(&I); return; }
    a->DoStep(I.c, 0.0, 0.125, fmi2True);
    expect(&I, a->GetStatus(I.c, fmi2DoStepStatus, &st), fmi2OK, "fmi2GetStatus", NULL, "doStepStatus");
    CHECK(st == fmi2OK, "doStepStatus = %s", status_name(st));
    expect(&I, a->GetRealStatus(I.c, fmi2LastSuccessfulTime, &r), fmi2OK, "fmi2GetRealStatus", NULL, "time");
    CHECK(r == 0.125, "lastSuccessfulTime = %g", r);
    expect(&I, a->GetBooleanStatus(I.c, fmi2Terminated, &b), fmi2OK, "fmi2GetBooleanStatus", NULL, "terminated");
    CHECK(b == fmi2False, "fmi2Terminated = %d", b);
    expect(&I, a->GetStatus(I.c, fmi2PendingStatus, &st), fmi2Discard, "fmi2GetStatus", NULL, "pendingStatus");
    expect(&I, a->GetStatus(I.c, (fmi2StatusKind)77, &st), fmi2Discard, "fmi2GetStatus", NULL, "kind 77");
    expect(&I, a->GetRealStatus(I.c, fmi2DoStepStatus, &r), fmi2Discard, "fmi2GetRealStatus", NULL, "kind");
    expect(&I, a->GetIntegerStatus(I.c, fmi2DoStepStatus, &i), fmi2Discard, "fmi2GetIntegerStatus", NULL, "kind");
    expect(&I, a->GetBooleanStatus(I.c, fmi2DoStepStatus, &b), fmi2Discard, "fmi2GetBooleanStatus", NULL, "kind");
    expect(&I, a->GetStringStatus(I.c, fmi2PendingStatus, &s), fmi2Discard, "fmi2GetStringStatus", NULL, "kind");
    /* a discard leaves the instance usable */
    expect(&I, a->DoStep(I.c, 0.125, 0.125, fmi2True), fmi2OK, "fmi2DoStep", NULL, "after discards");
    expect(&I, a->SetRealInputDerivatives(I.c, NULL, 0, NULL, NULL), fmi2OK, "fmi2SetRealInputDerivatives", NULL,
           "nvr=0");
    {
        fmi2ValueReference vr = X->fmu.model->vars[0].vr;
        fmi2Integer order = 1;
        double value = 1.0;
        expect(&I, a->SetRealInputDerivatives(I.c, &vr, 1, &order, &value), fmi2Error, "fmi2SetRealInputDerivatives",
               "not supported", "nvr=1");
    }
    inst_free(&I);
    if (inst_step_mode(&I, &X->fmu, "derivatives")) {
        fmi2ValueReference vr = 10;
        fmi2Integer order = 1;
        double value = 0.0;
        expect(&I, a->GetRealOutputDerivatives(I.c, &vr, 1, &order, &value), fmi2Error,
               "fmi2GetRealOutputDerivatives", "not supported", "nvr=1");
    }
    inst_free(&I);
    if (inst_step_mode(&I, &X->fmu, "directional")) {
        fmi2ValueReference vu = 10, vk = 1;
        double dk = 1.0, du = 0.0;
        expect(&I, a->GetDirectionalDerivative(I.c, &vu, 1, &vk, 1, &dk, &du), fmi2Error,
               "fmi2GetDirectionalDerivative", "not supported", "directional derivative");
    }
    inst_free(&I);
}

/* fmi2Reset returns to the start state: same outputs as a fresh instance, bit for bit. */
static void run_steps(Inst *I, unsigned seed, int n, double h, double *t, double *out, fmi2Status *worst) {
    fmi2ValueReference vr_in[8], vr_out[16];
    double in[8];
    size_t n_in, n_out = output_vrs(I->model, vr_out);
    int i;
    for (i = 0; i < n; i++) {
        fmi2Status st;
        inputs_for(I->model, seed, i, vr_in, in, &n_in);
        st = I->api->SetReal(I->c, vr_in, n_in, in);
        if (st > *worst) *worst = st;
        st = I->api->DoStep(I->c, *t, h, fmi2True);
        if (st > *worst) *worst = st;
        *t += h;
        st = I->api->GetReal(I->c, vr_out, n_out, out + (size_t)i * n_out);
        if (st > *worst) *worst = st;
    }
}

static void test_reset(const Ctx *X) {
    const Api *a = X->fmu.api;
    const Model *m = X->fmu.model;
    Inst A, B;
    enum { N = 40 };
    double out_a[N * 16], out_b[N * 16], t;
    fmi2ValueReference vr_out[16];
    size_t n_out = output_vrs(m, vr_out);
    fmi2Status worst;
    int mode;
    section("fmi2Reset");
    for (mode = 0; mode < 5; mode++) {
        if (inst_new(&A, &X->fmu, "reset_me", 0) == NULL) continue;
        /* put A into a different state: changed parameters, a few steps, then the mode under test */
        if (m->kind == KIND_PLANT) {
            set_real1(&A, vr_of(m, "M"), 55.0);
            set_real1(&A, vr_of(m, "x0"), 0.3);
        } else if (m->kind == KIND_SENSORS) {
            set_real1(&A, vr_of(m, "x_resolution"), 1e-3);
            set_int1(&A, vr_of(m, "delay_samples"), 3);
            set_int1(&A, vr_of(m, "estimator"), 1);
        } else {
            set_real1(&A, vr_of(m, "u_max"), 3.0);
            set_int1(&A, vr_of(m, "fuzzy_mode"), 2);
        }
        a->SetupExperiment(A.c, fmi2False, 0.0, 1.0, fmi2True, 2.0);
        if (mode >= 1) a->EnterInitializationMode(A.c);
        if (mode >= 2) {
            a->ExitInitializationMode(A.c);
            t = 1.0;
            worst = fmi2OK;
            run_steps(&A, 3, 10, 1e-3, &t, out_a, &worst);
            CHECK(worst == fmi2OK, "steps before reset: %s", log_last(&A.log));
        }
        if (mode == 3) a->Terminate(A.c);
        if (mode == 4) a->DoStep(A.c, -5.0, 1.0, fmi2True); /* error state */
        log_clear(&A.log);
        expect(&A, a->Reset(A.c), fmi2OK, "fmi2Reset", NULL, "reset");
        /* parameters are back to their start values */
        a->SetupExperiment(A.c, fmi2False, 0, 0, fmi2False, 0);
        a->EnterInitializationMode(A.c);
        {
            size_t k;
            for (k = 0; k < m->n_vars; k++) {
                const Var *v = &m->vars[k];
                fmi2Status st;
                if (strcmp(v->causality, "parameter") != 0) continue;
                if (is_real(v)) {
                    double got = get_real1(&A, v->vr, &st);
                    CHECK(st == fmi2OK && got == v->start, "after reset %s = %.17g, start %.17g", v->name, got,
                          v->start);
                } else {
                    fmi2ValueReference vr = v->vr;
                    fmi2Integer got = -1;
                    st = a->GetInteger(A.c, &vr, 1, &got);
                    CHECK(st == fmi2OK && got == (int)v->start, "after reset %s = %d", v->name, (int)got);
                }
            }
        }
        CHECK(a->ExitInitializationMode(A.c) == fmi2OK, "exit init after reset: %s", log_last(&A.log));
        if (inst_step_mode(&B, &X->fmu, "fresh")) {
            t = 0.0; worst = fmi2OK;
            run_steps(&A, 5, N, 1e-3, &t, out_a, &worst);
            t = 0.0;
            run_steps(&B, 5, N, 1e-3, &t, out_b, &worst);
            CHECK(worst == fmi2OK, "steps after reset: %s / %s", log_last(&A.log), log_last(&B.log));
            CHECK(memcmp(out_a, out_b, sizeof(double) * N * n_out) == 0,
                  "reset instance (from mode %d) differs from a fresh one", mode);
        }
        inst_free(&B);
        inst_free(&A);
    }
}

/* ---------------------------------------------------------------------------------------- FMU states */

static int serialize(Inst *I, fmi2FMUstate s, unsigned char *buf, size_t cap, size_t *size) {
    if (I->api->SerializedFMUstateSize(I->c, s, size) != fmi2OK) return 0;
    if (*size > cap) return 0;
    return I->api->SerializeFMUstate(I->c, s, (fmi2Byte *)buf, *size) == fmi2OK;
}

/* Deserialize buf into a fresh state of instance I and expect rejection; the state pointer must stay NULL. */
static void expect_rejected(Inst *I, const unsigned char *buf, size_t size, const char *sub, const char *what) {
    fmi2FMUstate s = NULL;
    fmi2Status st = I->api->DeSerializeFMUstate(I->c, (const fmi2Byte *)buf, size, &s);
    expect(I, st, fmi2Error, "fmi2DeSerializeFMUstate", sub, what);
    CHECK(s == NULL, "%s: a rejected buffer produced an FMU state", what);
    if (s != NULL) I->api->FreeFMUstate(I->c, &s);
}

static void test_states(const Ctx *X) {
    const Api *a = X->fmu.api;
    const Model *m = X->fmu.model;
    Inst A, B, E;
    enum { K = 30, N = 40, CAP = 4096 };
    unsigned char buf[CAP], copy[CAP + 64], again[CAP];
    size_t size = 0, size2 = 0, k, expected = ser_size(m);
    fmi2FMUstate s = NULL, s2 = NULL, s_reused;
    fmi2ValueReference vr_out[16];
    size_t n_out = output_vrs(m, vr_out);
    double out_a[N * 16], out_b[N * 16], out_c[N * 16], t, t_k, scratch[K * 16];
    fmi2Status worst = fmi2OK;
    long before_alloc;
    section("FMU state get/set/serialize");

    if (!inst_step_mode(&A, &X->fmu, "state_a")) { inst_free(&A); return; }
    t = 0.0;
    run_steps(&A, 11, K, 1e-3, &t, scratch, &worst);
    t_k = t;
    expect(&A, a->GetFMUstate(A.c, &s), fmi2OK, "fmi2GetFMUstate", NULL, "get");
    CHECK(s != NULL, "fmi2GetFMUstate returned NULL");
    s_reused = s;
    expect(&A, a->GetFMUstate(A.c, &s), fmi2OK, "fmi2GetFMUstate", NULL, "get into an existing state");
    CHECK(s == s_reused, "fmi2GetFMUstate with an existing state allocated a new one");
    CHECK(serialize(&A, s, buf, CAP, &size), "serialize: %s", log_last(&A.log));
    CHECK(size == expected, "serialized size %lu, layout says %lu", (unsigned long)size, (unsigned long)expected);
    CHECK(serialize(&A, s, again, CAP, &size2) && size2 == size && memcmp(buf, again, size) == 0,
          "serializing the same state twice gave different bytes");
    CHECK(memcmp(buf, "FMUSTATE", 8) == 0, "serialized state does not start with the magic");
    memcpy(copy, buf, size);
    fix_crc(copy, size);
    CHECK(memcmp(copy, buf, size) == 0, "the test's CRC-32 differs from the FMU's (layout changed?)");
    CHECK(memcmp(buf + 16, X->fmu.guid, strlen(X->fmu.guid)) == 0, "the GUID is not at offset 16");
    log_clear(&A.log);
    {   /* a larger buffer is fine for serializing; a smaller one is an error */
        unsigned char big[CAP];
        expect(&A, a->SerializeFMUstate(A.c, s, (fmi2Byte *)big, size + 100), fmi2OK, "fmi2SerializeFMUstate", NULL,
               "larger buffer");
        CHECK(memcmp(big, buf, size) == 0, "serializing into a larger buffer wrote different bytes");
    }
    run_steps(&A, 12, N, 1e-3, &t, out_a, &worst);
    CHECK(worst == fmi2OK, "steps: %s", log_last(&A.log));

    /* restore into the same instance: the continuation repeats bit for bit */
    expect(&A, a->SetFMUstate(A.c, s), fmi2OK, "fmi2SetFMUstate", NULL, "rewind");
    t = t_k;
    run_steps(&A, 12, N, 1e-3, &t, out_c, &worst);
    CHECK(worst == fmi2OK && memcmp(out_a, out_c, sizeof(double) * N * n_out) == 0,
          "continuation after fmi2SetFMUstate differs");

    /* deserialize into a fresh, never initialized instance: same continuation bit for bit */
    if (inst_new(&B, &X->fmu, "state_b", 0) != NULL) {
        expect(&B, a->DeSerializeFMUstate(B.c, (const fmi2Byte *)buf, size, &s2), fmi2OK, "fmi2DeSerializeFMUstate",
               NULL, "deserialize a valid buffer");
        expect(&B, a->SetFMUstate(B.c, s2), fmi2OK, "fmi2SetFMUstate", NULL, "set deserialized state");
        t = t_k;
        worst = fmi2OK;
        run_steps(&B, 12, N, 1e-3, &t, out_b, &worst);
        CHECK(worst == fmi2OK, "steps in B: %s", log_last(&B.log));
        CHECK(memcmp(out_a, out_b, sizeof(double) * N * n_out) == 0,
              "continuation from a deserialized state in a fresh instance differs");
        /* re-serializing the restored state gives the same bytes */
        CHECK(serialize(&B, s2, again, CAP, &size2) && size2 == size && memcmp(buf, again, size) == 0,
              "serialize(deserialize(buffer)) != buffer");
        /* deserialize into an existing state object */
        expect(&B, a->DeSerializeFMUstate(B.c, (const fmi2Byte *)buf, size, &s2), fmi2OK, "fmi2DeSerializeFMUstate",
               NULL, "deserialize into an existing state");
        /* a state of instance A restored in instance B */
        expect(&B, a->SetFMUstate(B.c, s), fmi2OK, "fmi2SetFMUstate", NULL, "state of another instance");
        t = t_k;
        run_steps(&B, 12, N, 1e-3, &t, out_b, &worst);
        CHECK(memcmp(out_a, out_b, sizeof(double) * N * n_out) == 0, "state of A restored in B differs");
        expect(&B, a->FreeFMUstate(B.c, &s2), fmi2OK, "fmi2FreeFMUstate", NULL, "free");
        CHECK(s2 == NULL, "fmi2FreeFMUstate did not clear the pointer");
        expect(&B, a->FreeFMUstate(B.c, &s2), fmi2OK, "fmi2FreeFMUstate", NULL, "free NULL again");
    }
    inst_free(&B);

    /* states taken in instantiated, initialization and terminated mode restore those modes */
    if (inst_new(&B, &X->fmu, "state_modes", 0) != NULL) {
        fmi2FMUstate s_inst = NULL, s_init = NULL;
        fmi2Status st;
        expect(&B, a->GetFMUstate(B.c, &s_inst), fmi2OK, "fmi2GetFMUstate", NULL, "in instantiated");
        a->SetupExperiment(B.c, fmi2False, 0, 0, fmi2False, 0);
        a->EnterInitializationMode(B.c);
        expect(&B, a->GetFMUstate(B.c, &s_init), fmi2OK, "fmi2GetFMUstate", NULL, "in initialization mode");
        a->ExitInitializationMode(B.c);
        a->DoStep(B.c, 0.0, 1e-3, fmi2True);
        log_clear(&B.log);
        expect(&B, a->SetFMUstate(B.c, s_inst), fmi2OK, "fmi2SetFMUstate", NULL, "back to instantiated");
        expect(&B, a->DoStep(B.c, 0.0, 1e-3, fmi2True), fmi2Error, "fmi2DoStep", "illegal call sequence",
               "doStep in a restored instantiated state");
        expect(&B, a->SetFMUstate(B.c, s_init), fmi2OK, "fmi2SetFMUstate", NULL, "back to init (from error)");
        expect(&B, a->ExitInitializationMode(B.c), fmi2OK, "fmi2ExitInitializationMode", NULL, "after restore");
        get_real1(&B, vr_out[0], &st);
        CHECK(st == fmi2OK, "getReal after restoring init state");
        /* serialized instantiated / init states round-trip */
        CHECK(serialize(&B, s_init, again, CAP, &size2), "serialize init state");
        {
            fmi2FMUstate s3 = NULL;
            expect(&B, a->DeSerializeFMUstate(B.c, (const fmi2Byte *)again, size2, &s3), fmi2OK,
                   "fmi2DeSerializeFMUstate", NULL, "init state round trip");
            a->FreeFMUstate(B.c, &s3);
        }
        a->FreeFMUstate(B.c, &s_inst);
        a->FreeFMUstate(B.c, &s_init);
    }
    inst_free(&B);

    /* allocation failure in fmi2GetFMUstate / fmi2DeSerializeFMUstate */
    if (inst_step_mode(&E, &X->fmu, "state_oom")) {
        fmi2FMUstate s3 = NULL;
        fail_countdown = 1;
        expect(&E, a->GetFMUstate(E.c, &s3), fmi2Error, "fmi2GetFMUstate", "memory", "out of memory");
        CHECK(s3 == NULL, "state returned although allocation failed");
        fail_countdown = 1;
        expect(&E, a->DeSerializeFMUstate(E.c, (const fmi2Byte *)buf, size, &s3), fmi2Error,
               "fmi2DeSerializeFMUstate", "memory", "out of memory");
        CHECK(s3 == NULL, "state returned although allocation failed");
        fail_countdown = 0;
    }
    inst_free(&E);

    /* ----- rejected buffers; E is reused in its error state (deserializing is allowed in every state) */
    if (inst_new(&E, &X->fmu, "reject", 0) != NULL) {
        unsigned char bad[CAP + 64];
        static const unsigned char masks[] = {0x01, 0x80, 0xFF, 0x5A};
        size_t j;
        /* every truncation, and longer buffers */
        for (k = 0; k < size; k++) {
            memcpy(bad, buf, size);
            expect_rejected(&E, bad, k, "size", "truncated buffer");
        }
        memcpy(bad, buf, size);
        memset(bad + size, 0, 64);
        expect_rejected(&E, bad, size + 1, "size", "one byte too long");
        expect_rejected(&E, bad, size + 64, "size", "64 bytes too long");
        /* every single-byte corruption */
        for (k = 0; k < size; k++) {
            for (j = 0; j < sizeof masks; j++) {
                fmi2FMUstate s3 = NULL;
                fmi2Status st;
                memcpy(bad, buf, size);
                bad[k] ^= masks[j];
                log_clear(&E.log);
                st = a->DeSerializeFMUstate(E.c, (const fmi2Byte *)bad, size, &s3);
                CHECK(st == fmi2Error && s3 == NULL && log_has(&E.log, fmi2Error, "fmi2DeSerializeFMUstate", NULL),
                      "byte %lu ^ 0x%02x: status %s, state %p, log: %s", (unsigned long)k, masks[j], status_name(st),
                      (void *)s3, log_last(&E.log));
                if (s3 != NULL) a->FreeFMUstate(E.c, &s3);
            }
        }

        /* forged buffers with a valid checksum: the content validation must reject them */
#define FORGE(stmt, sub, what)           \
    do {                                 \
        memcpy(bad, buf, size);          \
        stmt;                            \
        fix_crc(bad, size);              \
        expect_rejected(&E, bad, size, sub, what); \
    } while (0)
        FORGE(memcpy(bad, "FMUSTATF", 8), "magic", "bad magic");
        FORGE(put_u32(bad + 8, 2), "version", "version 2");
        FORGE(put_u32(bad + 8, 0), "version", "version 0");
        FORGE(put_u32(bad + 8, 0xFFFFFFFFu), "version", "version 0xFFFFFFFF");
        FORGE(put_u32(bad + 12, (uint32_t)size + 8), "size", "size field");
        FORGE(bad[17] ^= 0x01, "GUID", "GUID changed");
        if (X->has_other) {
            FORGE((memset(bad + 16, 0, 40), memcpy(bad + 16, X->other.guid, strlen(X->other.guid))), "GUID",
                  "foreign GUID");
        }
        FORGE(memset(bad + 16, 0, 40), "GUID", "empty GUID");
        FORGE(memset(bad + 16, 'A', 40), "GUID", "unterminated GUID");
        FORGE(bad[16 + 39] = 'x', "GUID", "GUID padding not zero");
        FORGE(put_u32(bad + 56, (uint32_t)n_of_type(m, "Real") + 1), "counts", "N_REAL");
        FORGE(put_u32(bad + 60, 7), "counts", "N_INTEGER");
        FORGE(put_u32(bad + 64, 0), "counts", "N_INTERNAL");
        FORGE(put_u32(bad + 68, 0), "state", "mode 0");
        FORGE(put_u32(bad + 68, 3), "state", "mode 3");
        FORGE(put_u32(bad + 68, 32), "state", "mode error");
        FORGE(put_u32(bad + 68, 0x80000000u), "state", "mode 2^31");
        FORGE(put_f64(bad + 72, NAN), "time", "time NaN");
        FORGE(put_f64(bad + 72, INFINITY), "time", "time Inf");
        FORGE(put_f64(bad + 80, -INFINITY), "time", "stop time -Inf");
        FORGE(put_u32(bad + 88, 2), "time", "stop flag 2");
        FORGE(put_u32(bad + 88, 0xFFFFFFFFu), NULL, "stop flag -1");
        FORGE(put_u32(bad + 92, 1), NULL, "reserved field not 0");
        for (k = 0; k < m->n_vars; k++) {
            const Var *v = &m->vars[k];
            size_t off = SER_HEADER + (is_real(v) ? 8u * data_index(m, v)
                                                  : 8u * n_of_type(m, "Real") + 4u * data_index(m, v));
            if (is_real(v)) {
                FORGE(put_f64(bad + off, NAN), v->name, "NaN value");
                FORGE(put_f64(bad + off, -INFINITY), v->name, "-Inf value");
            }
            if (v->has_min) {
                if (is_real(v)) FORGE(put_f64(bad + off, v->min_excl ? v->min : v->min - 1.0), v->name, "below min");
                else FORGE(put_u32(bad + off, (uint32_t)(int32_t)(v->min - 1.0)), v->name, "below min");
            }
            if (v->has_max) {
                if (is_real(v)) FORGE(put_f64(bad + off, v->max_excl ? v->max : v->max + 1.0), v->name, "above max");
                else FORGE(put_u32(bad + off, (uint32_t)(int32_t)(v->max + 1.0)), v->name, "above max");
            }
        }
        {
            size_t off_int = SER_HEADER + 8u * n_of_type(m, "Real") + 4u * n_of_type(m, "Integer");
            for (k = 0; k < m->n_internal; k++) FORGE(put_f64(bad + off_int + 8 * k, NAN), "internal", "internal NaN");
        }
        if (m->kind == KIND_PLANT) {
            size_t off_x0 = SER_HEADER + 8u * data_index(m, var_by_name(m, "x0"));
            FORGE(put_f64(bad + off_x0, 1.0), "x0", "x0 > L in a step-mode state");
        }
#undef FORGE
        CHECK(E.log.bad_calls == 0, "logger called with NULL strings or an unescaped '%%'");
        /* after all this the instance can still be brought back by a good state */
        {
            fmi2FMUstate s3 = NULL;
            expect(&E, a->DeSerializeFMUstate(E.c, (const fmi2Byte *)buf, size, &s3), fmi2OK,
                   "fmi2DeSerializeFMUstate", NULL, "good buffer after rejections");
            expect(&E, a->SetFMUstate(E.c, s3), fmi2OK, "fmi2SetFMUstate", NULL, "leave the error state");
            t = t_k;
            worst = fmi2OK;
            run_steps(&E, 12, N, 1e-3, &t, out_b, &worst);
            CHECK(worst == fmi2OK && memcmp(out_a, out_b, sizeof(double) * N * n_out) == 0,
                  "continuation after rejections differs");
            a->FreeFMUstate(E.c, &s3);
        }
    }
    inst_free(&E);

    /* doStep allocates nothing */
    before_alloc = allocations();
    t = t_k;
    a->SetFMUstate(A.c, s);
    run_steps(&A, 12, N, 1e-3, &t, out_c, &worst);
    CHECK(allocations() == before_alloc, "%ld allocations during %d steps", allocations() - before_alloc, N);
    a->FreeFMUstate(A.c, &s);
    inst_free(&A);
}

/* An instance or a state of the other FMU handed to this one: rejected without touching it. */
static void test_foreign(const Ctx *X) {
    const Api *a = X->fmu.api;
    Inst mine, other;
    fmi2FMUstate foreign = NULL, own = NULL;
    fmi2ValueReference vr = 10;
    double r = 0.0, t;
    size_t size = 0;
    unsigned char buf[4096];
    fmi2Status st;
    if (!X->has_other) return;
    section("foreign instances and states");
    if (!inst_step_mode(&mine, &X->fmu, "mine") || !inst_step_mode(&other, &X->other, "other")) {
        inst_free(&mine); inst_free(&other); return;
    }
    CHECK(other.api->GetFMUstate(other.c, &foreign) == fmi2OK, "other FMU: GetFMUstate");
    log_clear(&mine.log);
    expect(&mine, a->SetFMUstate(mine.c, foreign), fmi2Error, "fmi2SetFMUstate", NULL, "foreign state");
    a->Reset(mine.c); inst_init(&mine, 0, 0, 0); log_clear(&mine.log);
    expect(&mine, a->SerializedFMUstateSize(mine.c, foreign, &size), fmi2Error, "fmi2SerializedFMUstateSize", NULL,
           "foreign state");
    a->Reset(mine.c); inst_init(&mine, 0, 0, 0); log_clear(&mine.log);
    expect(&mine, a->SerializeFMUstate(mine.c, foreign, (fmi2Byte *)buf, sizeof buf), fmi2Error,
           "fmi2SerializeFMUstate", NULL, "foreign state");
    a->Reset(mine.c); inst_init(&mine, 0, 0, 0); log_clear(&mine.log);
    expect(&mine, a->GetFMUstate(mine.c, &foreign), fmi2Error, "fmi2GetFMUstate", NULL, "into a foreign state");
    a->Reset(mine.c); inst_init(&mine, 0, 0, 0); log_clear(&mine.log);
    expect(&mine, a->FreeFMUstate(mine.c, &foreign), fmi2Error, "fmi2FreeFMUstate", NULL, "foreign state");
    CHECK(foreign != NULL, "a foreign state was freed and cleared");
    /* the other FMU's serialized state */
    if (other.api->SerializedFMUstateSize(other.c, foreign, &size) == fmi2OK && size <= sizeof buf &&
        other.api->SerializeFMUstate(other.c, foreign, (fmi2Byte *)buf, size) == fmi2OK) {
        a->Reset(mine.c); log_clear(&mine.log);
        expect_rejected(&mine, buf, size, NULL, "the other FMU's serialized state");
    }
    /* the other FMU's instance, handed to this FMU's functions */
    log_clear(&other.log);
    CHECK(a->DoStep(other.c, 0.0, 1e-3, fmi2True) == fmi2Error, "doStep on a foreign instance accepted");
    CHECK(a->GetReal(other.c, &vr, 1, &r) == fmi2Error, "getReal on a foreign instance accepted");
    CHECK(a->SetReal(other.c, &vr, 1, &r) == fmi2Error, "setReal on a foreign instance accepted");
    CHECK(a->Reset(other.c) == fmi2Error, "reset on a foreign instance accepted");
    CHECK(a->GetFMUstate(other.c, &own) == fmi2Error && own == NULL, "getFMUstate on a foreign instance accepted");
    CHECK(a->DeSerializeFMUstate(other.c, (const fmi2Byte *)buf, size, &own) == fmi2Error && own == NULL,
          "deserialize on a foreign instance accepted");
    CHECK(a->SetFMUstate(other.c, foreign) == fmi2Error, "setFMUstate on a foreign instance accepted");
    a->FreeInstance(other.c); /* must be a no-op */
    /* the other instance is untouched and still works */
    t = 0.0;
    st = other.api->DoStep(other.c, t, 1e-3, fmi2True);
    CHECK(st == fmi2OK, "the foreign instance was damaged: doStep -> %s (%s)", status_name(st), log_last(&other.log));
    CHECK(other.api->FreeFMUstate(other.c, &foreign) == fmi2OK && foreign == NULL, "other FMU: free its state");
    inst_free(&other);
    inst_free(&mine);
}

/* ---------------------------------------------------------------------------------------- numerics */

static double lcg_uniform(uint64_t *state) {
    *state = *state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*state >> 11) / 9007199254740992.0;
}

/* Runs the plant from its initial state with constant inputs; returns 1 if every call was fmi2OK and every output
 * finite (and x within the stroke). */
static int plant_run(const Ctx *X, const double *params, int n_params, const unsigned *param_vrs, double u, double f,
                     double h, int n_steps, char *why, size_t why_len) {
    const Model *m = X->fmu.model;
    Inst I;
    fmi2ValueReference vr_out[4] = {10, 11, 12, 13}, vr_in[2] = {1, 2};
    double in[2], out[4], t = 0.0, L = 0.442;
    int i, ok = 1;
    why[0] = '\0';
    if (inst_new(&I, &X->fmu, "grid", 0) == NULL) { snprintf(why, why_len, "instantiate"); return 0; }
    for (i = 0; i < n_params; i++) {
        if (set_real1(&I, param_vrs[i], params[i]) != fmi2OK) { snprintf(why, why_len, "set: %s", log_last(&I.log)); ok = 0; }
        if (param_vrs[i] == vr_of(m, "L")) L = params[i];
    }
    in[0] = u; in[1] = f;
    if (ok && I.api->SetReal(I.c, vr_in, 2, in) != fmi2OK) { snprintf(why, why_len, "inputs: %s", log_last(&I.log)); ok = 0; }
    if (ok && !inst_init(&I, 0.0, 0, 0.0)) { snprintf(why, why_len, "init: %s", log_last(&I.log)); ok = 0; }
    for (i = 0; ok && i < n_steps; i++) {
        fmi2Status st = I.api->DoStep(I.c, t, h, fmi2True);
        t += h;
        if (st != fmi2OK) { snprintf(why, why_len, "step %d: %s", i, log_last(&I.log)); ok = 0; break; }
        st = I.api->GetReal(I.c, vr_out, 4, out);
        if (st != fmi2OK) { snprintf(why, why_len, "getReal: %s", log_last(&I.log)); ok = 0; break; }
        if (!all_finite(out, 4)) {
            snprintf(why, why_len, "step %d: x=%g v=%g a=%g p_L=%g", i, out[0], out[1], out[2], out[3]);
            ok = 0;
        } else if (out[0] < 0.0 || out[0] > L) {
            snprintf(why, why_len, "step %d: x=%g outside [0, %g]", i, out[0], L);
            ok = 0;
        }
    }
    inst_free(&I);
    return ok;
}

static void test_plant_numerics(const Ctx *X) {
    const Model *m = X->fmu.model;
    static const double us[] = {-100.0, -10.0, -0.5, 0.0, 0.5, 10.0, 100.0};
    static const double fs[] = {-1e5, -2e4, 0.0, 2e4, 1e5};
    static const double hs[] = {1e-6, 1e-4, 1e-2, 1.0};
    char why[LOG_TEXT + 64];
    size_t iu, jf, kh;
    int combos = 0;
    uint64_t rng = 0x9E3779B97F4A7C15ull;
    int n_random = 24, r;
    section("plant: no NaN/Inf over the input grid");
    for (iu = 0; iu < sizeof us / sizeof us[0]; iu++) {
        for (jf = 0; jf < sizeof fs / sizeof fs[0]; jf++) {
            for (kh = 0; kh < sizeof hs / sizeof hs[0]; kh++) {
                double h = hs[kh];
                int n = h <= 1e-6 ? 50 : (h <= 1e-4 ? 20 : (h < 1.0 ? 5 : 1));
                /* Resting on an end stop with a large |u| is stiff (the pressure sits at the square-root corner
                 * of the orifice law): a 1 s step at |u| = 100 V costs ~5 s of CPU. The full run makes those
                 * steps with |F_ext| = 1e5 N only; the quick run (sanitizers, valgrind) keeps the cost of each
                 * combination to a few ms. */
                if (h >= 1.0 && fabs(us[iu]) > 10.0 && !(jf == 0 || jf == 4)) continue;
                if (X->quick) {
                    if (h >= 1.0 && fabs(us[iu]) > 0.5) continue;
                    if (h >= 1e-2 && fabs(us[iu]) > 10.0) continue;
                    if (h >= 1e-2) n = 1;
                    if (h >= 1e-4 && fabs(us[iu]) > 10.0) n = 5;
                }
                combos++;
                CHECK(plant_run(X, NULL, 0, NULL, us[iu], fs[jf], h, n, why, sizeof why),
                      "u = %g V, F_ext = %g N, h = %g s: %s", us[iu], fs[jf], h, why);
            }
        }
    }
    printf("   %d grid combinations\n", combos);

    section("plant: random parameter sets within bounds");
    for (r = 0; r < n_random; r++) {
        unsigned vrs[32];
        double ps[32];
        int np = 0;
        size_t k;
        double u = -10.0 + 20.0 * lcg_uniform(&rng), f = -1e5 + 2e5 * lcg_uniform(&rng);
        double h = pow(10.0, -6.0 + 4.0 * lcg_uniform(&rng));
        double L = 0.442;
        for (k = 0; k < m->n_vars; k++) {
            const Var *v = &m->vars[k];
            double value;
            if (strcmp(v->causality, "parameter") != 0 || strcmp(v->name, "x0") == 0) continue;
            /* log-uniform within a factor of 2 of the nominal value; zero allowed where min is inclusive */
            value = v->start * pow(2.0, -1.0 + 2.0 * lcg_uniform(&rng));
            if (v->has_min && !v->min_excl && lcg_uniform(&rng) < 0.15) value = 0.0;
            if (strcmp(v->name, "L") == 0) L = value;
            if (np + 1 >= (int)(sizeof vrs / sizeof vrs[0])) break; /* room for x0 below */
            vrs[np] = v->vr; ps[np] = value; np++;
        }
        vrs[np] = vr_of(m, "x0"); ps[np] = L * lcg_uniform(&rng); np++;
        CHECK(plant_run(X, ps, np, vrs, u, f, h, 10, why, sizeof why), "random set %d (u=%g F=%g h=%g): %s", r, u, f,
              h, why);
    }

    /* extreme but accepted parameters: whatever happens, no fmi2OK comes with a NaN/Inf and every error is
     * reported naming its function */
    section("plant: extreme accepted parameters");
    {
        static const struct { const char *name; double value; double u, f; } cases[] = {
            {"A_p", 1e-300, 10.0, 1e5}, {"M", 1e-300, 10.0, 0.0}, {"M", 1e300, 10.0, 0.0}, {"v_s", 1e-300, 1.0, 0.0},
            {"beta", 1e300, 10.0, 0.0}, {"L", 1e-300, 10.0, 0.0}, {"K_v", 1e300, 1.0, 0.0}, {"rho", 1e-300, 1.0, 0.0},
            {"P_s", 1e300, 1.0, 0.0}, {"G", 1e300, 0.0, 0.0}, {"B_v", 1e300, 10.0, 0.0}, {"A_p", 1e300, 1.0, 0.0},
        };
        size_t k;
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            Inst I;
            fmi2ValueReference vr_out[4] = {10, 11, 12, 13}, vr_in[2] = {1, 2};
            double in[2], out[4], t = 0.0;
            int i;
            fmi2Status st;
            if (inst_new(&I, &X->fmu, "extreme", 0) == NULL) continue;
            CHECK(set_real1(&I, vr_of(m, cases[k].name), cases[k].value) == fmi2OK, "%s = %g rejected",
                  cases[k].name, cases[k].value);
            in[0] = cases[k].u; in[1] = cases[k].f;
            I.api->SetReal(I.c, vr_in, 2, in);
            I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
            I.api->EnterInitializationMode(I.c);
            log_clear(&I.log);
            st = I.api->ExitInitializationMode(I.c);
            if (st != fmi2OK) {
                CHECK(log_has(&I.log, st, "fmi2ExitInitializationMode", NULL), "%s = %g: exit init %s unreported",
                      cases[k].name, cases[k].value, status_name(st));
                inst_free(&I);
                continue;
            }
            for (i = 0; i < 3; i++) {
                log_clear(&I.log);
                st = I.api->GetReal(I.c, vr_out, 4, out);
                if (st != fmi2OK) {
                    CHECK(log_has(&I.log, st, "fmi2GetReal", NULL), "%s: getReal %s unreported", cases[k].name,
                          status_name(st));
                    break;
                }
                CHECK(all_finite(out, 4), "%s = %g: fmi2OK with x=%g v=%g a=%g p_L=%g", cases[k].name,
                      cases[k].value, out[0], out[1], out[2], out[3]);
                st = I.api->DoStep(I.c, t, 1e-3, fmi2True);
                t += 1e-3;
                if (st != fmi2OK) {
                    CHECK(log_has(&I.log, st, "fmi2DoStep", NULL), "%s: doStep %s unreported", cases[k].name,
                          status_name(st));
                    break;
                }
            }
            inst_free(&I);
        }
    }
}

static void test_fsmc_numerics(const Ctx *X) {
    const Model *m = X->fmu.model;
    static const double xs[] = {-1e3, -1.0, 0.0, 0.07, 0.144, 0.5, 1e3};
    static const double vs[] = {-1e3, -0.1, 0.0, 0.1, 1e3};
    fmi2ValueReference vr_in[6] = {1, 2, 3, 4, 5, 6}, vr_out[5] = {10, 11, 12, 13, 14};
    double in[6], out[5];
    size_t a, b, c;
    int mode, bl;
    Inst I;
    long bad = 0, total = 0;
    section("fsmc: finite, saturated output over an input grid");
    for (mode = 0; mode <= 3; mode++) {
        for (bl = 0; bl < 2; bl++) {
            double t = 0.0;
            if (!inst_step_mode(&I, &X->fmu, "fsmc_grid")) { inst_free(&I); continue; }
            set_int1(&I, vr_of(m, "fuzzy_mode"), mode);
            set_real1(&I, vr_of(m, "phi_bl"), bl ? 0.5 : 0.0);
            for (a = 0; a < sizeof xs / sizeof xs[0]; a++)
                for (b = 0; b < sizeof xs / sizeof xs[0]; b++)
                    for (c = 0; c < sizeof vs / sizeof vs[0]; c++) {
                        fmi2Status st;
                        in[0] = xs[a]; in[1] = vs[c]; in[2] = -vs[c]; in[3] = xs[b]; in[4] = vs[(c + 1) % 5];
                        in[5] = vs[(c + 3) % 5];
                        total++;
                        st = I.api->SetReal(I.c, vr_in, 6, in);
                        if (st == fmi2OK) st = I.api->GetReal(I.c, vr_out, 5, out);
                        if (st == fmi2OK) st = I.api->DoStep(I.c, t, 1e-3, fmi2True);
                        t += 1e-3;
                        if (st != fmi2OK || !all_finite(out, 5) || fabs(out[0]) > 10.0) {
                            if (bad++ < 5)
                                CHECK(0, "mode %d, x_ref=%g x=%g v=%g: %s u=%g u_eq=%g u_sw=%g u_fuzzy=%g s=%g (%s)",
                                      mode, in[0], in[3], in[4], status_name(st), out[0], out[1], out[2], out[3],
                                      out[4], log_last(&I.log));
                        }
                    }
            inst_free(&I);
        }
    }
    CHECK(bad == 0, "%ld of %ld grid points gave a non-finite or unsaturated output", bad, total);

    /* extreme but accepted parameters and inputs: fmi2OK only with finite outputs, otherwise a reported error */
    section("fsmc: extreme accepted values");
    {
        static const struct { const char *name; double value; double x; } cases[] = {
            {"v_bound", 1e308, 0.07}, {"v_bound", 1e308, 0.144}, {"epsilon", 0.9999999999999999, 0.144},
            {"a2_hat", 1e308, 0.144}, {"a2_hat", -1e308, 1e3}, {"b_hat", 1e-300, 0.144}, {"c1", 1e308, 0.144},
            {"delta2", 1e308, 0.144}, {"x", 1e308, 1e308}, {"x", -1e308, 1e308}, {"u_Fm", 1e308, 0.144},
            {"gamma_m", 1e308, 0.144}, {"sigma_phi", 1e-320, 0.144}, {"phi_bl", 1e-320, 0.144},
        };
        size_t k;
        for (k = 0; k < sizeof cases / sizeof cases[0]; k++) {
            fmi2Status st;
            int i;
            double t = 0.0;
            if (!inst_step_mode(&I, &X->fmu, "fsmc_extreme")) { inst_free(&I); continue; }
            set_int1(&I, vr_of(m, "fuzzy_mode"), (int)(k % 4));
            CHECK(set_real1(&I, vr_of(m, cases[k].name), cases[k].value) == fmi2OK, "%s = %g rejected",
                  cases[k].name, cases[k].value);
            if (strcmp(cases[k].name, "x") != 0) set_real1(&I, vr_of(m, "x"), cases[k].x);
            for (i = 0; i < 3; i++) {
                log_clear(&I.log);
                st = I.api->GetReal(I.c, vr_out, 5, out);
                if (st != fmi2OK) {
                    CHECK(log_has(&I.log, st, "fmi2GetReal", NULL), "%s: getReal %s unreported", cases[k].name,
                          status_name(st));
                    break;
                }
                CHECK(all_finite(out, 5), "%s = %g: fmi2OK with u=%g u_eq=%g u_sw=%g u_fuzzy=%g s=%g", cases[k].name,
                      cases[k].value, out[0], out[1], out[2], out[3], out[4]);
                st = I.api->DoStep(I.c, t, 1e-3, fmi2True);
                t += 1e-3;
                if (st != fmi2OK) {
                    CHECK(log_has(&I.log, st, "fmi2DoStep", NULL), "%s: doStep %s unreported", cases[k].name,
                          status_name(st));
                    break;
                }
                /* a state taken now must be accepted back */
                {
                    fmi2FMUstate s = NULL, s2 = NULL;
                    unsigned char buf[4096];
                    size_t size = 0;
                    if (I.api->GetFMUstate(I.c, &s) == fmi2OK && serialize(&I, s, buf, sizeof buf, &size)) {
                        CHECK(I.api->DeSerializeFMUstate(I.c, (const fmi2Byte *)buf, size, &s2) == fmi2OK,
                              "%s = %g: the FMU rejects its own state: %s", cases[k].name, cases[k].value,
                              log_last(&I.log));
                    }
                    I.api->FreeFMUstate(I.c, &s);
                    I.api->FreeFMUstate(I.c, &s2);
                }
            }
            inst_free(&I);
        }
    }
}

/* ---------------------------------------------------------------------------------------- threads */

typedef struct {
    const Ctx *X;
    unsigned seed;
    int n_instances, n_steps;
    uint64_t digest;
    int failures;
} Job;

static uint64_t fnv1a(uint64_t h, const void *p, size_t n) {
    const unsigned char *b = (const unsigned char *)p;
    size_t k;
    for (k = 0; k < n; k++) h = (h ^ b[k]) * 1099511628211ull;
    return h;
}

/* Several interleaved instances with a state save/serialize/restore in the middle; digest of every output. */
static void *run_job(void *arg) {
    Job *job = (Job *)arg;
    Inst insts[4];
    fmi2FMUstate states[4];
    double t[4];
    fmi2ValueReference vr_in[8], vr_out[16];
    double in[8], out[16];
    size_t n_in, n_out = output_vrs(job->X->fmu.model, vr_out);
    int k, i;
    job->digest = 1469598103934665603ull;
    job->failures = 0;
    for (k = 0; k < job->n_instances; k++) {
        states[k] = NULL;
        t[k] = 0.0;
        if (inst_new(&insts[k], &job->X->fmu, "thread", 0) == NULL || !inst_init(&insts[k], 0.0, 0, 0.0)) {
            job->failures++;
        }
    }
    for (i = 0; i < job->n_steps; i++) {
        for (k = 0; k < job->n_instances; k++) {
            Inst *I = &insts[k];
            unsigned seed = job->seed * 16u + (unsigned)k;
            if (I->c == NULL) continue;
            inputs_for(I->model, seed, i, vr_in, in, &n_in);
            if (I->api->SetReal(I->c, vr_in, n_in, in) != fmi2OK) job->failures++;
            if (I->api->DoStep(I->c, t[k], 1e-3, fmi2True) != fmi2OK) job->failures++;
            t[k] += 1e-3;
            if (I->api->GetReal(I->c, vr_out, n_out, out) != fmi2OK) job->failures++;
            job->digest = fnv1a(job->digest, out, n_out * sizeof out[0]);
            if (i == job->n_steps / 3) {
                if (I->api->GetFMUstate(I->c, &states[k]) != fmi2OK) job->failures++;
            }
            if (i == 2 * job->n_steps / 3) { /* serialize, deserialize, restore: must not change the result */
                unsigned char buf[4096];
                size_t size = 0;
                fmi2FMUstate now = NULL;
                if (I->api->GetFMUstate(I->c, &now) != fmi2OK || !serialize(I, now, buf, sizeof buf, &size) ||
                    I->api->DeSerializeFMUstate(I->c, (const fmi2Byte *)buf, size, &states[k]) != fmi2OK ||
                    I->api->SetFMUstate(I->c, states[k]) != fmi2OK)
                    job->failures++;
                I->api->FreeFMUstate(I->c, &now);
            }
        }
    }
    for (k = 0; k < job->n_instances; k++) {
        if (insts[k].c != NULL && states[k] != NULL) insts[k].api->FreeFMUstate(insts[k].c, &states[k]);
        inst_free(&insts[k]);
    }
    return NULL;
}

/* Sensor block (Section III-D) numerics, against the definitions in model.toml, not against the model's code:
 * the default sensor is ideal (every input passed through bit for bit), quantization rounds to the nearest multiple
 * of the resolution, delay_samples = k outputs sample n - k (sample 0 while n < k), the noise generator is
 * reproducible from its seed and has the configured standard deviation, and estimator 1 (filter_cutoff = 0) is the
 * backward difference of x_meas and of v_est. */
static void sensor_set_inputs(Inst *I, double x, double v, double a, double p) {
    fmi2ValueReference vr[4] = {1, 2, 3, 4};
    double in[4];
    in[0] = x; in[1] = v; in[2] = a; in[3] = p;
    I->api->SetReal(I->c, vr, 4, in);
}

static int sensor_get_outputs(Inst *I, double out[4]) {
    fmi2ValueReference vr[4] = {10, 11, 12, 13};
    return I->api->GetReal(I->c, vr, 4, out) == fmi2OK;
}

static void test_sensor_numerics(const Ctx *X) {
    const Model *m = X->fmu.model;
    static const double xs[] = {-1e3, -1.0, -0.0, 0.0, 1e-300, 0.07, 0.144, 0.442, 1e3};
    static const double vs[] = {-1e3, -0.1, 0.0, 0.1, 1e3};
    static const double ps[] = {-1e9, -2.0e6, 0.0, 1.0, 1.86e7};
    static const int delays[] = {1, 3, 16};
    const double h = 1e-2;
    double out[4], t;
    size_t a, b, c, k;
    int n;
    Inst I;

    section("axis_sensors: the default sensor passes every input through exactly");
    if (inst_step_mode(&I, &X->fmu, "sensor_ideal")) {
        t = 0.0;
        for (a = 0; a < sizeof xs / sizeof xs[0]; a++)
            for (b = 0; b < sizeof vs / sizeof vs[0]; b++)
                for (c = 0; c < sizeof ps / sizeof ps[0]; c++) {
                    double acc = -3.0 * vs[b];
                    sensor_set_inputs(&I, xs[a], vs[b], acc, ps[c]);
                    CHECK(sensor_get_outputs(&I, out) && memcmp(&out[0], &xs[a], sizeof out[0]) == 0 &&
                              out[1] == vs[b] && out[2] == acc && out[3] == ps[c],
                          "ideal sensor at x=%g v=%g a=%g p_L=%g gave (%g, %g, %g, %g)", xs[a], vs[b], acc, ps[c],
                          out[0], out[1], out[2], out[3]);
                    CHECK(I.api->DoStep(I.c, t, h, fmi2True) == fmi2OK, "step at t=%g: %s", t, log_last(&I.log));
                    t += h;
                }
        inst_free(&I);
    }

    section("axis_sensors: quantization to the nearest multiple of the resolution");
    if (inst_new(&I, &X->fmu, "sensor_quantized", 0) != NULL) {
        const double rx = 1.079e-4, rp = 5.0e3;
        set_real1(&I, vr_of(m, "x_resolution"), rx);
        set_real1(&I, vr_of(m, "p_resolution"), rp);
        if (CHECK(inst_init(&I, 0, 0, 0), "quantized sensor: initialization failed: %s", log_last(&I.log))) {
            t = 0.0;
            for (n = 0; n < 400; n++) {
                const double x = -0.01 + 0.00123457 * n, p = -2.0e6 + 12345.678 * n;
                double qx, qp;
                sensor_set_inputs(&I, x, 0.0, 0.0, p);
                if (!CHECK(sensor_get_outputs(&I, out), "GetReal failed: %s", log_last(&I.log))) break;
                qx = out[0] / rx;
                qp = out[3] / rp;
                CHECK(fabs(qx - floor(qx + 0.5)) < 1e-6 && fabs(out[0] - x) <= 0.5 * rx * (1.0 + 1e-9),
                      "x = %.17g, resolution %g: x_meas = %.17g is not the nearest multiple", x, rx, out[0]);
                CHECK(fabs(qp - floor(qp + 0.5)) < 1e-6 && fabs(out[3] - p) <= 0.5 * rp * (1.0 + 1e-9),
                      "p_L = %.17g, resolution %g: p_L_meas = %.17g is not the nearest multiple", p, rp, out[3]);
                CHECK(I.api->DoStep(I.c, t, h, fmi2True) == fmi2OK, "step at t=%g: %s", t, log_last(&I.log));
                t += h;
            }
        }
        inst_free(&I);
    }

    section("axis_sensors: delay_samples = k outputs sample n - k (sample 0 while n < k)");
    for (k = 0; k < sizeof delays / sizeof delays[0]; k++) {
        if (inst_new(&I, &X->fmu, "sensor_delay", 0) == NULL) continue;
        set_int1(&I, vr_of(m, "delay_samples"), delays[k]);
        if (CHECK(inst_init(&I, 0, 0, 0), "delay %d: initialization failed: %s", delays[k], log_last(&I.log))) {
            t = 0.0;
            for (n = 0; n < 50; n++) {
                const int src = n >= delays[k] ? n - delays[k] : 0;
                const double x_src = 0.1 + 0.001 * src, p_src = 1.0e5 * src;
                sensor_set_inputs(&I, 0.1 + 0.001 * n, 0.01 * n, -0.02 * n, 1.0e5 * n);
                CHECK(sensor_get_outputs(&I, out) && out[0] == x_src && out[1] == 0.01 * src &&
                          out[2] == -0.02 * src && out[3] == p_src,
                      "delay %d, sample %d: outputs (%g, %g, %g, %g), expected those of sample %d", delays[k], n,
                      out[0], out[1], out[2], out[3], src);
                CHECK(I.api->DoStep(I.c, t, h, fmi2True) == fmi2OK, "step at t=%g: %s", t, log_last(&I.log));
                t += h;
            }
        }
        inst_free(&I);
    }

    section("axis_sensors: pressure noise, reproducible from the seed, of the configured standard deviation");
    {
        enum { N_NOISE = 4000 };
        static const int seeds[] = {7, 7, 8};
        static double draws[3][N_NOISE];
        const double sigma = 1000.0;
        int run, ok[3] = {0, 0, 0};
        for (run = 0; run < 3; run++) {
            if (inst_new(&I, &X->fmu, "sensor_noise", 0) == NULL) continue;
            set_real1(&I, vr_of(m, "p_noise_std"), sigma);
            set_int1(&I, vr_of(m, "seed"), seeds[run]);
            if (CHECK(inst_init(&I, 0, 0, 0), "noise: initialization failed: %s", log_last(&I.log))) {
                ok[run] = 1;
                t = 0.0;
                for (n = 0; n < N_NOISE && ok[run]; n++) {
                    sensor_set_inputs(&I, 0.144, 0.0, 0.0, 1.0e6);
                    ok[run] = sensor_get_outputs(&I, out) && I.api->DoStep(I.c, t, h, fmi2True) == fmi2OK;
                    draws[run][n] = out[3] - 1.0e6;
                    t += h;
                }
                CHECK(ok[run], "noise run %d failed at sample %d: %s", run, n, log_last(&I.log));
            }
            inst_free(&I);
        }
        if (ok[0] && ok[1] && ok[2]) {
            double mean = 0.0, var = 0.0;
            int differ = 0;
            CHECK(memcmp(draws[0], draws[1], sizeof draws[0]) == 0, "seed 7 twice gave two different noise sequences");
            for (n = 0; n < N_NOISE; n++) differ += draws[0][n] != draws[2][n];
            CHECK(differ > N_NOISE / 2, "seeds 7 and 8 gave the same noise at %d of %d samples", N_NOISE - differ,
                  (int)N_NOISE);
            for (n = 0; n < N_NOISE; n++) mean += draws[0][n];
            mean /= N_NOISE;
            for (n = 0; n < N_NOISE; n++) var += (draws[0][n] - mean) * (draws[0][n] - mean);
            var /= N_NOISE - 1;
            /* 5 standard errors: sigma / sqrt(N) for the mean, about sigma / sqrt(2 N) for the deviation */
            CHECK(fabs(mean) < 5.0 * sigma / sqrt((double)N_NOISE), "noise mean %g over %d samples", mean,
                  (int)N_NOISE);
            CHECK(fabs(sqrt(var) / sigma - 1.0) < 5.0 / sqrt(2.0 * N_NOISE), "noise deviation %g, expected %g",
                  sqrt(var), sigma);
        }
    }

    section("axis_sensors: estimator 1 without filter is the backward difference of x_meas and of v_est");
    if (inst_new(&I, &X->fmu, "sensor_differences", 0) != NULL) {
        set_int1(&I, vr_of(m, "estimator"), 1);
        if (CHECK(inst_init(&I, 0, 0, 0), "estimator 1: initialization failed: %s", log_last(&I.log))) {
            double x_prev = 0.0, v_prev = 0.0;
            t = 0.0;
            for (n = 0; n < 200; n++) {
                const double x = 0.144 + 0.05 * sin(3.0 * t);
                const double v_want = n == 0 ? 0.0 : (x - x_prev) / h;
                const double a_want = n == 0 ? 0.0 : (v_want - v_prev) / h;
                /* v and a inputs far off: estimator 1 must not use them */
                sensor_set_inputs(&I, x, 99.0, -99.0, 0.0);
                CHECK(sensor_get_outputs(&I, out) && out[0] == x &&
                          fabs(out[1] - v_want) <= 1e-9 * (1.0 + fabs(v_want)) &&
                          fabs(out[2] - a_want) <= 1e-9 * (1.0 + fabs(a_want)),
                      "estimator 1, sample %d: v_est %.17g (want %.17g), a_est %.17g (want %.17g)", n, out[1],
                      v_want, out[2], a_want);
                CHECK(I.api->DoStep(I.c, t, h, fmi2True) == fmi2OK, "step at t=%g: %s", t, log_last(&I.log));
                x_prev = x;
                v_prev = v_want;
                t += h;
            }
        }
        inst_free(&I);
    }
}

static void test_threads(const Ctx *X) {
    enum { MAX_THREADS = 6 };
    int n_threads = MAX_THREADS, k;
    Job jobs[MAX_THREADS], serial[MAX_THREADS];
    pthread_t tids[MAX_THREADS];
    int started[MAX_THREADS];
    section("threads");
    for (k = 0; k < n_threads; k++) {
        jobs[k].X = X;
        jobs[k].seed = (unsigned)k + 1u;
        jobs[k].n_instances = 4;
        jobs[k].n_steps = 300;
        serial[k] = jobs[k];
    }
    for (k = 0; k < n_threads; k++) run_job(&serial[k]); /* one at a time */
    for (k = 0; k < n_threads; k++) started[k] = pthread_create(&tids[k], NULL, run_job, &jobs[k]) == 0;
    for (k = 0; k < n_threads; k++) {
        CHECK(started[k], "pthread_create failed");
        if (started[k]) pthread_join(tids[k], NULL);
    }
    for (k = 0; k < n_threads; k++) {
        CHECK(serial[k].failures == 0, "serial job %d: %d failed calls", k, serial[k].failures);
        CHECK(jobs[k].failures == 0, "threaded job %d: %d failed calls", k, jobs[k].failures);
        CHECK(jobs[k].digest == serial[k].digest, "job %d: threaded results differ from serial ones", k);
    }
    /* the same seed in two threads at once gives the same digest */
    if (n_threads >= 2) {
        Job twin[2];
        twin[0] = serial[0];
        twin[1] = serial[0];
        started[0] = pthread_create(&tids[0], NULL, run_job, &twin[0]) == 0;
        started[1] = pthread_create(&tids[1], NULL, run_job, &twin[1]) == 0;
        if (started[0]) pthread_join(tids[0], NULL);
        if (started[1]) pthread_join(tids[1], NULL);
        CHECK(started[0] && started[1] && twin[0].digest == serial[0].digest && twin[1].digest == serial[0].digest,
              "identical jobs in parallel gave different results");
    }
}

/* ============================================================================================ Model Exchange */

/* A fresh Model Exchange instance, initialized (Event Mode) and, with continuous, in Continuous-Time Mode. */
static int me_ready(Inst *I, const Fmu *fmu, int continuous) {
    fmi2EventInfo info;
    memset(I, 0, sizeof *I);
    I->api = fmu->api;
    I->model = fmu->model;
    I->guid = fmu->guid;
    I->cb.logger = logger;
    I->cb.allocateMemory = test_calloc;
    I->cb.freeMemory = test_free;
    I->cb.componentEnvironment = &I->log;
    I->c = fmu->api->Instantiate("me", fmi2ModelExchange, fmu->guid, "", &I->cb, fmi2False, fmi2False);
    if (!CHECK(I->c != NULL, "Model Exchange instantiation failed: %s", log_last(&I->log))) return 0;
    if (!CHECK(inst_init(I, 0.0, 0, 0.0), "ME initialization failed: %s", log_last(&I->log))) return 0;
    if (!continuous) return 1;
    return CHECK(I->api->NewDiscreteStates(I->c, &info) == fmi2OK && I->api->EnterContinuousTimeMode(I->c) == fmi2OK,
                 "into Continuous-Time Mode: %s", log_last(&I->log));
}

/* The plant's equations (model.c's header), written again: dx/dt, dv/dt, dp_L/dt of the free piston with the
 * ideal valve above the orifice transition, at the default parameters (Table I). */
static void plant_equations(const double y[3], double u, double f_ext, double dy[3]) {
    const double A = 0.0013, B = 6400.0, Cd = 0.67, Fc = 120.0, G = 100.0, M = 30.0, Cip = 2.4e-13, Kv = 2.0e-5,
                 Ps = 1.86e7, L = 0.442, beta = 3.45e8, rho = 850.0, vs = 1.0e-3;
    const double sgn = (u > 0) - (u < 0);
    dy[0] = y[1];
    dy[1] = (A * y[2] - B * y[1] - Fc * tanh(y[1] / vs) - G * y[0] - f_ext) / M;
    dy[2] = 4.0 * beta / (A * L) * (Cd * Kv * u * sqrt((Ps - sgn * y[2]) / rho) - A * y[1] - Cip * y[2]);
}

static void test_model_exchange(const Ctx *X) {
    const Api *a = X->fmu.api;
    Inst I;
    fmi2EventInfo info;
    fmi2Boolean enter_event = fmi2True, terminate = fmi2True;
    double x[4], dx[4], z[3], nominal[4], want[3];
    fmi2ValueReference vr_u, vr_wn;
    fmi2FMUstate state = NULL;
    fmi2Status status;
    size_t k;
    section("Model Exchange");
    if (!X->fmu.model->model_exchange) {
        CHECK(a->SetTime == NULL && a->GetDerivatives == NULL, "a Co-Simulation-only FMU exports fmi2GetDerivatives");
        return;
    }
    if (!CHECK(a->SetTime && a->SetContinuousStates && a->GetDerivatives && a->GetEventIndicators &&
               a->GetContinuousStates && a->GetNominalsOfContinuousStates && a->EnterEventMode &&
               a->NewDiscreteStates && a->EnterContinuousTimeMode && a->CompletedIntegratorStep,
               "a Model Exchange function is not exported"))
        return;
    vr_u = vr_of(X->fmu.model, "u");
    vr_wn = vr_of(X->fmu.model, "valve_wn");

    /* instantiated: the nominals only */
    if (me_ready(&I, &X->fmu, 0)) inst_free(&I);
    memset(&I, 0, sizeof I);
    I.api = a;
    I.cb.logger = logger; I.cb.allocateMemory = test_calloc; I.cb.freeMemory = test_free;
    I.cb.componentEnvironment = &I.log;
    I.c = a->Instantiate("me", fmi2ModelExchange, X->fmu.guid, "", &I.cb, fmi2False, fmi2False);
    if (CHECK(I.c != NULL, "ME instance")) {
        expect(&I, a->GetNominalsOfContinuousStates(I.c, nominal, 3), fmi2OK, "fmi2GetNominalsOfContinuousStates",
               NULL, "nominals when instantiated");
        CHECK(nominal[0] == 0.1 && nominal[1] == 0.1 && nominal[2] == 1e6, "nominals %g %g %g", nominal[0], nominal[1],
              nominal[2]);
        expect(&I, a->GetDerivatives(I.c, dx, 3), fmi2Error, "fmi2GetDerivatives", "illegal call sequence",
               "derivatives when instantiated");
        inst_free(&I);
    }

    /* wrong call sequences, each on a fresh instance (an error ends the instance) */
#define ME_CASE(continuous, call, fn, sub, what)                          \
    if (me_ready(&I, &X->fmu, (continuous))) {                             \
        log_clear(&I.log);                                                \
        expect(&I, (call), fmi2Error, fn, sub, what);                     \
        inst_free(&I);                                                    \
    }
    ME_CASE(0, a->SetContinuousStates(I.c, x, 3), "fmi2SetContinuousStates", "illegal call sequence",
            "states in Event Mode");
    ME_CASE(0, a->CompletedIntegratorStep(I.c, fmi2True, &enter_event, &terminate), "fmi2CompletedIntegratorStep",
            "illegal call sequence", "completed step in Event Mode");
    ME_CASE(0, a->EnterEventMode(I.c), "fmi2EnterEventMode", "illegal call sequence", "event mode twice");
    ME_CASE(0, a->DoStep(I.c, 0.0, 1e-3, fmi2True), "fmi2DoStep", "illegal call sequence", "doStep in ME");
    ME_CASE(0, a->NewDiscreteStates(I.c, NULL), "fmi2NewDiscreteStates", "NULL", "NULL event info");
    ME_CASE(1, a->NewDiscreteStates(I.c, &info), "fmi2NewDiscreteStates", "illegal call sequence",
            "discrete states in Continuous-Time Mode");
    ME_CASE(1, a->EnterContinuousTimeMode(I.c), "fmi2EnterContinuousTimeMode", "illegal call sequence",
            "continuous-time mode twice");
    ME_CASE(1, a->SetTime(I.c, NAN), "fmi2SetTime", "not finite", "NaN time");
    ME_CASE(1, a->SetContinuousStates(I.c, x, 2), "fmi2SetContinuousStates", "nContinuousStates", "2 states");
    ME_CASE(1, a->SetContinuousStates(I.c, NULL, 3), "fmi2SetContinuousStates", "NULL", "NULL states");
    ME_CASE(1, a->GetDerivatives(I.c, dx, 4), "fmi2GetDerivatives", "nContinuousStates", "4 derivatives");
    ME_CASE(1, a->GetDerivatives(I.c, NULL, 3), "fmi2GetDerivatives", "NULL", "NULL derivatives");
    ME_CASE(1, a->GetEventIndicators(I.c, z, 1), "fmi2GetEventIndicators", "nEventIndicators", "1 indicator");
    ME_CASE(1, a->GetContinuousStates(I.c, x, 0), "fmi2GetContinuousStates", "nContinuousStates", "0 states");
    ME_CASE(1, a->GetNominalsOfContinuousStates(I.c, nominal, 5), "fmi2GetNominalsOfContinuousStates",
            "nContinuousStates", "5 nominals");
    ME_CASE(1, a->CompletedIntegratorStep(I.c, fmi2True, NULL, &terminate), "fmi2CompletedIntegratorStep", "NULL",
            "NULL enterEventMode");
    ME_CASE(1, a->GetStatus(I.c, fmi2DoStepStatus, &status), "fmi2GetStatus",
            "illegal call sequence", "a Co-Simulation status in ME");
    x[0] = 0.1; x[1] = NAN; x[2] = 0.0;
    ME_CASE(1, a->SetContinuousStates(I.c, x, 3), "fmi2SetContinuousStates", "not finite", "NaN state");
#undef ME_CASE
    /* a Model Exchange function on a Co-Simulation instance */
    if (inst_new(&I, &X->fmu, "cs", 0) != NULL) {
        I.api->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
        I.api->EnterInitializationMode(I.c);
        log_clear(&I.log);
        expect(&I, a->GetDerivatives(I.c, dx, 3), fmi2Error, "fmi2GetDerivatives", "Co-Simulation",
               "derivatives of a CS instance");
        inst_free(&I);
    }
    /* the spool stage is Co-Simulation only */
    if (CHECK((I.c = a->Instantiate("me", fmi2ModelExchange, X->fmu.guid, "", &I.cb, fmi2False, fmi2False)) != NULL,
              "ME instance")) {
        double wn = 500.0;
        a->SetupExperiment(I.c, fmi2False, 0, 0, fmi2False, 0);
        a->EnterInitializationMode(I.c);
        a->SetReal(I.c, &vr_wn, 1, &wn);
        log_clear(&I.log);
        expect(&I, a->ExitInitializationMode(I.c), fmi2Error, "fmi2ExitInitializationMode", "valve_wn",
               "the spool stage in ME");
        inst_free(&I);
    }

    /* the derivatives are the model's equations; the end stops are state events */
    if (me_ready(&I, &X->fmu, 1)) {
        static const double ys[][3] = {{0.144, 0.0, 1.1e4}, {0.2, 0.05, 3e6}, {0.3, -0.2, -5e6}, {0.1, 1e-4, 1e6}};
        static const double us[] = {0.0, 2.0, -1.5, 0.3};
        double u;
        expect(&I, a->GetContinuousStates(I.c, x, 3), fmi2OK, "fmi2GetContinuousStates", NULL, "initial states");
        CHECK(x[0] == 0.144 && x[1] == 0.0 && fabs(x[2] - 100.0 * 0.144 / 0.0013) < 1e-9, "initial state %g %g %g",
              x[0], x[1], x[2]);
        for (k = 0; k < sizeof us / sizeof us[0]; k++) {
            u = us[k];
            a->SetReal(I.c, &vr_u, 1, &u);
            expect(&I, a->SetTime(I.c, 0.01 * (double)k), fmi2OK, "fmi2SetTime", NULL, "set time");
            expect(&I, a->SetContinuousStates(I.c, ys[k], 3), fmi2OK, "fmi2SetContinuousStates", NULL, "set states");
            expect(&I, a->GetDerivatives(I.c, dx, 3), fmi2OK, "fmi2GetDerivatives", NULL, "derivatives");
            plant_equations(ys[k], u, 0.0, want);
            CHECK(fabs(dx[0] - want[0]) <= 1e-12 * fabs(want[0]) && fabs(dx[1] - want[1]) <= 1e-12 * fabs(want[1]) &&
                      fabs(dx[2] - want[2]) <= 1e-12 * fabs(want[2]),
                  "derivatives at point %lu: %.17g %.17g %.17g, the equations give %.17g %.17g %.17g",
                  (unsigned long)k, dx[0], dx[1], dx[2], want[0], want[1], want[2]);
            { /* the derivative variables of the model description: v, a (within an ulp: /M vs *1/M) and dp_L */
                double dv[3];
                const fmi2ValueReference der_vr[3] = {vr_of(X->fmu.model, "v"), vr_of(X->fmu.model, "a"),
                                                      vr_of(X->fmu.model, "dp_L")};
                CHECK(a->GetReal(I.c, der_vr, 3, dv) == fmi2OK && dv[0] == dx[0] && dv[2] == dx[2] &&
                          fabs(dv[1] - dx[1]) <= 4e-16 * fabs(dx[1]),
                      "GetReal(v, a, dp_L) = %.17g %.17g %.17g, GetDerivatives %.17g %.17g %.17g", dv[0], dv[1],
                      dv[2], dx[0], dx[1], dx[2]);
            }
            expect(&I, a->CompletedIntegratorStep(I.c, fmi2True, &enter_event, &terminate), fmi2OK,
                   "fmi2CompletedIntegratorStep", NULL, "completed step");
            CHECK(!enter_event && !terminate, "CompletedIntegratorStep asks for an event or termination");
        }
        /* past the lower stop: the indicator has crossed zero; Event Mode puts the piston on the stop at rest */
        u = 0.0;
        a->SetReal(I.c, &vr_u, 1, &u);
        x[0] = -1e-6; x[1] = -0.1; x[2] = 0.0;
        a->SetContinuousStates(I.c, x, 3);
        expect(&I, a->GetEventIndicators(I.c, z, 2), fmi2OK, "fmi2GetEventIndicators", NULL, "indicators");
        CHECK(fabs(z[0] + 1e-6) < 1e-11 && fabs(z[1] - 0.442 - 1e-6) < 1e-11, "indicators past the stop %g %g", z[0],
              z[1]);
        expect(&I, a->GetFMUstate(I.c, &state), fmi2OK, "fmi2GetFMUstate", NULL, "ME state");
        expect(&I, a->EnterEventMode(I.c), fmi2OK, "fmi2EnterEventMode", NULL, "event mode");
        expect(&I, a->NewDiscreteStates(I.c, &info), fmi2OK, "fmi2NewDiscreteStates", NULL, "the landing");
        CHECK(info.valuesOfContinuousStatesChanged && !info.newDiscreteStatesNeeded && !info.terminateSimulation &&
                  !info.nextEventTimeDefined, "event info after the landing");
        a->GetContinuousStates(I.c, x, 3);
        a->GetDerivatives(I.c, dx, 3);
        a->GetEventIndicators(I.c, z, 2);
        CHECK(x[0] == 0.0 && x[1] == 0.0 && dx[0] == 0.0 && dx[1] == 0.0 && z[0] < 0.0 && z[0] > -1e-8,
              "on the stop: x %g v %g dx %g dv %g z %g", x[0], x[1], dx[0], dx[1], z[0]);
        /* a state of the ME instance restores it (and not into a Co-Simulation instance) */
        expect(&I, a->SetFMUstate(I.c, state), fmi2OK, "fmi2SetFMUstate", NULL, "restore the ME state");
        a->GetContinuousStates(I.c, x, 3);
        CHECK(x[0] == -1e-6 && x[1] == -0.1, "restored ME state: x %g v %g", x[0], x[1]);
        expect(&I, a->EnterContinuousTimeMode(I.c), fmi2Error, "fmi2EnterContinuousTimeMode",
               "illegal call sequence", "the restored state was in Continuous-Time Mode");
        {
            Inst C;
            if (inst_step_mode(&C, &X->fmu, "cs_for_me_state")) {
                expect(&C, a->SetFMUstate(C.c, state), fmi2Error, "fmi2SetFMUstate", "Model Exchange",
                       "an ME state into a CS instance");
                inst_free(&C);
            }
        }
        a->FreeFMUstate(I.c, &state);
        inst_free(&I);
    }
    if (me_ready(&I, &X->fmu, 1)) {
        expect(&I, a->Terminate(I.c), fmi2OK, "fmi2Terminate", NULL, "terminate from Continuous-Time Mode");
        expect(&I, a->GetDerivatives(I.c, dx, 3), fmi2OK, "fmi2GetDerivatives", NULL, "derivatives when terminated");
        inst_free(&I);
    }
}

/* ============================================================================================ main */

static int list_model(const char *id) {
    const Model *m = find_model(id);
    size_t k;
    if (m == NULL) return 2;
    for (k = 0; k < m->n_vars; k++) {
        const Var *v = &m->vars[k];
        printf("%s %u %s %s %s", v->name, v->vr, v->type, v->causality, v->variability);
        if (v->has_start) printf(" start=%.17g", v->start); else printf(" start=-");
        if (v->has_min) printf(" min=%.17g", v->min); else printf(" min=-");
        if (v->has_max) printf(" max=%.17g", v->max); else printf(" max=-");
        printf("\n");
    }
    return 0;
}

int main(int argc, char **argv) {
    Ctx X;
    Api api, other_api;
    int arg = 1;
    memset(&X, 0, sizeof X);
    t_program_start = now_seconds();
    setvbuf(stdout, NULL, _IOLBF, 0);
    if (argc == 3 && strcmp(argv[1], "--list") == 0) return list_model(argv[2]);
    if (arg < argc && strcmp(argv[arg], "--quick") == 0) { X.quick = 1; arg++; }
    if (argc - arg != 3 && argc - arg != 6) {
        fprintf(stderr, "usage: %s [--quick] MODEL LIBRARY GUID [OTHER_MODEL OTHER_LIBRARY OTHER_GUID]\n"
                        "       %s --list MODEL\n", argv[0], argv[0]);
        return 2;
    }
    X.fmu.model = find_model(argv[arg]);
    if (X.fmu.model == NULL) { fprintf(stderr, "unknown model %s\n", argv[arg]); return 2; }
    if (!load_api(&api, argv[arg + 1])) return 1;
    X.fmu.api = &api;
    X.fmu.guid = argv[arg + 2];
    if (argc - arg == 6) {
        X.other.model = find_model(argv[arg + 3]);
        if (X.other.model == NULL) { fprintf(stderr, "unknown model %s\n", argv[arg + 3]); return 2; }
        if (!load_api(&other_api, argv[arg + 4])) return 1;
        X.other.api = &other_api;
        X.other.guid = argv[arg + 5];
        X.has_other = 1;
    }
    printf("fmi_robustness: %s from %s%s\n", X.fmu.model->id, argv[arg + 1], X.quick ? " (quick)" : "");

    test_platform(&X);
    test_instantiate(&X);
    test_null_instance(&X);
    test_null_arrays(&X);
    test_call_sequences(&X);
    test_value_references(&X);
    test_parameter_rules(&X);
    test_nonfinite(&X);
    test_bounds(&X);
    test_step_arguments(&X);
    test_status(&X);
    test_reset(&X);
    test_states(&X);
    test_foreign(&X);
    test_model_exchange(&X);
    if (X.fmu.model->kind == KIND_PLANT) test_plant_numerics(&X);
    else if (X.fmu.model->kind == KIND_SENSORS) test_sensor_numerics(&X);
    else test_fsmc_numerics(&X);
    test_threads(&X);

    section("leaks");
    CHECK(live_blocks() == 0, "%ld blocks allocated through the FMI callbacks were never freed", live_blocks());

    printf("%s: %ld checks, %ld failed\n", X.fmu.model->id, n_checks, n_failed);
    if (X.has_other) dynlib_close(other_api.handle);
    dynlib_close(api.handle);
    return n_failed == 0 ? 0 : 1;
}
