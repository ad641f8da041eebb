/* libFuzzer target: the input bytes are a program of FMI 2.0 calls on one model, linked in directly.
 *
 *   clang -fsanitize=fuzzer,address,undefined -DMAX_SUBSTEPS=5000L -Ifmu_src/include -Ifmu_src/common \
 *         -Ibuild/gen/<model> tests/c/fuzz_fmi.c fmu_src/common/fmu_core.c fmu_src/common/fmu_glue.c \
 *         fmu_src/<model>/model.c -lm
 *
 * Each operation takes an opcode byte and its arguments from the input: value references (mostly the model's own,
 * sometimes any 32-bit number), values (including NaN, +-Inf, +-DBL_MAX, denormals, bounds and raw bit patterns),
 * step sizes, communication points, the call order, FMU states got from the instances, serialized buffers (exact,
 * truncated, bit-flipped, field-forged with a recomputed checksum) and arbitrary byte strings for
 * fmi2DeSerializeFMUstate. Only pointers that the FMU handed out, NULL, or the program's own buffers are passed.
 *
 * Besides the sanitizers, the target aborts when an FMI rule of this project is broken:
 *   - a non-OK status from a live instance with a logger was not logged with that status and the function's name;
 *   - a logged message contains an unescaped '%', or a NULL instance name or category;
 *   - fmi2GetReal (or, Model Exchange, fmi2GetDerivatives / fmi2GetEventIndicators) returned fmi2OK with a NaN or
 *     infinite value;
 *   - after fmi2Error (and before fmi2Reset / fmi2SetFMUstate) fmi2DoStep or fmi2SetReal did not return fmi2Error;
 *   - fmi2DoStep allocated memory;
 *   - a serialized state that the FMU accepts does not serialize back to the same bytes, or a state the FMU just
 *     serialized is not accepted back.
 * MAX_SUBSTEPS (the plant's work limit per step) is lowered so that every input runs in milliseconds.
 */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_VARS_DEFINE_TABLES
#include "fmu_glue.h"
#include "fuzz_input.h"
#include "state_format.h"

#define N_SLOTS 2
#define N_STATES 4
#define N_BUFFERS 2
#define BUF_CAP 2048
#define MAX_OPS 96
#define MAX_STEPS 24

/* ------------------------------------------------------------------------------------------------ callbacks */

static long n_alloc, fail_countdown; /* the fuzzer is single-threaded */

static void *fuzz_calloc(size_t nobj, size_t size) {
    if (fail_countdown > 0 && --fail_countdown == 0) return NULL;
    n_alloc++;
    return calloc(nobj, size);
}

typedef struct {
    const char *expect_fn; /* the function being called */
    int calls;             /* messages during the current call */
    int matched[8];        /* per status: a message with that status named expect_fn */
} LogState;

static void fuzz_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    LogState *log = (LogState *)env;
    if (name == NULL || category == NULL || message == NULL) abort();
    if (strchr(message, '%') != NULL) abort(); /* hosts may pass the message to printf */
    if (strcmp(category, "logStatusError") != 0 && strcmp(category, "logStatusWarning") != 0 &&
        strcmp(category, "logAll") != 0)
        abort();
    if (log == NULL) return;
    log->calls++;
    if ((unsigned)status < 8 && log->expect_fn != NULL && strstr(message, log->expect_fn) != NULL)
        log->matched[status] = 1;
}

/* ------------------------------------------------------------------------------------------------ world */

typedef struct {
    fmi2Component c;
    fmi2CallbackFunctions cb;
    LogState log;
    int has_logger;
    int errored; /* an fmi2Error was returned and nothing has left the error state since */
    double time; /* the FMU time as far as the program can tell */
} Slot;

typedef struct {
    fmi2FMUstate s;
    double time; /* the FMU time stored in the state */
} StateSlot;

typedef struct {
    unsigned char b[BUF_CAP];
    size_t n;
} Buffer;

typedef struct {
    Slot slot[N_SLOTS];
    StateSlot state[N_STATES];
    Buffer buf[N_BUFFERS];
    int steps;
} World;

static void begin(Slot *s, const char *fn) {
    memset(&s->log, 0, sizeof s->log);
    s->log.expect_fn = fn;
}

/* Checks the reporting rule after a call on a live instance. */
static void end(Slot *s, fmi2Status st) {
    if (st != fmi2OK && s->has_logger && !s->log.matched[(unsigned)st & 7u]) {
        fprintf(stderr, "fuzz_fmi: %s returned status %d without logging it\n", s->log.expect_fn, (int)st);
        abort();
    }
    if (st == fmi2Error) s->errored = 1;
    s->log.expect_fn = NULL;
}


static double time_in(const unsigned char *b, size_t n) {
    uint64_t bits = 0;
    double v;
    int k;
    if (n < 80) return 0.0;
    for (k = 7; k >= 0; k--) bits = bits << 8 | b[72 + k];
    memcpy(&v, &bits, sizeof v);
    return v;
}

/* A state the FMU accepted must serialize back to exactly the same bytes. */
static void check_canonical(Slot *s, fmi2FMUstate st, const unsigned char *bytes, size_t n) {
    unsigned char again[BUF_CAP];
    size_t size = 0;
    if (fmi2SerializedFMUstateSize(s->c, st, &size) != fmi2OK || size != n || size > sizeof again ||
        fmi2SerializeFMUstate(s->c, st, (fmi2Byte *)again, size) != fmi2OK || memcmp(again, bytes, n) != 0) {
        size_t k;
        for (k = 0; k < n && k < size; k++)
            if (again[k] != bytes[k]) break;
        fprintf(stderr, "fuzz_fmi: an accepted serialized state does not serialize back to the same bytes "
                        "(size %lu/%lu, first difference at byte %lu)\n", (unsigned long)n, (unsigned long)size,
                (unsigned long)k);
        abort();
    }
}

static void free_state(World *w, int k) {
    int j;
    if (w->state[k].s == NULL) return;
    for (j = 0; j < N_SLOTS; j++) {
        if (w->slot[j].c == NULL) continue;
        begin(&w->slot[j], "fmi2FreeFMUstate");
        end(&w->slot[j], fmi2FreeFMUstate(w->slot[j].c, &w->state[k].s));
        if (w->state[k].s == NULL) return;
    }
    if (w->state[k].s != NULL) { /* no live instance: free through a temporary one */
        fmi2CallbackFunctions cb = {NULL, calloc, free, NULL, NULL};
        fmi2Component c = fmi2Instantiate("cleanup", fmi2CoSimulation, MODEL_GUID, "", &cb, fmi2False, fmi2False);
        if (c == NULL || fmi2FreeFMUstate(c, &w->state[k].s) != fmi2OK) abort();
        fmi2FreeInstance(c);
    }
}

static void op_instantiate(World *w, Reader *r) {
    Slot *s = &w->slot[u8(r) % N_SLOTS];
    uint8_t how = u8(r), guid_sel = u8(r), flags = u8(r);
    const char *guid = MODEL_GUID;
    int guid_ok = 1, type_ok;
    fmi2Type type = fmi2CoSimulation;
    char wrong[64];
    const char *name = (flags & 8) ? "name with %s and %n" : ((flags & 16) ? "" : "fuzz");
    if (s->c != NULL) fmi2FreeInstance(s->c);
    memset(s, 0, sizeof *s);
    s->cb.logger = fuzz_logger;
    s->cb.allocateMemory = fuzz_calloc;
    s->cb.freeMemory = free;
    s->cb.componentEnvironment = &s->log;
    s->has_logger = 1;
    if (guid_sel % 8 >= 1 && guid_sel % 8 <= 3) guid_ok = 0;
    if (guid_sel % 8 == 1) guid = NULL;
    if (guid_sel % 8 == 2) {
        snprintf(wrong, sizeof wrong, "%s", MODEL_GUID);
        wrong[(guid_sel >> 3) % (sizeof MODEL_GUID - 1)] ^= 1;
        guid = wrong;
    }
    if (guid_sel % 8 == 3) guid = "";
    if (flags & 1) type = fmi2ModelExchange;
    if (flags & 2) type = (fmi2Type)(int)u8(r);
    switch (how % 8) {
    case 1: s->cb.logger = NULL; s->has_logger = 0; break;
    case 2: s->cb.allocateMemory = NULL; break;
    case 3: s->cb.freeMemory = NULL; break;
    case 4: fail_countdown = 1 + u8(r) % 3; break;
    case 5: s->cb.componentEnvironment = NULL; s->has_logger = 0; break;
    default: break;
    }
    type_ok = type == fmi2CoSimulation || (MODEL_HAS_ME && type == fmi2ModelExchange);
    begin(s, "fmi2Instantiate");
    s->c = fmi2Instantiate((flags & 4) ? NULL : name, type, guid, "", how % 8 == 6 ? NULL : &s->cb,
                           (flags & 32) ? fmi2True : fmi2False, (flags & 64) ? fmi2True : fmi2False);
    fail_countdown = 0;
    if (s->c == NULL) {
        /* refused: must have been for a reason, and reported when a logger could be */
        int valid = guid_ok && type_ok && !(flags & 4) && how % 8 != 2 && how % 8 != 3 &&
                    how % 8 != 4 && how % 8 != 6;
        if (valid) abort();
        if (s->has_logger && how % 8 != 6 && !s->log.matched[fmi2Error]) abort();
        return;
    }
    if (!guid_ok || !type_ok || (flags & 4) || how % 8 == 2 || how % 8 == 3) abort();
}

static void op_set(Reader *r, Slot *s, int integer) {
    fmi2ValueReference vr[4];
    double v[4];
    fmi2Integer iv[4];
    size_t n = u8(r) % 5, k;
    uint8_t nulls = u8(r);
    fmi2Status st;
    int was_errored = s->errored;
    for (k = 0; k < n; k++) {
        vr[k] = pick_vr(r);
        if (integer) iv[k] = pick_int(r);
        else v[k] = pick_value(r, lookup_var(vr[k]));
    }
    if (integer) {
        begin(s, "fmi2SetInteger");
        st = fmi2SetInteger(s->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : iv);
    } else {
        begin(s, "fmi2SetReal");
        st = fmi2SetReal(s->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : v);
    }
    end(s, st);
    if (was_errored && st != fmi2Error) abort();
}

static void op_get(Reader *r, Slot *s, int integer) {
    fmi2ValueReference vr[8];
    double v[8];
    fmi2Integer iv[8];
    size_t n = u8(r) % 9, k;
    uint8_t nulls = u8(r);
    fmi2Status st;
    for (k = 0; k < n; k++) vr[k] = pick_vr(r);
    if (integer) {
        begin(s, "fmi2GetInteger");
        st = fmi2GetInteger(s->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : iv);
    } else {
        begin(s, "fmi2GetReal");
        st = fmi2GetReal(s->c, (nulls & 3) == 1 ? NULL : vr, n, (nulls & 3) == 2 ? NULL : v);
    }
    end(s, st);
    if (st == fmi2OK && !integer && (nulls & 3) == 0) {
        for (k = 0; k < n; k++)
            if (!isfinite(v[k])) {
                fprintf(stderr, "fuzz_fmi: fmi2GetReal returned fmi2OK with vr %u = %g\n", vr[k], v[k]);
                abort();
            }
    }
}

static void op_bool_string(Reader *r, Slot *s) {
    fmi2ValueReference vr = pick_vr(r);
    fmi2Boolean b = fmi2True;
    fmi2String str = "x";
    uint8_t sel = u8(r);
    size_t n = (sel >> 2) & 1;
    const fmi2ValueReference *pvr = (sel & 8) ? NULL : &vr;
    fmi2Status st;
    switch (sel & 3) {
    case 0: begin(s, "fmi2GetBoolean"); st = fmi2GetBoolean(s->c, pvr, n, &b); break;
    case 1: begin(s, "fmi2SetBoolean"); st = fmi2SetBoolean(s->c, pvr, n, &b); break;
    case 2: begin(s, "fmi2GetString"); st = fmi2GetString(s->c, pvr, n, &str); break;
    default: begin(s, "fmi2SetString"); st = fmi2SetString(s->c, pvr, n, &str); break;
    }
    end(s, st);
}

static void op_do_step(World *w, Reader *r, Slot *s) {
    uint8_t sel = u8(r);
    double h = pick_step(r), t;
    long before;
    fmi2Status st;
    int was_errored = s->errored;
    if (w->steps >= MAX_STEPS) return;
    w->steps++;
    switch (sel % 8) {
    case 0: t = s->time + 1e-12; break;
    case 1: t = pick_value(r, NULL); break;
    case 2: t = s->time - h; break;
    default: t = s->time; break;
    }
    before = n_alloc;
    begin(s, "fmi2DoStep");
    st = fmi2DoStep(s->c, t, h, (sel & 8) ? fmi2True : fmi2False);
    end(s, st);
    if (n_alloc != before) {
        fprintf(stderr, "fuzz_fmi: fmi2DoStep allocated memory\n");
        abort();
    }
    if (was_errored && st != fmi2Error) abort();
    if (st == fmi2OK) s->time = t + h;
}

static void op_state(World *w, Reader *r, Slot *s) {
    uint8_t sel = u8(r);
    StateSlot *ss = &w->state[u8(r) % N_STATES];
    fmi2Status st;
    switch (sel % 4) {
    case 0: /* get, into a new or an existing state */
        if (sel & 4) free_state(w, (int)(ss - w->state));
        begin(s, "fmi2GetFMUstate");
        st = fmi2GetFMUstate(s->c, &ss->s);
        end(s, st);
        if (st == fmi2OK) ss->time = s->time;
        break;
    case 1: /* set */
        begin(s, "fmi2SetFMUstate");
        st = fmi2SetFMUstate(s->c, ss->s);
        end(s, st);
        if (st == fmi2OK) {
            s->errored = 0;
            s->time = ss->time;
        }
        break;
    case 2: /* free */
        begin(s, "fmi2FreeFMUstate");
        st = fmi2FreeFMUstate(s->c, &ss->s);
        end(s, st);
        if (st == fmi2OK && ss->s != NULL) abort();
        break;
    default: { /* serialize into a buffer; the FMU must accept it back */
        Buffer *b = &w->buf[u8(r) % N_BUFFERS];
        size_t size = 0;
        begin(s, "fmi2SerializedFMUstateSize");
        st = fmi2SerializedFMUstateSize(s->c, ss->s, &size);
        end(s, st);
        if (st != fmi2OK) break;
        if (size > BUF_CAP) abort();
        begin(s, "fmi2SerializeFMUstate");
        st = fmi2SerializeFMUstate(s->c, ss->s, (fmi2Byte *)b->b, (sel & 8) ? size - 1 : size);
        end(s, st);
        if ((sel & 8) && st == fmi2OK) abort(); /* a buffer one byte short must be refused */
        if (st != fmi2OK) break;
        b->n = size;
        {
            fmi2FMUstate back = NULL;
            begin(s, "fmi2DeSerializeFMUstate");
            st = fmi2DeSerializeFMUstate(s->c, (const fmi2Byte *)b->b, b->n, &back);
            end(s, st);
            if (st != fmi2OK || back == NULL) {
                fprintf(stderr, "fuzz_fmi: the FMU rejects a state it serialized itself\n");
                abort();
            }
            check_canonical(s, back, b->b, b->n);
            begin(s, "fmi2FreeFMUstate");
            end(s, fmi2FreeFMUstate(s->c, &back));
        }
        break;
    }
    }
}

/* Deserialize a buffer: as is, truncated, with flipped bits, with a forged field and a recomputed CRC, or bytes
 * straight from the input. */
static void op_deserialize(World *w, Reader *r, Slot *s) {
    uint8_t sel = u8(r);
    StateSlot *ss = &w->state[u8(r) % N_STATES];
    Buffer *b = &w->buf[u8(r) % N_BUFFERS];
    unsigned char tmp[BUF_CAP];
    size_t n = b->n, k;
    fmi2Status st;
    memcpy(tmp, b->b, n);
    switch (sel % 6) {
    case 0: break;
    case 1: n = n > 0 ? u8(r) % n : 0; break; /* truncated */
    case 2: { /* flip bits */
        int flips = 1 + u8(r) % 3;
        for (k = 0; k < (size_t)flips && n > 0; k++) {
            size_t at = (((size_t)u8(r) << 8) | u8(r)) % n;
            tmp[at] ^= (unsigned char)(1u << (u8(r) % 8));
        }
        break;
    }
    case 3: /* forge a field and fix the checksum, to get past the CRC into the content checks */
    case 4:
        if (n >= 100) {
            size_t at = (((size_t)u8(r) << 8) | u8(r)) % (n - 4);
            int len = 1 + u8(r) % 8;
            for (k = 0; k < (size_t)len && at + k < n - 4; k++) tmp[at + k] = u8(r);
            {
                uint32_t crc = crc32_ieee(tmp, n - 4);
                for (k = 0; k < 4; k++) tmp[n - 4 + k] = (unsigned char)(crc >> (8 * k));
            }
        }
        break;
    default: /* arbitrary bytes from the input */
        n = u8(r);
        if (sel & 8) n = n * 4;
        for (k = 0; k < n && k < BUF_CAP; k++) tmp[k] = u8(r);
        if (n > BUF_CAP) n = BUF_CAP;
        break;
    }
    begin(s, "fmi2DeSerializeFMUstate");
    st = fmi2DeSerializeFMUstate(s->c, (const fmi2Byte *)tmp, n, &ss->s);
    end(s, st);
    if (st == fmi2OK) {
        ss->time = time_in(tmp, n);
        check_canonical(s, ss->s, tmp, n);
    }
}

static void op_status(Reader *r, Slot *s) {
    uint8_t sel = u8(r);
    fmi2StatusKind kind = (fmi2StatusKind)(int)(u8(r) % 6);
    fmi2Status stv;
    fmi2Real rv;
    fmi2Integer iv;
    fmi2Boolean bv;
    fmi2String sv;
    int null_arg = (sel & 8) != 0;
    fmi2Status st;
    switch (sel % 5) {
    case 0: begin(s, "fmi2GetStatus"); st = fmi2GetStatus(s->c, kind, null_arg ? NULL : &stv); break;
    case 1: begin(s, "fmi2GetRealStatus"); st = fmi2GetRealStatus(s->c, kind, null_arg ? NULL : &rv); break;
    case 2: begin(s, "fmi2GetIntegerStatus"); st = fmi2GetIntegerStatus(s->c, kind, null_arg ? NULL : &iv); break;
    case 3: begin(s, "fmi2GetBooleanStatus"); st = fmi2GetBooleanStatus(s->c, kind, null_arg ? NULL : &bv); break;
    default: begin(s, "fmi2GetStringStatus"); st = fmi2GetStringStatus(s->c, kind, null_arg ? NULL : &sv); break;
    }
    end(s, st);
}

static void op_misc(Reader *r, Slot *s) {
    static const fmi2String cats[] = {"logAll", "logStatusError", "logStatusWarning", "nope %s", NULL};
    uint8_t sel = u8(r);
    fmi2ValueReference vr[2] = {pick_vr(r), pick_vr(r)};
    fmi2Integer order[2] = {1, 1};
    fmi2Real value[2] = {0.0, 0.0};
    size_t n = u8(r) % 3;
    fmi2Status st;
    switch (sel % 5) {
    case 0: {
        fmi2String chosen[2] = {cats[u8(r) % 5], cats[u8(r) % 5]};
        begin(s, "fmi2SetDebugLogging");
        st = fmi2SetDebugLogging(s->c, (sel & 8) ? fmi2True : fmi2False, n, (sel & 16) ? NULL : chosen);
        break;
    }
    case 1:
        begin(s, "fmi2SetRealInputDerivatives");
        st = fmi2SetRealInputDerivatives(s->c, (sel & 8) ? NULL : vr, n, order, value);
        break;
    case 2:
        begin(s, "fmi2GetRealOutputDerivatives");
        st = fmi2GetRealOutputDerivatives(s->c, (sel & 8) ? NULL : vr, n, order, value);
        break;
    case 3:
        begin(s, "fmi2GetDirectionalDerivative");
        st = fmi2GetDirectionalDerivative(s->c, vr, n, vr, n, value, value);
        break;
    default:
        begin(s, "fmi2CancelStep");
        st = fmi2CancelStep(s->c);
        break;
    }
    end(s, st);
}

/* Model Exchange (an FMU with MODEL_HAS_ME; op_instantiate's flag 1 makes an ME instance): every ME function with
 * sizes 0..4, NULL arrays and arguments, any state values. */
static void op_model_exchange(Reader *r, Slot *s) {
#if MODEL_HAS_ME
    uint8_t sel = u8(r);
    size_t n = u8(r) % 5, k;
    const int null_arg = (sel & 0x80) != 0;
    fmi2Real x[4] = {0.0, 0.0, 0.0, 0.0};
    fmi2EventInfo info;
    fmi2Boolean b1 = fmi2False, b2 = fmi2False;
    fmi2Status st;
    for (k = 0; k < n; k++) x[k] = pick_value(r, NULL);
    switch (sel % 10) {
    case 0: begin(s, "fmi2SetTime"); st = fmi2SetTime(s->c, pick_value(r, NULL)); break;
    case 1: begin(s, "fmi2SetContinuousStates"); st = fmi2SetContinuousStates(s->c, null_arg ? NULL : x, n); break;
    case 2: begin(s, "fmi2GetDerivatives"); st = fmi2GetDerivatives(s->c, null_arg ? NULL : x, n); break;
    case 3: begin(s, "fmi2GetEventIndicators"); st = fmi2GetEventIndicators(s->c, null_arg ? NULL : x, n); break;
    case 4: begin(s, "fmi2GetContinuousStates"); st = fmi2GetContinuousStates(s->c, null_arg ? NULL : x, n); break;
    case 5:
        begin(s, "fmi2GetNominalsOfContinuousStates");
        st = fmi2GetNominalsOfContinuousStates(s->c, null_arg ? NULL : x, n);
        break;
    case 6: begin(s, "fmi2EnterEventMode"); st = fmi2EnterEventMode(s->c); break;
    case 7: begin(s, "fmi2NewDiscreteStates"); st = fmi2NewDiscreteStates(s->c, null_arg ? NULL : &info); break;
    case 8: begin(s, "fmi2EnterContinuousTimeMode"); st = fmi2EnterContinuousTimeMode(s->c); break;
    default:
        begin(s, "fmi2CompletedIntegratorStep");
        st = fmi2CompletedIntegratorStep(s->c, fmi2True, null_arg ? NULL : &b1, &b2);
        break;
    }
    end(s, st);
    if (st == fmi2OK && (sel % 10 == 2 || sel % 10 == 3))
        for (k = 0; k < n; k++)
            if (!isfinite(x[k])) {
                fprintf(stderr, "fuzz_fmi: %s returned fmi2OK with a non-finite value\n",
                        sel % 10 == 2 ? "fmi2GetDerivatives" : "fmi2GetEventIndicators");
                abort();
            }
#else
    (void)r;
    (void)s;
#endif
}

/* Every function with a NULL component: fmi2Error, nothing else. */
static void op_null_component(Reader *r) {
    fmi2ValueReference vr = pick_vr(r);
    double v = 0.0;
    fmi2FMUstate st = NULL;
    if (fmi2DoStep(NULL, 0.0, 1e-3, fmi2True) != fmi2Error || fmi2SetReal(NULL, &vr, 1, &v) != fmi2Error ||
        fmi2GetReal(NULL, &vr, 1, &v) != fmi2Error || fmi2Reset(NULL) != fmi2Error ||
        fmi2GetFMUstate(NULL, &st) != fmi2Error || st != NULL || fmi2EnterInitializationMode(NULL) != fmi2Error)
        abort();
    fmi2FreeInstance(NULL);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static World w; /* zeroed at the start of every input below */
    Reader r;
    int op, k;
    r.p = data;
    r.n = size;
    memset(&w, 0, sizeof w);
    fail_countdown = 0;
    for (op = 0; op < MAX_OPS && r.n > 0; op++) {
        uint8_t code = u8(&r);
        Slot *s = &w.slot[(code >> 7) & 1];
        if (code % 32 == 0) { op_instantiate(&w, &r); continue; }
        if (code % 32 == 31) { op_null_component(&r); continue; }
        if (s->c == NULL) continue;
        switch (code % 32) {
        case 1: fmi2FreeInstance(s->c); s->c = NULL; break;
        case 2: {
            uint8_t f = u8(&r);
            double tol = (f & 1) ? pick_value(&r, NULL) : 1e-6, start = (f & 2) ? pick_value(&r, NULL) : 0.0;
            double stop = (f & 4) ? pick_value(&r, NULL) : start + 0.01 * (1 + (f >> 4));
            fmi2Status st;
            begin(s, "fmi2SetupExperiment");
            st = fmi2SetupExperiment(s->c, (f & 8) ? fmi2True : fmi2False, tol, start, (f & 64) ? fmi2True : fmi2False,
                                     stop);
            end(s, st);
            if (st == fmi2OK) s->time = start;
            break;
        }
        case 3: begin(s, "fmi2EnterInitializationMode"); end(s, fmi2EnterInitializationMode(s->c)); break;
        case 4: begin(s, "fmi2ExitInitializationMode"); end(s, fmi2ExitInitializationMode(s->c)); break;
        case 5: begin(s, "fmi2Terminate"); end(s, fmi2Terminate(s->c)); break;
        case 6: {
            fmi2Status st;
            begin(s, "fmi2Reset");
            st = fmi2Reset(s->c);
            end(s, st);
            if (st != fmi2OK) abort(); /* reset is allowed in every state */
            s->errored = 0;
            s->time = 0.0;
            break;
        }
        case 7: case 8: op_set(&r, s, 0); break;
        case 9: op_set(&r, s, 1); break;
        case 10: case 11: op_get(&r, s, 0); break;
        case 12: op_get(&r, s, 1); break;
        case 13: op_bool_string(&r, s); break;
        case 14: case 15: case 16: case 17: op_do_step(&w, &r, s); break;
        case 18: case 19: case 20: case 21: op_state(&w, &r, s); break;
        case 22: case 23: op_deserialize(&w, &r, s); break;
        case 24: op_status(&r, s); break;
        case 25: op_misc(&r, s); break;
        case 26: { /* the standard start-up in one op */
            fmi2Status st;
            begin(s, "fmi2SetupExperiment");
            st = fmi2SetupExperiment(s->c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            end(s, st);
            if (st == fmi2OK) s->time = 0.0;
            begin(s, "fmi2EnterInitializationMode");
            end(s, fmi2EnterInitializationMode(s->c));
            begin(s, "fmi2ExitInitializationMode");
            end(s, fmi2ExitInitializationMode(s->c));
            break;
        }
        case 27: { /* a state of the other slot's instance (same model) */
            Slot *o = &w.slot[1 - ((code >> 7) & 1)];
            StateSlot *ss = &w.state[u8(&r) % N_STATES];
            fmi2Status st;
            if (o->c == NULL) break;
            begin(o, "fmi2GetFMUstate");
            st = fmi2GetFMUstate(o->c, &ss->s);
            end(o, st);
            if (st == fmi2OK) ss->time = o->time;
            break;
        }
        case 28: if (MODEL_HAS_ME) op_model_exchange(&r, s); else op_do_step(&w, &r, s); break;
        default: op_do_step(&w, &r, s); break;
        }
    }
    for (k = 0; k < N_STATES; k++) free_state(&w, k);
    for (k = 0; k < N_SLOTS; k++)
        if (w.slot[k].c != NULL) fmi2FreeInstance(w.slot[k].c);
    (void)MODEL_INTERNAL_START;
    return 0;
}
