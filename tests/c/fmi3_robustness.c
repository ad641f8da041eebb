/* Robustness test of one FMI 3.0 Co-Simulation FMU of this project (fmu_src/common/fmu3_glue.c over the shared
 * core), driven through the C API of its shared library: the FMI 3.0 twin of fmi_robustness.c for what the FMI 3.0
 * glue adds (the core itself is covered by fmi_robustness.c through the FMI 2.0 glue).
 *
 *   fmi3_robustness MODEL LIBRARY TOKEN VARIABLES OTHER_LIBRARY OTHER_TOKEN
 *
 * VARIABLES is a file written by the test wrapper from the FMU's modelDescription.xml, one variable a line:
 *   vr type causality variability start min max      (type Float64 or Int32; '-' where there is no value)
 * OTHER_LIBRARY is the FMI 3.0 library of another model, for the foreign-instance and foreign-state checks.
 * Checks: instantiation arguments, every entry point with a NULL instance, foreign instances and states, call
 * sequences, get/set of every variable (types, causality rules, bounds, non-finite values, nValues, NULL arrays),
 * the independent variable, the types the FMU has none of, fmi3DoStep's arguments and outputs, output derivatives,
 * the unsupported functions, FMU states (bit-exact continuation, serialization, every truncation and byte flip).
 * Every error status must come with a logged message naming the function. Prints "MODEL: N checks, M failed".
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynlib.h"
#include "fmi3FunctionTypes.h"

static long n_checks, n_failed;
static const char *section_name = "";
static int model_exchange; /* the FMU provides Model Exchange (hydraulic_axis) */

static int check_impl(int ok, int line, const char *fmt, ...) {
    n_checks++;
    if (!ok) {
        va_list ap;
        n_failed++;
        printf("FAIL [%s] line %d: ", section_name, line);
        va_start(ap, fmt);
        vprintf(fmt, ap);
        va_end(ap);
        putchar('\n');
    }
    return ok;
}

#define CHECK(cond, ...) check_impl((cond) ? 1 : 0, __LINE__, __VA_ARGS__)

/* ------------------------------------------------------------------------------------------------ logger */

#define LOG_MAX 16
typedef struct {
    int count, bad;
    fmi3Status status[LOG_MAX];
    char text[LOG_MAX][512];
} Log;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    Log *log = (Log *)env;
    if (log == NULL) return;
    if (category == NULL || message == NULL || strchr(message, '%') != NULL) log->bad++;
    if (log->count >= LOG_MAX || message == NULL) return;
    log->status[log->count] = status;
    snprintf(log->text[log->count], sizeof log->text[0], "%s", message);
    log->count++;
}

/* 1 if an error naming fn was logged since the last clear. */
static int logged(const Log *log, const char *fn) {
    int k;
    for (k = 0; k < log->count; k++)
        if (log->status[k] == fmi3Error && strstr(log->text[k], fn) != NULL) return 1;
    return 0;
}

/* ------------------------------------------------------------------------------------------------ the library */

#define API(X)                                                                                                     \
    X(GetVersion) X(SetDebugLogging) X(InstantiateModelExchange) X(InstantiateCoSimulation)                       \
    X(InstantiateScheduledExecution) X(FreeInstance) X(EnterInitializationMode) X(ExitInitializationMode)         \
    X(EnterEventMode) X(Terminate) X(Reset) X(GetFloat32) X(GetFloat64) X(GetInt8) X(GetUInt8) X(GetInt16)        \
    X(GetUInt16) X(GetInt32) X(GetUInt32) X(GetInt64) X(GetUInt64) X(GetBoolean) X(GetString) X(GetBinary)       \
    X(GetClock) X(SetFloat32) X(SetFloat64) X(SetInt8) X(SetUInt8) X(SetInt16) X(SetUInt16) X(SetInt32)           \
    X(SetUInt32) X(SetInt64) X(SetUInt64) X(SetBoolean) X(SetString) X(SetBinary) X(SetClock)                     \
    X(GetNumberOfVariableDependencies) X(GetVariableDependencies) X(GetFMUState) X(SetFMUState) X(FreeFMUState)   \
    X(SerializedFMUStateSize) X(SerializeFMUState) X(DeserializeFMUState) X(GetDirectionalDerivative)             \
    X(GetAdjointDerivative) X(EnterConfigurationMode) X(ExitConfigurationMode) X(GetIntervalDecimal)              \
    X(GetIntervalFraction) X(GetShiftDecimal) X(GetShiftFraction) X(SetIntervalDecimal) X(SetIntervalFraction)    \
    X(SetShiftDecimal) X(SetShiftFraction) X(EvaluateDiscreteStates) X(UpdateDiscreteStates)                      \
    X(EnterContinuousTimeMode) X(CompletedIntegratorStep) X(SetTime) X(SetContinuousStates)                       \
    X(GetContinuousStateDerivatives) X(GetEventIndicators) X(GetContinuousStates)                                 \
    X(GetNominalsOfContinuousStates) X(GetNumberOfEventIndicators) X(GetNumberOfContinuousStates)                 \
    X(EnterStepMode) X(GetOutputDerivatives) X(DoStep) X(ActivateModelPartition)

#define MEMBER(fn) fmi3##fn##TYPE *fn;
typedef struct {
    DynLib lib;
    const char *token;
    API(MEMBER)
} Api;

#define LOAD(fn)                                                                                \
    if (dynlib_symbol(api->lib, "fmi3" #fn, (void *)&api->fn, sizeof api->fn) == NULL) {       \
        printf("FAIL: fmi3%s is not exported by %s\n", #fn, path);                              \
        ok = 0;                                                                                 \
    }

static int load_api(Api *api, const char *path, const char *token) {
    int ok = 1;
    char err[64];
    memset(api, 0, sizeof *api);
    api->token = token;
    api->lib = dynlib_open(path);
    if (api->lib == NULL) {
        printf("FAIL: loading %s: %s\n", path, dynlib_error(err));
        return 0;
    }
    API(LOAD)
    return ok;
}

/* ------------------------------------------------------------------------------------------------ variables */

typedef struct {
    unsigned int vr;
    char type[16], causality[16], variability[16];
    int has_start, has_min, has_max;
    double start, min, max;
} Var;

#define MAX_VARS 128
static Var vars[MAX_VARS];
static int n_vars;

static int read_number(const char *text, double *value) {
    if (strcmp(text, "-") == 0) return 0;
    *value = strtod(text, NULL);
    return 1;
}

static int read_variables(const char *path) {
    FILE *f = fopen(path, "r");
    char start[64], min[64], max[64];
    if (f == NULL) return 0;
    while (n_vars < MAX_VARS) {
        Var *v = &vars[n_vars];
        if (fscanf(f, "%u %15s %15s %15s %63s %63s %63s", &v->vr, v->type, v->causality, v->variability, start, min,
                   max) != 7)
            break;
        v->has_start = read_number(start, &v->start);
        v->has_min = read_number(min, &v->min);
        v->has_max = read_number(max, &v->max);
        n_vars++;
    }
    fclose(f);
    return n_vars > 0;
}

static int is_float(const Var *v) { return strcmp(v->type, "Float64") == 0; }
static int is(const Var *v, const char *causality) { return strcmp(v->causality, causality) == 0; }

static const Var *first(const char *causality, int want_float) {
    int k;
    for (k = 0; k < n_vars; k++)
        if (is(&vars[k], causality) && is_float(&vars[k]) == want_float) return &vars[k];
    return NULL;
}

static unsigned int unused_vr(void) {
    unsigned int vr = 0;
    int k;
    for (k = 0; k < n_vars; k++)
        if (vars[k].vr >= vr) vr = vars[k].vr + 1;
    return vr + 1000;
}

/* ------------------------------------------------------------------------------------------------ instances */

typedef struct {
    const Api *api;
    fmi3Instance c;
    Log log;
} Inst;

static int inst_new(Inst *I, const Api *api) {
    memset(I, 0, sizeof *I);
    I->api = api;
    I->c = api->InstantiateCoSimulation("robust", api->token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                        &I->log, logger, NULL);
    return I->c != NULL;
}

/* Back to Step Mode at t = 0 with the start values. */
static int inst_step_mode(Inst *I) {
    I->log.count = 0;
    return I->api->Reset(I->c) == fmi3OK &&
           I->api->EnterInitializationMode(I->c, fmi3False, 0.0, 0.0, fmi3False, 0.0) == fmi3OK &&
           I->api->ExitInitializationMode(I->c) == fmi3OK;
}

/* An expected error: status fmi3Error and a logged message naming fn. */
#define EXPECT_ERROR(I, call, fn, what)                                                                        \
    do {                                                                                                       \
        fmi3Status st_;                                                                                        \
        (I)->log.count = 0;                                                                                    \
        st_ = (call);                                                                                          \
        CHECK(st_ == fmi3Error && logged(&(I)->log, fn), "%s: %s: status %d, log \"%s\"", fn, what, (int)st_, \
              (I)->log.count ? (I)->log.text[(I)->log.count - 1] : "(nothing)");                               \
    } while (0)

/* ------------------------------------------------------------------------------------------------ sections */

static void test_instantiate(const Api *api) {
    Log log;
    fmi3Instance c;
    fmi3ValueReference one = 1;
    char wrong[80];
    section_name = "instantiate";
    CHECK(strcmp(api->GetVersion(), "3.0") == 0, "fmi3GetVersion = %s", api->GetVersion());
    snprintf(wrong, sizeof wrong, "%s", api->token);
    wrong[1] ^= 1;
    {
        const char *tokens[] = {NULL, "", wrong};
        int k;
        for (k = 0; k < 3; k++) {
            memset(&log, 0, sizeof log);
            c = api->InstantiateCoSimulation("x", tokens[k], "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                             &log, logger, NULL);
            CHECK(c == NULL && logged(&log, "fmi3InstantiateCoSimulation"), "bad token %d accepted or not logged", k);
        }
    }
    memset(&log, 0, sizeof log);
    c = api->InstantiateCoSimulation(NULL, api->token, "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, &log,
                                     logger, NULL);
    CHECK(c == NULL && logged(&log, "instanceName"), "NULL instanceName");
    memset(&log, 0, sizeof log);
    c = api->InstantiateCoSimulation("x", api->token, "", fmi3False, fmi3False, fmi3True, fmi3False, NULL, 0, &log,
                                     logger, NULL);
    CHECK(c == NULL && logged(&log, "eventModeUsed"), "eventModeUsed = true accepted");
    memset(&log, 0, sizeof log);
    c = api->InstantiateCoSimulation("x", api->token, "", fmi3False, fmi3False, fmi3False, fmi3False, &one, 1, &log,
                                     logger, NULL);
    CHECK(c == NULL && logged(&log, "nRequiredIntermediateVariables"), "required intermediate variables accepted");
    memset(&log, 0, sizeof log);
    c = api->InstantiateModelExchange("x", api->token, "", fmi3False, fmi3False, &log, logger);
    if (model_exchange) {
        CHECK(c != NULL, "Model Exchange refused: %s", log.count ? log.text[log.count - 1] : "");
        if (c != NULL) api->FreeInstance(c);
        memset(&log, 0, sizeof log);
        c = api->InstantiateModelExchange("x", "{bad}", "", fmi3False, fmi3False, &log, logger);
        CHECK(c == NULL && logged(&log, "instantiationToken"), "Model Exchange with a wrong token");
        memset(&log, 0, sizeof log);
        c = api->InstantiateModelExchange(NULL, api->token, "", fmi3False, fmi3False, &log, logger);
        CHECK(c == NULL && logged(&log, "instanceName"), "Model Exchange with a NULL name");
    } else {
        CHECK(c == NULL && logged(&log, "fmi3InstantiateModelExchange"), "Model Exchange instantiated");
    }
    memset(&log, 0, sizeof log);
    c = api->InstantiateScheduledExecution("x", api->token, "", fmi3False, fmi3False, &log, logger, NULL, NULL, NULL);
    CHECK(c == NULL && logged(&log, "fmi3InstantiateScheduledExecution"), "Scheduled Execution instantiated");
    c = api->InstantiateCoSimulation("no logger", api->token, NULL, fmi3True, fmi3True, fmi3False, fmi3True, NULL, 0,
                                     NULL, NULL, NULL);
    CHECK(c != NULL, "instantiation without a logger (earlyReturnAllowed = true) failed");
    if (c != NULL) {
        CHECK(api->EnterInitializationMode(c, fmi3False, 0, 0, fmi3False, 0) == fmi3OK, "init without logger");
        CHECK(api->DoStep(c, 0, 1, fmi3False, NULL, NULL, NULL, NULL) == fmi3Error, "DoStep not in step mode");
        api->FreeInstance(c);
    }
}

/* Every entry point with a NULL instance: fmi3Error (or nothing for fmi3FreeInstance), no crash. */
static void test_null_instance(const Api *api) {
    fmi3ValueReference vr = 1;
    double d = 0;
    size_t z = 0;
    fmi3Boolean b = fmi3False;
    fmi3FMUState s = NULL;
    int ok = 1;
    section_name = "NULL instance";
    api->FreeInstance(NULL);
    ok &= api->SetDebugLogging(NULL, fmi3True, 0, NULL) == fmi3Error;
    ok &= api->EnterInitializationMode(NULL, fmi3False, 0, 0, fmi3False, 0) == fmi3Error;
    ok &= api->ExitInitializationMode(NULL) == fmi3Error;
    ok &= api->EnterEventMode(NULL) == fmi3Error;
    ok &= api->Terminate(NULL) == fmi3Error;
    ok &= api->Reset(NULL) == fmi3Error;
    ok &= api->GetFloat64(NULL, &vr, 1, &d, 1) == fmi3Error;
    ok &= api->SetFloat64(NULL, &vr, 1, &d, 1) == fmi3Error;
    ok &= api->GetInt32(NULL, &vr, 0, NULL, 0) == fmi3Error;
    ok &= api->SetInt32(NULL, &vr, 0, NULL, 0) == fmi3Error;
    ok &= api->GetBoolean(NULL, &vr, 1, &b, 1) == fmi3Error;
    ok &= api->SetBoolean(NULL, &vr, 1, &b, 1) == fmi3Error;
    ok &= api->GetFMUState(NULL, &s) == fmi3Error;
    ok &= api->SetFMUState(NULL, s) == fmi3Error;
    ok &= api->FreeFMUState(NULL, &s) == fmi3Error;
    ok &= api->SerializedFMUStateSize(NULL, s, &z) == fmi3Error;
    ok &= api->SerializeFMUState(NULL, s, NULL, 0) == fmi3Error;
    ok &= api->DeserializeFMUState(NULL, NULL, 0, &s) == fmi3Error;
    ok &= api->GetDirectionalDerivative(NULL, &vr, 1, &vr, 1, &d, 1, &d, 1) == fmi3Error;
    ok &= api->GetOutputDerivatives(NULL, &vr, 1, NULL, &d, 1) == fmi3Error;
    ok &= api->DoStep(NULL, 0, 1e-3, fmi3False, &b, &b, &b, &d) == fmi3Error;
    ok &= api->EnterStepMode(NULL) == fmi3Error;
    ok &= api->SetTime(NULL, 0) == fmi3Error;
    ok &= api->GetNumberOfContinuousStates(NULL, &z) == fmi3Error;
    ok &= api->EnterConfigurationMode(NULL) == fmi3Error;
    ok &= api->UpdateDiscreteStates(NULL, &b, &b, &b, &b, &b, &d) == fmi3Error;
    ok &= api->GetClock(NULL, &vr, 0, NULL) == fmi3Error;
    ok &= api->ActivateModelPartition(NULL, 0, 0) == fmi3Error;
    CHECK(ok, "an entry point accepted a NULL instance");
}

static void test_foreign(const Api *api, const Api *other) {
    Inst mine, theirs;
    fmi3FMUState state = NULL;
    double d;
    const Var *out = first("output", 1);
    section_name = "foreign instances and states";
    if (!inst_new(&mine, api) || !inst_new(&theirs, other) || out == NULL) {
        CHECK(0, "cannot instantiate both FMUs");
        return;
    }
    theirs.log.count = 0;
    CHECK(api->GetFloat64(theirs.c, &out->vr, 1, &d, 1) == fmi3Error && logged(&theirs.log, "another FMU"),
          "another model's instance accepted or not reported through its logger");
    CHECK(inst_step_mode(&theirs) && other->GetFMUState(theirs.c, &state) == fmi3OK, "other state");
    inst_step_mode(&mine);
    EXPECT_ERROR(&mine, api->SetFMUState(mine.c, state), "fmi3SetFMUState", "another model's FMU state");
    other->FreeFMUState(theirs.c, &state);
    api->FreeInstance(theirs.c); /* refused and logged: freed by its own library */
    other->FreeInstance(theirs.c);
    api->FreeInstance(mine.c);
}

static void test_call_sequence(const Api *api) {
    Inst I;
    double d = 0, last;
    fmi3Boolean a, b, e;
    const Var *out = first("output", 1);
    section_name = "call sequence";
    if (!inst_new(&I, api)) { CHECK(0, "instantiate"); return; }
    EXPECT_ERROR(&I, api->DoStep(I.c, 0, 1e-3, fmi3False, &a, &b, &e, &last), "fmi3DoStep", "in Instantiated");
    api->Reset(I.c);
    EXPECT_ERROR(&I, api->GetFloat64(I.c, &out->vr, 1, &d, 1), "fmi3GetFloat64", "in Instantiated");
    api->Reset(I.c);
    EXPECT_ERROR(&I, api->ExitInitializationMode(I.c), "fmi3ExitInitializationMode", "in Instantiated");
    api->Reset(I.c);
    EXPECT_ERROR(&I, api->Terminate(I.c), "fmi3Terminate", "in Instantiated");
    api->Reset(I.c);
    EXPECT_ERROR(&I, api->EnterInitializationMode(I.c, fmi3True, -1, 0, fmi3False, 0), "fmi3EnterInitializationMode",
                 "negative tolerance");
    api->Reset(I.c);
    EXPECT_ERROR(&I, api->EnterInitializationMode(I.c, fmi3False, 0, 1, fmi3True, 0.5), "fmi3EnterInitializationMode",
                 "stopTime < startTime");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->EnterInitializationMode(I.c, fmi3False, 0, 0, fmi3False, 0), "fmi3EnterInitializationMode",
                 "twice");
    CHECK(inst_step_mode(&I) && api->Terminate(I.c) == fmi3OK, "terminate");
    CHECK(api->GetFloat64(I.c, &out->vr, 1, &d, 1) == fmi3OK, "get after terminate");
    EXPECT_ERROR(&I, api->DoStep(I.c, 0, 1e-3, fmi3False, &a, &b, &e, &last), "fmi3DoStep", "after Terminate");
    EXPECT_ERROR(&I, api->SetDebugLogging(I.c, fmi3True, 1, NULL), "fmi3SetDebugLogging", "NULL categories");
    {
        fmi3String bad[] = {"logAll", "noSuchCategory"}, good[] = {"logAll", "logStatusError"};
        api->Reset(I.c);
        EXPECT_ERROR(&I, api->SetDebugLogging(I.c, fmi3True, 2, bad), "fmi3SetDebugLogging", "unknown category");
        api->Reset(I.c);
        CHECK(api->SetDebugLogging(I.c, fmi3True, 2, good) == fmi3OK, "known categories");
    }
    api->FreeInstance(I.c);
}

static fmi3Status get1(Inst *I, const Var *v, double *value) {
    fmi3Int32 iv = 0;
    fmi3Status st;
    if (is_float(v)) return I->api->GetFloat64(I->c, &v->vr, 1, value, 1);
    st = I->api->GetInt32(I->c, &v->vr, 1, &iv, 1);
    *value = iv;
    return st;
}

static fmi3Status set1(Inst *I, const Var *v, double value) {
    fmi3Int32 iv = (fmi3Int32)value;
    if (is_float(v)) return I->api->SetFloat64(I->c, &v->vr, 1, &value, 1);
    return I->api->SetInt32(I->c, &v->vr, 1, &iv, 1);
}

static void test_variables(const Api *api) {
    Inst I;
    int k;
    double value, two[2];
    fmi3Int32 iv;
    unsigned int bad_vr = unused_vr();
    section_name = "variables";
    if (!inst_new(&I, api)) { CHECK(0, "instantiate"); return; }
    for (k = 0; k < n_vars; k++) {
        const Var *v = &vars[k];
        const char *get_fn = is_float(v) ? "fmi3GetFloat64" : "fmi3GetInt32";
        const char *set_fn = is_float(v) ? "fmi3SetFloat64" : "fmi3SetInt32";
        CHECK(inst_step_mode(&I), "step mode");
        CHECK(get1(&I, v, &value) == fmi3OK && isfinite(value), "%s vr %u", get_fn, v->vr);
        if ((is(v, "parameter") || is(v, "input")) && v->has_start)
            CHECK(value == v->start, "vr %u = %.17g after initialization, start %.17g", v->vr, value, v->start);
        /* the other type's function */
        I.log.count = 0;
        if (is_float(v)) EXPECT_ERROR(&I, api->GetInt32(I.c, &v->vr, 1, &iv, 1), "fmi3GetInt32", "wrong type");
        else EXPECT_ERROR(&I, api->GetFloat64(I.c, &v->vr, 1, &value, 1), "fmi3GetFloat64", "wrong type");
        CHECK(inst_step_mode(&I), "step mode");
        EXPECT_ERROR(&I, is_float(v) ? api->GetFloat64(I.c, &v->vr, 1, two, 2) : api->GetInt32(I.c, &v->vr, 1, &iv, 2),
                     get_fn, "nValues = 2 for one scalar");
        if (is(v, "output") || is(v, "local") || is(v, "independent") || strcmp(v->variability, "fixed") == 0) {
            CHECK(inst_step_mode(&I), "step mode");
            EXPECT_ERROR(&I, set1(&I, v, v->has_start ? v->start : 0.0), set_fn, "may not be set in Step Mode");
        } else {
            CHECK(inst_step_mode(&I), "step mode");
            CHECK(set1(&I, v, v->start) == fmi3OK, "%s vr %u to its start value in Step Mode", set_fn, v->vr);
        }
        if (is(v, "output") || is(v, "local") || is(v, "independent")) continue;
        api->Reset(I.c); /* Instantiated: every parameter and input may be set */
        if (is_float(v)) {
            EXPECT_ERROR(&I, set1(&I, v, NAN), set_fn, "NaN");
            api->Reset(I.c);
            EXPECT_ERROR(&I, set1(&I, v, INFINITY), set_fn, "Inf");
            api->Reset(I.c);
        }
        if (v->has_min) {
            EXPECT_ERROR(&I, set1(&I, v, is_float(v) ? nextafter(v->min, -INFINITY) : v->min - 1), set_fn, "below min");
            api->Reset(I.c);
        }
        if (v->has_max) {
            EXPECT_ERROR(&I, set1(&I, v, is_float(v) ? nextafter(v->max, INFINITY) : v->max + 1), set_fn, "above max");
            api->Reset(I.c);
        }
    }
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->GetFloat64(I.c, &bad_vr, 1, &value, 1), "fmi3GetFloat64", "unknown value reference");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->GetFloat64(I.c, NULL, 1, &value, 1), "fmi3GetFloat64", "NULL valueReferences");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->SetFloat64(I.c, &vars[0].vr, 1, NULL, 1), "fmi3SetFloat64", "NULL values");
    CHECK(inst_step_mode(&I), "step mode");
    CHECK(api->GetFloat64(I.c, NULL, 0, NULL, 0) == fmi3OK && api->SetInt32(I.c, NULL, 0, NULL, 0) == fmi3OK,
          "empty get/set");
    api->FreeInstance(I.c);
}

static void test_time_and_steps(const Api *api) {
    Inst I;
    const Var *time_var = NULL, *out = first("output", 1), *in = first("input", 1);
    double t = -1, last = -1, d;
    fmi3Boolean event = fmi3True, term = fmi3True, early = fmi3True;
    int k;
    section_name = "time and fmi3DoStep";
    for (k = 0; k < n_vars; k++)
        if (is(&vars[k], "independent")) time_var = &vars[k];
    if (!inst_new(&I, api) || time_var == NULL || out == NULL) { CHECK(0, "instantiate / time / output"); return; }
    CHECK(inst_step_mode(&I) && get1(&I, time_var, &t) == fmi3OK && t == 0.0, "time = %g after init", t);
    CHECK(api->DoStep(I.c, 0.0, 1e-3, fmi3False, &event, &term, &early, &last) == fmi3OK, "step");
    CHECK(!event && !term && !early && last == 1e-3, "DoStep outputs %d %d %d %g", event, term, early, last);
    CHECK(get1(&I, time_var, &t) == fmi3OK && t == 1e-3, "time = %g after one step", t);
    CHECK(api->DoStep(I.c, 1e-3, 5e-4, fmi3True, &event, &term, &early, &last) == fmi3OK && last == 1.5e-3,
          "a shorter step (variable communication step size)");
    EXPECT_ERROR(&I, api->DoStep(I.c, 1.5e-3, 1e-3, fmi3False, NULL, &term, &early, &last), "fmi3DoStep",
                 "NULL eventHandlingNeeded");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->DoStep(I.c, 0.0, 1e-3, fmi3False, &event, &term, &early, NULL), "fmi3DoStep",
                 "NULL lastSuccessfulTime");
    {
        const double bad_h[] = {0.0, -1e-3, NAN, INFINITY};
        for (k = 0; k < 4; k++) {
            CHECK(inst_step_mode(&I), "step mode");
            EXPECT_ERROR(&I, api->DoStep(I.c, 0.0, bad_h[k], fmi3False, &event, &term, &early, &last), "fmi3DoStep",
                         "bad step size");
        }
    }
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->DoStep(I.c, 0.5, 1e-3, fmi3False, &event, &term, &early, &last), "fmi3DoStep",
                 "communication point != FMU time");
    api->Reset(I.c);
    CHECK(api->EnterInitializationMode(I.c, fmi3False, 0, 0, fmi3True, 1e-3) == fmi3OK &&
          api->ExitInitializationMode(I.c) == fmi3OK, "init with stopTime");
    EXPECT_ERROR(&I, api->DoStep(I.c, 0.0, 2e-3, fmi3False, &event, &term, &early, &last), "fmi3DoStep",
                 "beyond stopTime");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, set1(&I, time_var, 1.0), "fmi3SetFloat64", "setting the independent variable");
    CHECK(inst_step_mode(&I), "step mode");
    CHECK(api->GetOutputDerivatives(I.c, NULL, 0, NULL, NULL, 0) == fmi3OK, "no output derivatives requested");
    {
        fmi3Int32 order = 1;
        EXPECT_ERROR(&I, api->GetOutputDerivatives(I.c, &out->vr, 1, &order, &d, 1), "fmi3GetOutputDerivatives",
                     "maxOutputDerivativeOrder = 0");
        if (in != NULL) {
            CHECK(inst_step_mode(&I), "step mode");
            EXPECT_ERROR(&I, api->GetOutputDerivatives(I.c, &in->vr, 1, &order, &d, 1), "fmi3GetOutputDerivatives",
                         "an input");
        }
    }
    api->FreeInstance(I.c);
}

static void test_unsupported(const Api *api) {
    Inst I;
    fmi3ValueReference vr = vars[0].vr;
    float f = 0;
    fmi3Boolean b = fmi3False;
    fmi3String s = "";
    size_t z = 0;
    double d = 0;
    fmi3Clock clock = fmi3False;
    section_name = "types without variables, unsupported functions";
    if (!inst_new(&I, api)) { CHECK(0, "instantiate"); return; }
#define TRY(call, fn) CHECK(inst_step_mode(&I), "step mode"); EXPECT_ERROR(&I, call, fn, "not provided")
    TRY(api->GetFloat32(I.c, &vr, 1, &f, 1), "fmi3GetFloat32");
    TRY(api->SetFloat32(I.c, &vr, 1, &f, 1), "fmi3SetFloat32");
    TRY(api->GetBoolean(I.c, &vr, 1, &b, 1), "fmi3GetBoolean");
    TRY(api->SetString(I.c, &vr, 1, &s, 1), "fmi3SetString");
    TRY(api->GetClock(I.c, &vr, 1, &clock), "fmi3GetClock");
    TRY(api->EnterEventMode(I.c), "fmi3EnterEventMode");
    TRY(api->EnterStepMode(I.c), "fmi3EnterStepMode");
    TRY(api->EnterConfigurationMode(I.c), "fmi3EnterConfigurationMode");
    TRY(api->UpdateDiscreteStates(I.c, &b, &b, &b, &b, &b, &d), "fmi3UpdateDiscreteStates");
    TRY(api->GetDirectionalDerivative(I.c, &vr, 1, &vr, 1, &d, 1, &d, 1), "fmi3GetDirectionalDerivative");
    TRY(api->GetNumberOfVariableDependencies(I.c, vr, &z), "fmi3GetNumberOfVariableDependencies");
    TRY(api->SetTime(I.c, 0.0), "fmi3SetTime");
    TRY(api->GetNumberOfContinuousStates(I.c, &z), "fmi3GetNumberOfContinuousStates");
    TRY(api->ActivateModelPartition(I.c, vr, 0.0), "fmi3ActivateModelPartition");
#undef TRY
    CHECK(inst_step_mode(&I), "step mode");
    CHECK(api->GetUInt64(I.c, NULL, 0, NULL, 0) == fmi3OK && api->SetBinary(I.c, NULL, 0, NULL, NULL, 0) == fmi3OK,
          "empty requests of types without variables");
    api->FreeInstance(I.c);
}

#define N_OUT_MAX 32
#define STEPS 40

/* Steps from the current state with the inputs driven by a fixed sequence; records every Float64 output. */
static int run_steps(Inst *I, int from, int n, double out[][N_OUT_MAX], int n_out, const fmi3ValueReference *outs,
                     const Var *in) {
    int k;
    double last;
    fmi3Boolean a, b, e;
    for (k = from; k < from + n; k++) {
        if (in != NULL) {
            double value = in->start + 1e-3 * sin(0.3 * k);
            if (I->api->SetFloat64(I->c, &in->vr, 1, &value, 1) != fmi3OK) return 0;
        }
        if (I->api->GetFloat64(I->c, outs, (size_t)n_out, out[k], (size_t)n_out) != fmi3OK) return 0;
        if (I->api->DoStep(I->c, k * 1e-3, 1e-3, fmi3False, &a, &b, &e, &last) != fmi3OK) return 0;
    }
    return 1;
}

static void test_states(const Api *api) {
    Inst I;
    fmi3FMUState state = NULL, copy = NULL;
    fmi3ValueReference outs[N_OUT_MAX];
    double first_run[STEPS][N_OUT_MAX], second_run[STEPS][N_OUT_MAX];
    unsigned char buf[4096], bad[4096];
    size_t size = 0, k;
    int n_out = 0, j, rejected = 0, n_flips = 0;
    const Var *in = first("input", 1);
    section_name = "FMU states";
    for (j = 0; j < n_vars && n_out < N_OUT_MAX; j++)
        if (is(&vars[j], "output") && is_float(&vars[j])) outs[n_out++] = vars[j].vr;
    if (!inst_new(&I, api) || !inst_step_mode(&I)) { CHECK(0, "instantiate"); return; }
    CHECK(run_steps(&I, 0, STEPS / 2, first_run, n_out, outs, in), "first half");
    CHECK(api->GetFMUState(I.c, &state) == fmi3OK && state != NULL, "fmi3GetFMUState");
    CHECK(run_steps(&I, STEPS / 2, STEPS / 2, first_run, n_out, outs, in), "second half");
    CHECK(api->SetFMUState(I.c, state) == fmi3OK, "fmi3SetFMUState");
    CHECK(run_steps(&I, STEPS / 2, STEPS / 2, second_run, n_out, outs, in), "second half again");
    for (k = STEPS / 2; k < STEPS; k++)
        CHECK(memcmp(first_run[k], second_run[k], sizeof(double) * (size_t)n_out) == 0, "step %lu differs after restore",
              (unsigned long)k);
    CHECK(api->SerializedFMUStateSize(I.c, state, &size) == fmi3OK && size > 96 && size <= sizeof buf, "size %lu",
          (unsigned long)size);
    CHECK(api->SerializeFMUState(I.c, state, buf, size) == fmi3OK, "serialize");
    EXPECT_ERROR(&I, api->SerializeFMUState(I.c, state, buf, size - 1), "fmi3SerializeFMUState", "buffer too small");
    CHECK(inst_step_mode(&I), "step mode");
    CHECK(api->DeserializeFMUState(I.c, buf, size, &copy) == fmi3OK && api->SetFMUState(I.c, copy) == fmi3OK,
          "deserialize and set");
    CHECK(run_steps(&I, STEPS / 2, STEPS / 2, second_run, n_out, outs, in), "run from the deserialized state");
    for (k = STEPS / 2; k < STEPS; k++)
        CHECK(memcmp(first_run[k], second_run[k], sizeof(double) * (size_t)n_out) == 0,
              "step %lu differs after deserialize", (unsigned long)k);
    for (k = 0; k < size; k++) { /* every truncation */
        CHECK(inst_step_mode(&I), "step mode");
        EXPECT_ERROR(&I, api->DeserializeFMUState(I.c, buf, k, &copy), "fmi3DeserializeFMUState", "truncated");
    }
    for (k = 0; k < size; k++) { /* every single-bit flip of every byte is caught by a field check or the CRC */
        memcpy(bad, buf, size);
        bad[k] ^= (unsigned char)(1u << (k % 8));
        CHECK(inst_step_mode(&I), "step mode");
        I.log.count = 0;
        n_flips++;
        rejected += api->DeserializeFMUState(I.c, bad, size, &copy) == fmi3Error &&
                    logged(&I.log, "fmi3DeserializeFMUState");
    }
    CHECK(rejected == n_flips, "%d of %d corrupted states rejected", rejected, n_flips);
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->SetFMUState(I.c, (fmi3FMUState)buf), "fmi3SetFMUState", "not an FMU state");
    CHECK(inst_step_mode(&I), "step mode");
    EXPECT_ERROR(&I, api->GetFMUState(I.c, NULL), "fmi3GetFMUState", "NULL");
    CHECK(inst_step_mode(&I), "step mode");
    CHECK(api->FreeFMUState(I.c, &state) == fmi3OK && state == NULL, "free state");
    CHECK(api->FreeFMUState(I.c, &copy) == fmi3OK && copy == NULL, "free copy");
    CHECK(api->FreeFMUState(I.c, &copy) == fmi3OK, "free NULL state");
    api->FreeInstance(I.c);
}

/* Model Exchange: a fresh instance in Event Mode or, with continuous, in Continuous-Time Mode. */
static int me_ready(Inst *I, const Api *api, int continuous) {
    fmi3Boolean b[5];
    fmi3Float64 t;
    memset(I, 0, sizeof *I);
    I->api = api;
    I->c = api->InstantiateModelExchange("me", api->token, "", fmi3False, fmi3False, &I->log, logger);
    if (I->c == NULL || api->EnterInitializationMode(I->c, fmi3False, 0.0, 0.0, fmi3False, 0.0) != fmi3OK ||
        api->ExitInitializationMode(I->c) != fmi3OK)
        return CHECK(0, "ME initialization: %s", I->log.count ? I->log.text[I->log.count - 1] : "");
    if (!continuous) return 1;
    return CHECK(api->UpdateDiscreteStates(I->c, &b[0], &b[1], &b[2], &b[3], &b[4], &t) == fmi3OK &&
                     api->EnterContinuousTimeMode(I->c) == fmi3OK, "into Continuous-Time Mode");
}

static void test_model_exchange(const Api *api) {
    Inst I;
    fmi3Boolean b[5], enter = fmi3True, term = fmi3True;
    fmi3Float64 t, x[4], dx[4], z[3], nominal[4];
    size_t n = 0;
    fmi3FMUState state = NULL;
    section_name = "Model Exchange";
    if (!model_exchange) return;
#define ME_CASE(continuous, call, fn, what)                              \
    if (me_ready(&I, api, (continuous))) {                                \
        I.log.count = 0;                                                  \
        EXPECT_ERROR(&I, (call), fn, what);                               \
        api->FreeInstance(I.c);                                           \
    }
    ME_CASE(0, api->SetContinuousStates(I.c, x, 3), "fmi3SetContinuousStates", "states in Event Mode");
    ME_CASE(0, api->EnterEventMode(I.c), "fmi3EnterEventMode", "Event Mode twice");
    ME_CASE(0, api->DoStep(I.c, 0.0, 1e-3, fmi3True, &b[0], &b[1], &b[2], &t), "fmi3DoStep", "doStep in ME");
    ME_CASE(0, api->UpdateDiscreteStates(I.c, NULL, &b[1], &b[2], &b[3], &b[4], &t), "fmi3UpdateDiscreteStates",
            "NULL flag");
    ME_CASE(1, api->UpdateDiscreteStates(I.c, &b[0], &b[1], &b[2], &b[3], &b[4], &t), "fmi3UpdateDiscreteStates",
            "discrete states in Continuous-Time Mode");
    ME_CASE(1, api->SetTime(I.c, INFINITY), "fmi3SetTime", "infinite time");
    ME_CASE(1, api->SetContinuousStates(I.c, x, 4), "fmi3SetContinuousStates", "4 states");
    ME_CASE(1, api->SetContinuousStates(I.c, NULL, 3), "fmi3SetContinuousStates", "NULL states");
    ME_CASE(1, api->GetContinuousStateDerivatives(I.c, dx, 2), "fmi3GetContinuousStateDerivatives", "2 derivatives");
    ME_CASE(1, api->GetEventIndicators(I.c, NULL, 2), "fmi3GetEventIndicators", "NULL indicators");
    ME_CASE(1, api->GetNominalsOfContinuousStates(I.c, nominal, 1), "fmi3GetNominalsOfContinuousStates", "1 nominal");
    ME_CASE(1, api->GetNumberOfContinuousStates(I.c, NULL), "fmi3GetNumberOfContinuousStates", "NULL count");
    ME_CASE(1, api->CompletedIntegratorStep(I.c, fmi3True, &enter, NULL), "fmi3CompletedIntegratorStep",
            "NULL terminateSimulation");
    ME_CASE(1, api->GetOutputDerivatives(I.c, NULL, 0, NULL, NULL, 0), "fmi3GetOutputDerivatives",
            "a Co-Simulation function in ME");
#undef ME_CASE
    if (inst_new(&I, api)) { /* a Co-Simulation instance */
        CHECK(inst_step_mode(&I), "step mode");
        EXPECT_ERROR(&I, api->GetContinuousStates(I.c, x, 3), "fmi3GetContinuousStates", "ME function on CS");
        api->FreeInstance(I.c);
    }
    if (me_ready(&I, api, 1)) {
        CHECK(api->GetNumberOfContinuousStates(I.c, &n) == fmi3OK && n == 3, "3 continuous states (%lu)",
              (unsigned long)n);
        CHECK(api->GetNumberOfEventIndicators(I.c, &n) == fmi3OK && n == 2, "2 event indicators (%lu)",
              (unsigned long)n);
        CHECK(api->GetNominalsOfContinuousStates(I.c, nominal, 3) == fmi3OK && nominal[2] == 1e6, "nominals");
        x[0] = 0.2; x[1] = 0.05; x[2] = 3e6;
        CHECK(api->SetTime(I.c, 0.01) == fmi3OK && api->SetContinuousStates(I.c, x, 3) == fmi3OK &&
                  api->GetContinuousStateDerivatives(I.c, dx, 3) == fmi3OK,
              "derivatives");
        CHECK(dx[0] == 0.05 && isfinite(dx[1]) && isfinite(dx[2]), "dx/dt = v: %g %g %g", dx[0], dx[1], dx[2]);
        CHECK(api->CompletedIntegratorStep(I.c, fmi3True, &enter, &term) == fmi3OK && !enter && !term,
              "completed integrator step");
        x[0] = 0.442 + 1e-6; x[1] = 0.1; x[2] = 0.0; /* past the upper stop */
        api->SetContinuousStates(I.c, x, 3);
        CHECK(api->GetEventIndicators(I.c, z, 2) == fmi3OK && z[1] < 0.0 && z[0] > 0.0, "indicators %g %g", z[0],
              z[1]);
        CHECK(api->GetFMUState(I.c, &state) == fmi3OK, "ME state");
        CHECK(api->EnterEventMode(I.c) == fmi3OK &&
                  api->UpdateDiscreteStates(I.c, &b[0], &b[1], &b[2], &b[3], &b[4], &t) == fmi3OK && !b[0] && !b[1] &&
                  b[3] && !b[4],
              "the landing on the upper stop resets the states");
        CHECK(api->GetContinuousStates(I.c, x, 3) == fmi3OK && x[0] == 0.442 && x[1] == 0.0, "on the stop: %g %g",
              x[0], x[1]);
        CHECK(api->SetFMUState(I.c, state) == fmi3OK && api->GetContinuousStates(I.c, x, 3) == fmi3OK &&
                  x[0] == 0.442 + 1e-6, "the ME state restored");
        CHECK(api->Terminate(I.c) == fmi3OK, "terminate from Continuous-Time Mode");
        api->FreeFMUState(I.c, &state);
        api->FreeInstance(I.c);
    }
}

int main(int argc, char **argv) {
    Api api, other;
    if (argc != 7) {
        fprintf(stderr, "usage: fmi3_robustness MODEL LIBRARY TOKEN VARIABLES OTHER_LIBRARY OTHER_TOKEN\n");
        return 2;
    }
    model_exchange = strcmp(argv[1], "hydraulic_axis") == 0;
    if (!read_variables(argv[4])) { printf("FAIL: cannot read the variables from %s\n", argv[4]); return 1; }
    if (!load_api(&api, argv[2], argv[3]) || !load_api(&other, argv[5], argv[6])) return 1;
    test_instantiate(&api);
    test_null_instance(&api);
    test_foreign(&api, &other);
    test_call_sequence(&api);
    test_variables(&api);
    test_time_and_steps(&api);
    test_unsupported(&api);
    test_states(&api);
    test_model_exchange(&api);
    printf("%s: %ld checks, %ld failed\n", argv[1], n_checks, n_failed);
    dynlib_close(other.lib);
    dynlib_close(api.lib);
    return n_failed == 0 ? 0 : 1;
}
