/* libFuzzer target for the FMI 3.0 glue: the input bytes are a program of FMI 3.0 calls on one model, linked in
 * directly (the FMI 3.0 twin of fuzz_fmi.c; the input reader is shared, fuzz_input.h).
 *
 *   clang -fsanitize=fuzzer,address,undefined -DMAX_SUBSTEPS=5000L -Ifmu_src/include -Ifmu_src/common \
 *         -Ibuild/gen/<model> tests/c/fuzz_fmi3.c fmu_src/common/fmu_core.c fmu_src/common/fmu3_glue.c \
 *         fmu_src/<model>/model.c -lm
 *
 * Operations: instantiation (token, name, eventModeUsed, required intermediate variables, with or without a
 * logger), entering and leaving initialization (tolerance, start and stop times), Float64/Int32 get and set with
 * any value references (scalars, arrays, the independent variable, unknown ones), any nValues and NULL arrays, the
 * types without variables, fmi3DoStep with any times and NULL outputs, output derivatives, FMU states (get, set,
 * free, serialize, deserialize exact / truncated / bit-flipped / arbitrary bytes), terminate, reset.
 * Besides the sanitizers, the target aborts when a rule of this project is broken:
 *   - a non-OK status from an instance with a logger was not logged with that status and the function's name;
 *   - a logged message contains an unescaped '%' or a NULL category;
 *   - fmi3GetFloat64 (or, Model Exchange, fmi3GetContinuousStateDerivatives / fmi3GetEventIndicators) returned
 *     fmi3OK with a NaN or infinite value;
 *   - after fmi3Error (and before fmi3Reset / fmi3SetFMUState) fmi3DoStep or fmi3SetFloat64 did not fail;
 *   - fmi3DoStep returned fmi3OK with eventHandlingNeeded, terminateSimulation or earlyReturn set, or a
 *     lastSuccessfulTime other than t + h;
 *   - a state the FMU just serialized is not accepted back, or an accepted buffer does not serialize back to itself.
 */
#include <stdio.h>
#include <stdlib.h>

#include "fmi3Functions.h"

#define MODEL_VARS_DEFINE_TABLES
#include "fmu_glue.h"
#include "fuzz_input.h"

#define N_STATES 3
#define BUF_CAP 4096
#define MAX_OPS 96
#define MAX_VALUES 64

typedef struct {
    const char *expect_fn;
    int matched[8];
} LogState;

static void fuzz_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    LogState *log = (LogState *)env;
    if (category == NULL || message == NULL || strchr(message, '%') != NULL) abort();
    if (log != NULL && (unsigned)status < 8 && log->expect_fn != NULL && strstr(message, log->expect_fn) != NULL)
        log->matched[status] = 1;
}

typedef struct {
    fmi3Instance c;
    LogState log;
    int has_logger;
    int errored;
    double time;
    fmi3FMUState state[N_STATES];
    unsigned char buf[BUF_CAP];
    size_t buf_n;
} World;

static void begin(World *w, const char *fn) {
    memset(&w->log, 0, sizeof w->log);
    w->log.expect_fn = fn;
}

static void end(World *w, fmi3Status st) {
    if (st != fmi3OK && w->has_logger && !w->log.matched[(unsigned)st & 7u]) {
        fprintf(stderr, "fuzz_fmi3: %s returned status %d without logging it\n", w->log.expect_fn, (int)st);
        abort();
    }
    if (st == fmi3Error) w->errored = 1;
    w->log.expect_fn = NULL;
}

/* A value reference for FMI 3.0: mostly the first element of a variable (its FMI 3.0 reference), sometimes the
 * independent variable, an inner array element (an FMI 2.0 reference only) or any number. */
static unsigned int pick_vr3(Reader *r) {
    uint8_t sel = u8(r);
    if (sel < 200) {
        size_t k = sel % N_VARIABLES;
        while (k > 0 && MODEL_FMI3_COUNT[k] == 0) k--;
        return MODEL_VARIABLES[k].vr;
    }
    if (sel < 216) return MODEL_TIME_VR;
    return pick_vr(r);
}

static size_t count_of(unsigned int vr) {
    if (vr == MODEL_TIME_VR) return 1;
    if (vr > MODEL_MAX_VR || MODEL_VR_TO_VAR[vr] < 0) return 1;
    return MODEL_FMI3_COUNT[MODEL_VR_TO_VAR[vr]] > 0 ? MODEL_FMI3_COUNT[MODEL_VR_TO_VAR[vr]] : 1;
}

static void op_instantiate(World *w, Reader *r) {
    uint8_t how = u8(r);
    char token[64];
    fmi3ValueReference required = 1;
    const char *name = (how & 1) ? NULL : ((how & 2) ? "with %s and %n" : "fuzz");
    int valid = !(how & 1) && !(how & 4) && !(how & 8) && !(how & 16);
    snprintf(token, sizeof token, "%s", MODEL_GUID);
    if (how & 4) token[(how >> 5) % (sizeof MODEL_GUID - 1)] ^= 1;
    if (w->c != NULL) fmi3FreeInstance(w->c);
    w->c = NULL;
    w->has_logger = !(how & 128);
    w->errored = 0;
    w->time = 0.0;
    begin(w, "fmi3InstantiateCoSimulation");
    w->c = fmi3InstantiateCoSimulation(name, token, NULL, fmi3False, (how & 32) ? fmi3True : fmi3False,
                                       (how & 8) ? fmi3True : fmi3False, (how & 64) ? fmi3True : fmi3False,
                                       (how & 16) ? &required : NULL, (how & 16) ? 1u : 0u,
                                       w->has_logger ? &w->log : NULL, w->has_logger ? fuzz_logger : NULL, NULL);
    if ((w->c != NULL) != valid) abort();
    if (w->c == NULL && w->has_logger && !w->log.matched[fmi3Error]) abort();
}

/* Model Exchange (an FMU with MODEL_HAS_ME): an ME instance (valid name and token, or not), and every ME function
 * with sizes 0..4, NULL arrays and arguments, any values. */
static void op_instantiate_me(World *w, Reader *r) {
    uint8_t how = u8(r);
    char token[64];
    const char *name = (how & 1) ? NULL : "fuzz me";
    snprintf(token, sizeof token, "%s", MODEL_GUID);
    if (how & 4) token[(how >> 5) % (sizeof MODEL_GUID - 1)] ^= 1;
    if (w->c != NULL) fmi3FreeInstance(w->c);
    w->has_logger = !(how & 128);
    w->errored = 0;
    w->time = 0.0;
    begin(w, "fmi3InstantiateModelExchange");
    w->c = fmi3InstantiateModelExchange(name, token, NULL, fmi3False, (how & 32) ? fmi3True : fmi3False,
                                        w->has_logger ? &w->log : NULL, w->has_logger ? fuzz_logger : NULL);
    if ((w->c != NULL) != (MODEL_HAS_ME && !(how & 1) && !(how & 4))) abort();
    if (w->c == NULL && w->has_logger && !w->log.matched[fmi3Error]) abort();
}

static void op_model_exchange(World *w, Reader *r) {
    uint8_t sel = u8(r);
    size_t n = u8(r) % 5, k, count = 0;
    const int null_arg = (sel & 0x80) != 0;
    fmi3Float64 x[4] = {0.0, 0.0, 0.0, 0.0}, t = 0.0;
    fmi3Boolean b[5];
    fmi3Status st;
    for (k = 0; k < n; k++) x[k] = pick_value(r, NULL);
    switch (sel % 12) {
    case 0: begin(w, "fmi3SetTime"); st = fmi3SetTime(w->c, pick_value(r, NULL)); break;
    case 1: begin(w, "fmi3SetContinuousStates"); st = fmi3SetContinuousStates(w->c, null_arg ? NULL : x, n); break;
    case 2:
        begin(w, "fmi3GetContinuousStateDerivatives");
        st = fmi3GetContinuousStateDerivatives(w->c, null_arg ? NULL : x, n);
        break;
    case 3: begin(w, "fmi3GetEventIndicators"); st = fmi3GetEventIndicators(w->c, null_arg ? NULL : x, n); break;
    case 4: begin(w, "fmi3GetContinuousStates"); st = fmi3GetContinuousStates(w->c, null_arg ? NULL : x, n); break;
    case 5:
        begin(w, "fmi3GetNominalsOfContinuousStates");
        st = fmi3GetNominalsOfContinuousStates(w->c, null_arg ? NULL : x, n);
        break;
    case 6: begin(w, "fmi3EnterEventMode"); st = fmi3EnterEventMode(w->c); break;
    case 7:
        begin(w, "fmi3UpdateDiscreteStates");
        st = fmi3UpdateDiscreteStates(w->c, null_arg ? NULL : &b[0], &b[1], &b[2], &b[3], &b[4], &t);
        break;
    case 8: begin(w, "fmi3EnterContinuousTimeMode"); st = fmi3EnterContinuousTimeMode(w->c); break;
    case 9:
        begin(w, "fmi3CompletedIntegratorStep");
        st = fmi3CompletedIntegratorStep(w->c, fmi3True, null_arg ? NULL : &b[0], &b[1]);
        break;
    case 10:
        begin(w, "fmi3GetNumberOfContinuousStates");
        st = fmi3GetNumberOfContinuousStates(w->c, null_arg ? NULL : &count);
        break;
    default:
        begin(w, "fmi3GetNumberOfEventIndicators");
        st = fmi3GetNumberOfEventIndicators(w->c, null_arg ? NULL : &count);
        break;
    }
    end(w, st);
    if (st == fmi3OK && (sel % 12 == 2 || sel % 12 == 3))
        for (k = 0; k < n; k++)
            if (!isfinite(x[k])) abort(); /* an OK derivative or indicator is finite */
}

static void op_values(World *w, Reader *r, int set, int integer) {
    fmi3ValueReference vr[4];
    double v[MAX_VALUES];
    fmi3Int32 iv[MAX_VALUES];
    size_t n = u8(r) % 5, k, total = 0, nvalues;
    uint8_t nulls = u8(r);
    fmi3Status st;
    int was_errored = w->errored;
    for (k = 0; k < n; k++) {
        vr[k] = pick_vr3(r);
        total += count_of(vr[k]);
    }
    if (total > MAX_VALUES) total = MAX_VALUES;
    nvalues = (nulls & 12) == 4 ? (total + 1) % (MAX_VALUES + 1) : ((nulls & 12) == 8 ? total / 2 : total);
    for (k = 0; k < nvalues; k++) {
        v[k] = pick_value(r, n > 0 ? lookup_var(vr[k % n]) : NULL); /* near the bounds of the variables named */
        iv[k] = pick_int(r);
    }
    begin(w, set ? (integer ? "fmi3SetInt32" : "fmi3SetFloat64") : (integer ? "fmi3GetInt32" : "fmi3GetFloat64"));
    if (set && integer) st = fmi3SetInt32(w->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : iv, nvalues);
    else if (set) st = fmi3SetFloat64(w->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : v, nvalues);
    else if (integer) st = fmi3GetInt32(w->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : iv, nvalues);
    else st = fmi3GetFloat64(w->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : v, nvalues);
    end(w, st);
    if (set && !integer && was_errored && st != fmi3Error) abort();
    if (!set && !integer && st == fmi3OK && (nulls & 3) == 0)
        for (k = 0; k < nvalues; k++)
            if (!isfinite(v[k])) abort();
}

static void op_no_variables(World *w, Reader *r) {
    fmi3ValueReference vr = pick_vr3(r);
    uint8_t sel = u8(r);
    size_t n = sel & 1;
    float f = 0;
    fmi3Boolean b = fmi3False;
    fmi3String s = "x";
    fmi3UInt64 u = 0;
    const fmi3ValueReference *pvr = (sel & 2) ? NULL : &vr;
    switch ((sel >> 2) % 5) {
    case 0: begin(w, "fmi3GetFloat32"); end(w, fmi3GetFloat32(w->c, pvr, n, &f, n)); break;
    case 1: begin(w, "fmi3SetBoolean"); end(w, fmi3SetBoolean(w->c, pvr, n, &b, n)); break;
    case 2: begin(w, "fmi3GetString"); end(w, fmi3GetString(w->c, pvr, n, &s, n)); break;
    case 3: begin(w, "fmi3SetUInt64"); end(w, fmi3SetUInt64(w->c, pvr, n, &u, n)); break;
    default: {
        fmi3Int32 order = 1;
        double d = 0;
        begin(w, "fmi3GetOutputDerivatives");
        end(w, fmi3GetOutputDerivatives(w->c, pvr, n, &order, &d, n));
    }
    }
}

static void op_do_step(World *w, Reader *r) {
    uint8_t sel = u8(r);
    double t = (sel & 1) ? pick_value(r, NULL) : w->time, h = pick_step(r), last = -1;
    fmi3Boolean event = fmi3True, term = fmi3True, early = fmi3True;
    int was_errored = w->errored;
    fmi3Status st;
    begin(w, "fmi3DoStep");
    st = fmi3DoStep(w->c, t, h, (sel & 2) ? fmi3True : fmi3False, (sel & 4) ? NULL : &event, &term, &early,
                    (sel & 8) ? NULL : &last);
    end(w, st);
    if (was_errored && st != fmi3Error) abort();
    if (st == fmi3OK) {
        if (event || term || early || last != t + h) abort();
        w->time = t + h;
    }
}

static void op_state(World *w, Reader *r) {
    uint8_t sel = u8(r);
    fmi3FMUState *slot = &w->state[(sel >> 4) % N_STATES];
    fmi3Status st;
    size_t size = 0;
    switch (sel % 6) {
    case 0: begin(w, "fmi3GetFMUState"); end(w, fmi3GetFMUState(w->c, slot)); break;
    case 1:
        if (*slot == NULL) break;
        begin(w, "fmi3SetFMUState");
        st = fmi3SetFMUState(w->c, *slot);
        end(w, st);
        if (st == fmi3OK) { /* out of the error state; the time is the restored one: read it from the FMU */
            double t = 0;
            fmi3ValueReference tvr = MODEL_TIME_VR;
            w->errored = 0;
            begin(w, "fmi3GetFloat64");
            st = fmi3GetFloat64(w->c, &tvr, 1, &t, 1);
            end(w, st);
            if (st == fmi3OK) w->time = t;
        }
        break;
    case 2: begin(w, "fmi3FreeFMUState"); end(w, fmi3FreeFMUState(w->c, slot)); break;
    case 3: {
        if (*slot == NULL) break;
        begin(w, "fmi3SerializedFMUStateSize");
        st = fmi3SerializedFMUStateSize(w->c, *slot, &size);
        end(w, st);
        if (st != fmi3OK || size > BUF_CAP) break;
        begin(w, "fmi3SerializeFMUState");
        st = fmi3SerializeFMUState(w->c, *slot, w->buf, (sel & 8) ? size - 1 : size);
        end(w, st);
        if ((sel & 8) && st == fmi3OK) abort();
        if (st == fmi3OK) {
            fmi3FMUState back = NULL;
            w->buf_n = size;
            begin(w, "fmi3DeserializeFMUState");
            st = fmi3DeserializeFMUState(w->c, w->buf, size, &back);
            end(w, st);
            if (st != fmi3OK && !w->errored) abort();
            if (back != NULL) { begin(w, "fmi3FreeFMUState"); end(w, fmi3FreeFMUState(w->c, &back)); }
        }
        break;
    }
    default: { /* deserialize the last buffer, mutated, or arbitrary bytes */
        unsigned char tmp[BUF_CAP];
        size_t n = w->buf_n, k;
        uint8_t how = u8(r);
        memcpy(tmp, w->buf, n);
        if (how % 4 == 1 && n > 0) n -= 1 + u8(r) % n;
        if (how % 4 == 2 && n > 0) tmp[u32(r) % n] ^= (unsigned char)(1u << (u8(r) % 8));
        if (how % 4 == 3) for (n = u8(r) % 200, k = 0; k < n; k++) tmp[k] = u8(r);
        begin(w, "fmi3DeserializeFMUState");
        st = fmi3DeserializeFMUState(w->c, tmp, n, slot);
        end(w, st);
        if (st == fmi3OK) {
            unsigned char again[BUF_CAP];
            if (fmi3SerializedFMUStateSize(w->c, *slot, &size) != fmi3OK || size != n ||
                fmi3SerializeFMUState(w->c, *slot, again, size) != fmi3OK || memcmp(again, tmp, n) != 0)
                abort();
        }
    }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static World w;
    Reader r;
    int op, k;
    r.p = data;
    r.n = size;
    memset(&w, 0, sizeof w);
    for (op = 0; op < MAX_OPS && r.n > 0; op++) {
        uint8_t code = u8(&r);
        if (code % 24 == 0) { op_instantiate(&w, &r); continue; }
        if (w.c == NULL) {
            if (fmi3DoStep(NULL, 0, 1e-3, fmi3False, NULL, NULL, NULL, NULL) != fmi3Error) abort();
            continue;
        }
        switch (code % 24) {
        case 1: {
            uint8_t f = u8(&r);
            double tol = (f & 1) ? pick_value(&r, NULL) : 1e-6, start = (f & 2) ? pick_value(&r, NULL) : 0.0;
            double stop = (f & 4) ? pick_value(&r, NULL) : start + 0.01 * (1 + (f >> 4));
            fmi3Status st;
            begin(&w, "fmi3EnterInitializationMode");
            st = fmi3EnterInitializationMode(w.c, (f & 8) ? fmi3True : fmi3False, tol, start,
                                             (f & 64) ? fmi3True : fmi3False, stop);
            end(&w, st);
            if (st == fmi3OK) w.time = start;
            break;
        }
        case 2: begin(&w, "fmi3ExitInitializationMode"); end(&w, fmi3ExitInitializationMode(w.c)); break;
        case 3: begin(&w, "fmi3Terminate"); end(&w, fmi3Terminate(w.c)); break;
        case 4: {
            fmi3Status st;
            begin(&w, "fmi3Reset");
            st = fmi3Reset(w.c);
            end(&w, st);
            if (st != fmi3OK) abort();
            w.errored = 0;
            w.time = 0.0;
            break;
        }
        case 5: case 6: op_values(&w, &r, 1, 0); break;
        case 7: op_values(&w, &r, 1, 1); break;
        case 8: case 9: op_values(&w, &r, 0, 0); break;
        case 10: op_values(&w, &r, 0, 1); break;
        case 11: op_no_variables(&w, &r); break;
        case 12: case 13: case 14: op_state(&w, &r); break;
        case 15: { /* the standard start-up in one op */
            fmi3Status st;
            begin(&w, "fmi3EnterInitializationMode");
            st = fmi3EnterInitializationMode(w.c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
            end(&w, st);
            if (st == fmi3OK) w.time = 0.0;
            begin(&w, "fmi3ExitInitializationMode");
            end(&w, fmi3ExitInitializationMode(w.c));
            break;
        }
        case 16: begin(&w, "fmi3EnterEventMode"); end(&w, fmi3EnterEventMode(w.c)); break;
        case 17: if (MODEL_HAS_ME) op_instantiate_me(&w, &r); else op_do_step(&w, &r); break;
        case 18: if (MODEL_HAS_ME) op_model_exchange(&w, &r); else op_do_step(&w, &r); break;
        default: op_do_step(&w, &r); break;
        }
    }
    for (k = 0; k < N_STATES; k++)
        if (w.state[k] != NULL && w.c != NULL) fmi3FreeFMUState(w.c, &w.state[k]);
    for (k = 0; k < N_STATES; k++)
        if (w.state[k] != NULL) { /* no instance left: free through a temporary one */
            fmi3Instance c = fmi3InstantiateCoSimulation("cleanup", MODEL_GUID, NULL, fmi3False, fmi3False, fmi3False,
                                                         fmi3False, NULL, 0, NULL, NULL, NULL);
            if (c == NULL || fmi3FreeFMUState(c, &w.state[k]) != fmi3OK) abort();
            fmi3FreeInstance(c);
        }
    if (w.c != NULL) fmi3FreeInstance(w.c);
    (void)MODEL_INTERNAL_START;
    (void)MODEL_REAL_OUTPUTS;
    return 0;
}
