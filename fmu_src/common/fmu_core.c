/* The FMI-version-independent core shared by fmu_glue.c (FMI 2.0) and fmu3_glue.c (FMI 3.0); see fmu_core.h. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define MODEL_VARS_DEFINE_TABLES
#include "fmu_core.h"

/* Array lengths as objects, so that loops over an empty array do not trip -Wtype-limits. */
static const size_t n_integer_values = N_INTEGER, n_internal_values = N_INTERNAL;

typedef char model_guid_fits_the_tag[sizeof MODEL_GUID <= TAG_GUID_LEN ? 1 : -1];

/* ------------------------------------------------------------------------------------------------ identity, logs */

void core_set_tag(Tag *tag, unsigned int magic) {
    tag->magic = magic;
    tag->model = MODEL_VARIABLES;
    memset(tag->guid, 0, sizeof tag->guid);
    memcpy(tag->guid, MODEL_GUID, sizeof MODEL_GUID - 1);
}

int core_tag_is_ours(const Tag *tag) {
    return tag->model == (const void *)MODEL_VARIABLES || strncmp(tag->guid, MODEL_GUID, sizeof tag->guid) == 0;
}

void core_format(char text[CORE_LOG_LEN], const char *fmt, va_list ap) {
    size_t i;
    vsnprintf(text, CORE_LOG_LEN, fmt, ap);
    for (i = 0; text[i] != '\0'; i++) {
        if (text[i] == '%') text[i] = '#';
    }
}

/* ------------------------------------------------------------------------------------------------ variables */

void core_reset(Core *core) {
    size_t k;
    memset(&core->s.data, 0, sizeof core->s.data);
    for (k = 0; k < N_VARIABLES; k++) {
        const VarInfo *var = &MODEL_VARIABLES[k];
        if (var->type == VT_REAL) core->s.data.real[var->index] = var->start;
        else core->s.data.integer[var->index] = (int)var->start;
    }
    for (k = 0; k < n_internal_values; k++) core->s.data.internal[k] = MODEL_INTERNAL_START[k];
    core->s.time = 0.0;
    core->s.stop_time = 0.0;
    core->s.stop_defined = 0;
    core->outputs_dirty = 1;
}

/* FMI 3.0's independent variable: the FMU time, read-only (its index is not used). */
static const VarInfo TIME_VARIABLE = {"time", MODEL_TIME_VR, VT_REAL, CAUS_INDEPENDENT, VAR_CONTINUOUS, 0u, 0.0, 0, 0,
                                      0.0, 0.0, 0, 0};

/* The variable a value reference addresses and, through count, how many consecutive table entries (and data slots)
 * it covers: always 1 in FMI 2.0; in FMI 3.0 the element count of an array variable, whose value reference is that
 * of its first element (the others are FMI 2.0 value references only). NULL for an unknown value reference. */
static const VarInfo *lookup(Addressing addr, unsigned int vr, size_t *count) {
    int k;
    *count = 0;
    if (addr == ADDR_FMI3 && vr == MODEL_TIME_VR) {
        *count = 1;
        return &TIME_VARIABLE;
    }
    if (vr > MODEL_MAX_VR || MODEL_VR_TO_VAR[vr] < 0) return NULL;
    k = MODEL_VR_TO_VAR[vr];
    *count = addr == ADDR_FMI2 ? 1u : MODEL_FMI3_COUNT[k];
    return *count > 0 ? &MODEL_VARIABLES[k] : NULL;
}

static const char *type_name(Addressing addr, VarType type) {
    if (addr == ADDR_FMI2) return type == VT_REAL ? "Real" : "Integer";
    return type == VT_REAL ? "Float64" : "Int32";
}

/* Checks that value lies within the variable's bounds. Returns 0 if it does, otherwise writes a message. */
static int check_bounds(const VarInfo *var, double value, char msg[CORE_MSG_LEN]) {
    if (var->has_min && (value < var->min || (var->min_exclusive && value == var->min))) {
        snprintf(msg, CORE_MSG_LEN, "%s = %.17g is out of range: must be %s %.17g", var->name, value,
                 var->min_exclusive ? ">" : ">=", var->min);
        return 1;
    }
    if (var->has_max && (value > var->max || (var->max_exclusive && value == var->max))) {
        snprintf(msg, CORE_MSG_LEN, "%s = %.17g is out of range: must be %s %.17g", var->name, value,
                 var->max_exclusive ? "<" : "<=", var->max);
        return 1;
    }
    return 0;
}

/* FMI rules for setting values: before and during initialization, parameters and inputs (initial exact);
 * in step mode, inputs and tunable parameters only. Outputs, calculated parameters and the independent variable
 * never. */
static int may_set(const Core *core, const VarInfo *var) {
    if (var->causality == CAUS_OUTPUT || var->causality == CAUS_CALCULATED_PARAMETER ||
        var->causality == CAUS_INDEPENDENT)
        return 0;
    if (var->causality == CAUS_LOCAL) return 0;
    if (core->s.mode == MODE_INSTANTIATED || core->s.mode == MODE_INIT) return 1;
    if (core->s.mode == MODE_CONTINUOUS) return var->causality == CAUS_INPUT; /* parameters in Event Mode only */
    return var->causality == CAUS_INPUT || var->variability == VAR_TUNABLE;
}

const char *core_mode_name(Addressing addr, Mode mode) {
    switch (mode) {
    case MODE_INSTANTIATED: return addr == ADDR_FMI2 ? "instantiated" : "Instantiated";
    case MODE_INIT: return addr == ADDR_FMI2 ? "initializationMode" : "Initialization Mode";
    case MODE_STEP_COMPLETE: return addr == ADDR_FMI2 ? "stepComplete" : "Step Mode";
    case MODE_STEP_FAILED: return "stepFailed";
    case MODE_TERMINATED: return addr == ADDR_FMI2 ? "terminated" : "Terminated";
    case MODE_ERROR: return "error";
    case MODE_EVENT: return addr == ADDR_FMI2 ? "eventMode" : "Event Mode";
    case MODE_CONTINUOUS: return addr == ADDR_FMI2 ? "continuousTimeMode" : "Continuous-Time Mode";
    }
    return "unknown";
}

/* Resolves vr[0..nvr) and checks that they address variables of the given type and exactly nvalues values. */
static int check_refs(Addressing addr, VarType type, const unsigned int vr[], size_t nvr, size_t nvalues,
                      char msg[CORE_MSG_LEN]) {
    size_t k, count, total = 0;
    for (k = 0; k < nvr; k++) {
        const VarInfo *var = lookup(addr, vr[k], &count);
        if (var == NULL) {
            snprintf(msg, CORE_MSG_LEN, "vr[%lu] = %u is not a value reference of %s", (unsigned long)k, vr[k],
                     MODEL_IDENTIFIER);
            return 1;
        }
        if (var->type != type) {
            snprintf(msg, CORE_MSG_LEN, "%s (vr %u) is a %s variable", var->name, vr[k], type_name(addr, var->type));
            return 1;
        }
        total += count;
    }
    if (total != nvalues) {
        snprintf(msg, CORE_MSG_LEN, "nValues = %lu, but the %lu value references address %lu values",
                 (unsigned long)nvalues, (unsigned long)nvr, (unsigned long)total);
        return 1;
    }
    return 0;
}

/* 1 if value is finite and within var's bounds: the test of check_bounds and the finiteness check of
 * check_settable without their messages, for the hot path */
static int in_range(const VarInfo *var, double value) {
    return isfinite(value) &&
           (!var->has_min || value > var->min || (value == var->min && !var->min_exclusive)) &&
           (!var->has_max || value < var->max || (value == var->max && !var->max_exclusive));
}

/* Checks one element of a set call: settable in this state, finite, within its bounds; the message names what is
 * wrong. */
static int check_settable(const Core *core, Addressing addr, const VarInfo *var, unsigned int vr, double value,
                          char msg[CORE_MSG_LEN]) {
    if (!may_set(core, var)) {
        snprintf(msg, CORE_MSG_LEN, "%s (vr %u) may not be set in state %s", var->name, vr,
                 core_mode_name(addr, core->s.mode));
        return 1;
    }
    if (!isfinite(value)) {
        snprintf(msg, CORE_MSG_LEN, "%s = %g is not finite", var->name, value);
        return 1;
    }
    return check_bounds(var, value, msg);
}

/* check_settable with its test inline and its messages written only when the test fails: the hot path */
static inline int settable(const Core *core, Addressing addr, const VarInfo *var, unsigned int vr, double value,
                           char msg[CORE_MSG_LEN]) {
    return may_set(core, var) && in_range(var, value) ? 0 : check_settable(core, addr, var, vr, value, msg);
}

/* The variable an FMI 2.0 value reference addresses (one value each), or NULL: the hot path of set and get. */
static const VarInfo *lookup_fmi2(unsigned int vr) {
    return vr <= MODEL_MAX_VR && MODEL_VR_TO_VAR[vr] >= 0 ? &MODEL_VARIABLES[MODEL_VR_TO_VAR[vr]] : NULL;
}

/* Writes the values of a set call that passed its checks; returns nonzero (with the model's message) if a tunable
 * parameter set in step mode fails the model's checks, in which case the call is undone. */
static int write_values(Core *core, Addressing addr, VarType type, const unsigned int vr[], size_t nvr,
                        const double real[], const int integer[], int parameters, char msg[CORE_MSG_LEN]) {
    size_t k, j, count, pos;
    ModelData before;
    parameters = parameters && (core->s.mode == MODE_STEP_COMPLETE || core->s.mode == MODE_EVENT);
    if (parameters) before = core->s.data;
    if (addr == ADDR_FMI2) { /* one value per reference (core_set has checked nvalues == nvr) */
        if (type == VT_REAL)
            for (k = 0; k < nvr; k++) core->s.data.real[lookup_fmi2(vr[k])->index] = real[k];
        else
            for (k = 0; k < nvr; k++) core->s.data.integer[lookup_fmi2(vr[k])->index] = integer[k];
    } else {
        for (k = 0, pos = 0; k < nvr; k++) {
            const VarInfo *first = lookup(addr, vr[k], &count);
            for (j = 0; j < count; j++, pos++) {
                if (type == VT_REAL) core->s.data.real[first[j].index] = real[pos];
                else core->s.data.integer[first[j].index] = integer[pos];
            }
        }
    }
    if (parameters && model_validate(&core->s.data, msg)) {
        core->s.data = before;
        return 1;
    }
    if (nvr > 0) core->outputs_dirty = 1;
    return 0;
}

/* Every element is resolved and checked before anything is written; a value count that does not match the
 * references is found before a value beyond nvalues would be read. On a bad reference check_refs names it. */
int core_set(Core *core, Addressing addr, VarType type, const unsigned int vr[], size_t nvr, const double real[],
             const int integer[], size_t nvalues, char msg[CORE_MSG_LEN]) {
    size_t k, j, count, pos;
    int parameters = 0;
    if (addr == ADDR_FMI2 && nvalues == nvr) { /* the hot path: one value per reference */
        for (k = 0; k < nvr; k++) {
            const VarInfo *var = lookup_fmi2(vr[k]);
            if (var == NULL || var->type != type) return check_refs(addr, type, vr, nvr, nvalues, msg);
            const double value = type == VT_REAL ? real[k] : (double)integer[k];
            if (settable(core, addr, var, vr[k], value, msg)) return 1;
            parameters |= var->causality == CAUS_PARAMETER;
        }
        return write_values(core, addr, type, vr, nvr, real, integer, parameters, msg);
    }
    for (k = 0, pos = 0; k < nvr; k++) {
        const VarInfo *first = lookup(addr, vr[k], &count);
        if (first == NULL || first->type != type || pos + count > nvalues)
            return check_refs(addr, type, vr, nvr, nvalues, msg);
        for (j = 0; j < count; j++, pos++) {
            const VarInfo *var = first + j;
            const double value = type == VT_REAL ? real[pos] : (double)integer[pos];
            if (settable(core, addr, var, vr[k], value, msg)) return 1;
            parameters |= var->causality == CAUS_PARAMETER;
        }
    }
    if (pos != nvalues) return check_refs(addr, type, vr, nvr, nvalues, msg);
    return write_values(core, addr, type, vr, nvr, real, integer, parameters, msg);
}

/* The first Real output that is NaN or infinite, or NULL. */
static const VarInfo *nonfinite_output(const Core *core) {
    size_t k;
    for (k = 0; k < N_REAL_OUTPUTS; k++) {
        const VarInfo *var = &MODEL_VARIABLES[MODEL_REAL_OUTPUTS[k]];
        if (!isfinite(core->s.data.real[var->index])) return var;
    }
    return NULL;
}

#define NONFINITE_FMT "output %s = %g is not finite (the inputs or parameters overflow the model)"

/* Brings the outputs up to date; returns nonzero with a message if one is not finite (an overflow the caller must
 * report). The check runs only when the outputs are recalculated. */
static int update_outputs(Core *core, const char *prefix, char msg[CORE_MSG_LEN]) {
    const VarInfo *bad;
    if (core->outputs_dirty) {
        if (core->s.mode == MODE_INIT || core->s.mode == MODE_INSTANTIATED) model_initialize(&core->s.data);
        model_calculate_outputs(&core->s.data);
        core->outputs_dirty = 0;
        core->nonfinite = nonfinite_output(core);
    }
    bad = core->nonfinite;
    if (bad == NULL) return 0;
    snprintf(msg, CORE_MSG_LEN, "%s" NONFINITE_FMT, prefix, bad->name, core->s.data.real[bad->index]);
    return 1;
}

int core_get(Core *core, Addressing addr, VarType type, const unsigned int vr[], size_t nvr, double real[],
             int integer[], size_t nvalues, char msg[CORE_MSG_LEN]) {
    size_t k, j, count, pos;
    if (addr == ADDR_FMI2 && nvalues == nvr) { /* the hot path: one value per reference */
        for (k = 0; k < nvr; k++) {
            const VarInfo *var = lookup_fmi2(vr[k]);
            if (var == NULL || var->type != type) return check_refs(addr, type, vr, nvr, nvalues, msg);
        }
        if (update_outputs(core, "", msg)) return 1;
        if (type == VT_REAL)
            for (k = 0; k < nvr; k++) real[k] = core->s.data.real[lookup_fmi2(vr[k])->index];
        else
            for (k = 0; k < nvr; k++) integer[k] = core->s.data.integer[lookup_fmi2(vr[k])->index];
        return 0;
    }
    if (check_refs(addr, type, vr, nvr, nvalues, msg)) return 1;
    if (update_outputs(core, "", msg)) return 1;
    for (k = 0, pos = 0; k < nvr; k++) {
        const VarInfo *first = lookup(addr, vr[k], &count);
        for (j = 0; j < count; j++, pos++) {
            if (first == &TIME_VARIABLE) real[pos] = core->s.time;
            else if (type == VT_REAL) real[pos] = core->s.data.real[first[j].index];
            else integer[pos] = core->s.data.integer[first[j].index];
        }
    }
    return 0;
}

int core_is_real_output(Addressing addr, unsigned int vr, size_t *count) {
    const VarInfo *var = lookup(addr, vr, count);
    return var != NULL && var->type == VT_REAL && var->causality == CAUS_OUTPUT;
}

/* ------------------------------------------------------------------------------------------------ running */

int core_exit_initialization(Core *core, char msg[CORE_MSG_LEN]) {
    model_initialize(&core->s.data); /* states from the final parameters, then every check on both */
    if (model_validate(&core->s.data, msg)) return 1;
    model_calculate_outputs(&core->s.data);
    core->outputs_dirty = 0;
    core->nonfinite = nonfinite_output(core);
    return update_outputs(core, "initial ", msg);
}

int core_do_step(Core *core, double t, double h, char msg[CORE_MSG_LEN]) {
    double time_tol;
    char prefix[48], inner[MODEL_MSG_LEN];
    size_t k;
    if (!(isfinite(h) && h > 0)) {
        snprintf(msg, CORE_MSG_LEN, "communicationStepSize = %g must be finite and > 0", h);
        return 1;
    }
    time_tol = 1e-9 * fmax(1.0, fabs(core->s.time));
    if (!isfinite(t) || fabs(t - core->s.time) > time_tol) {
        snprintf(msg, CORE_MSG_LEN, "currentCommunicationPoint = %.17g does not match the FMU time %.17g", t,
                 core->s.time);
        return 1;
    }
    if (!isfinite(t + h)) {
        snprintf(msg, CORE_MSG_LEN, "t + h = %g is not finite", t + h);
        return 1;
    }
    if (!(t + h > t)) {
        snprintf(msg, CORE_MSG_LEN, "communicationStepSize = %g is below the time resolution at t = %.17g", h, t);
        return 1;
    }
    if (core->s.stop_defined && t + h > core->s.stop_time + 1e-9 * fmax(1.0, fabs(core->s.stop_time))) {
        snprintf(msg, CORE_MSG_LEN, "t + h = %.17g is beyond stopTime = %.17g", t + h, core->s.stop_time);
        return 1;
    }
    /* the time prefix is formatted only when there is a message: %.17g costs more than the whole law */
    if (update_outputs(core, "", msg)) {
        snprintf(prefix, sizeof prefix, "at t = %.17g: ", t);
        return update_outputs(core, prefix, msg);
    }
    if (model_do_step(&core->s.data, t, h, inner)) {
        snprintf(prefix, sizeof prefix, "at t = %.17g: ", t);
        snprintf(msg, CORE_MSG_LEN, "%s%s", prefix, inner);
        return 1;
    }
    for (k = 0; k < n_internal_values; k++)
        if (!isfinite(core->s.data.internal[k])) {
            snprintf(msg, CORE_MSG_LEN, "at t = %.17g: internal state %lu = %g is not finite", t, (unsigned long)k,
                     core->s.data.internal[k]);
            return 1;
        }
    core->s.time = t + h;
    core->outputs_dirty = 1;
    return 0;
}

/* ------------------------------------------------------------------------------------------------ Model Exchange */

static const size_t n_states = N_CONTINUOUS_STATES, n_indicators = N_EVENT_INDICATORS;

/* Checks the length n of a state vector (or of the event indicators, with indicators set). */
static int check_length(size_t n, int indicators, char msg[CORE_MSG_LEN]) {
    const size_t expected = indicators ? n_indicators : n_states;
    if (n == expected) return 0;
    snprintf(msg, CORE_MSG_LEN, "%s = %lu, but %s has %lu %s", indicators ? "nEventIndicators" : "nContinuousStates",
             (unsigned long)n, MODEL_IDENTIFIER, (unsigned long)expected,
             indicators ? "event indicators" : "continuous states");
    return 1;
}

int core_set_time(Core *core, double time, char msg[CORE_MSG_LEN]) {
    if (!isfinite(time)) {
        snprintf(msg, CORE_MSG_LEN, "time = %g is not finite", time);
        return 1;
    }
    core->s.time = time;
    core->outputs_dirty = 1;
    return 0;
}

int core_set_states(Core *core, const double x[], size_t n, char msg[CORE_MSG_LEN]) {
    size_t k;
    if (check_length(n, 0, msg)) return 1;
    for (k = 0; k < n_states; k++)
        if (!isfinite(x[k])) {
            snprintf(msg, CORE_MSG_LEN, "x[%lu] = %g is not finite", (unsigned long)k, x[k]);
            return 1;
        }
    for (k = 0; k < n_states; k++) core->s.data.real[MODEL_STATE_INDEX[k]] = x[k];
    core->outputs_dirty = 1;
    return 0;
}

int core_get_states(Core *core, double x[], size_t n, char msg[CORE_MSG_LEN]) {
    size_t k;
    if (check_length(n, 0, msg)) return 1;
    if (update_outputs(core, "", msg)) return 1;
    for (k = 0; k < n_states; k++) x[k] = core->s.data.real[MODEL_STATE_INDEX[k]];
    return 0;
}

int core_get_derivatives(Core *core, double dx[], size_t n, char msg[CORE_MSG_LEN]) {
    size_t k;
    if (check_length(n, 0, msg)) return 1;
    if (update_outputs(core, "", msg)) return 1;
#if N_CONTINUOUS_STATES > 0
    model_derivatives(&core->s.data, dx);
#endif
    for (k = 0; k < n_states; k++)
        if (!isfinite(dx[k])) {
            snprintf(msg, CORE_MSG_LEN, "the derivative of the state %lu is %g (the states or inputs overflow the "
                     "model)", (unsigned long)k, dx[k]);
            return 1;
        }
    return 0;
}

int core_get_event_indicators(Core *core, double z[], size_t n, char msg[CORE_MSG_LEN]) {
    size_t k;
    if (check_length(n, 1, msg)) return 1;
    if (update_outputs(core, "", msg)) return 1;
    for (k = 0; k < n_indicators; k++) z[k] = core->s.data.real[MODEL_EVENT_INDICATOR_INDEX[k]];
    return 0;
}

int core_get_nominals(double nominals[], size_t n, char msg[CORE_MSG_LEN]) {
    size_t k;
    if (check_length(n, 0, msg)) return 1;
    for (k = 0; k < n_states; k++) nominals[k] = MODEL_STATE_NOMINAL[k];
    return 0;
}

int core_event_update(Core *core, int *states_changed, char msg[CORE_MSG_LEN]) {
    *states_changed = 0;
#if N_CONTINUOUS_STATES > 0
    model_event_update(&core->s.data, states_changed);
#endif
    core->outputs_dirty = 1;
    return update_outputs(core, "after the event update: ", msg);
}

int core_check_model_exchange(const Core *core, char msg[CORE_MSG_LEN]) {
#if N_CONTINUOUS_STATES > 0
    char inner[MODEL_MSG_LEN];
    if (model_check_model_exchange(&core->s.data, inner)) {
        snprintf(msg, CORE_MSG_LEN, "%s", inner);
        return 1;
    }
#else
    (void)core;
    (void)msg;
#endif
    return 0;
}

int core_check_snapshot_kind(const Core *core, const void *p, char msg[CORE_MSG_LEN]) {
    const Mode mode = ((const Snapshot *)p)->s.mode;
    const int me_mode = mode == MODE_EVENT || mode == MODE_CONTINUOUS;
    const int cs_mode = mode == MODE_STEP_COMPLETE || mode == MODE_STEP_FAILED;
    if ((core->model_exchange && cs_mode) || (!core->model_exchange && me_mode)) {
        snprintf(msg, CORE_MSG_LEN, "was taken in state %s of a %s instance, and this is a %s instance",
                 core_mode_name(ADDR_FMI2, mode), me_mode ? "Model Exchange" : "Co-Simulation",
                 core->model_exchange ? "Model Exchange" : "Co-Simulation");
        return 1;
    }
    return 0;
}

/* ------------------------------------------------------------------------------------------------ FMU states */

int core_check_snapshot(const void *p, char msg[CORE_MSG_LEN]) {
    const Tag *tag = (const Tag *)p;
    if (tag->magic != SNAPSHOT_MAGIC) {
        snprintf(msg, CORE_MSG_LEN, "is not an FMU state of %s", MODEL_IDENTIFIER);
        return 1;
    }
    if (!core_tag_is_ours(tag)) {
        snprintf(msg, CORE_MSG_LEN, "is an FMU state of another FMU (GUID %.40s), not of %s", tag->guid,
                 MODEL_IDENTIFIER);
        return 1;
    }
    return 0;
}

void core_take_snapshot(const Core *core, Snapshot *snap) {
    core_set_tag(&snap->tag, SNAPSHOT_MAGIC);
    snap->s = core->s;
}

void core_restore_snapshot(Core *core, const Snapshot *snap) {
    core->s = snap->s;
    core->outputs_dirty = 1;
}

/* Serialized layout, little-endian, version 1 (the same for every platform and for both FMI versions):
 *   0  char[8]   "FMUSTATE"
 *   8  u32       format version
 *  12  u32       total size in bytes (including the checksum)
 *  16  char[40]  GUID of the model description, NUL-padded
 *  56  u32 x 4   N_REAL, N_INTEGER, N_INTERNAL, FMI mode
 *  72  f64 x 2   time, stop time
 *  88  u32 x 2   stop-time-defined flag, reserved (0)
 *  96  f64[N_REAL], i32[N_INTEGER], f64[N_INTERNAL]
 * end-4 u32     CRC-32 (IEEE 802.3) of all preceding bytes */
#define SER_VERSION 1u
#define SER_GUID_LEN 40u
#define SER_HEADER_SIZE 96u
#define SER_SIZE (SER_HEADER_SIZE + 8u * N_REAL + 4u * N_INTEGER + 8u * N_INTERNAL + 4u)

size_t core_serialized_size(void) { return SER_SIZE; }

static void put_u32(unsigned char *p, uint32_t v) {
    int k;
    for (k = 0; k < 4; k++) p[k] = (unsigned char)(v >> (8 * k));
}

static uint32_t get_u32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void put_f64(unsigned char *p, double v) {
    uint64_t bits;
    int k;
    memcpy(&bits, &v, sizeof bits);
    for (k = 0; k < 8; k++) p[k] = (unsigned char)(bits >> (8 * k));
}

static double get_f64(const unsigned char *p) {
    uint64_t bits = 0;
    double v;
    int k;
    for (k = 7; k >= 0; k--) bits = bits << 8 | p[k];
    memcpy(&v, &bits, sizeof v);
    return v;
}

static uint32_t crc32_ieee(const unsigned char *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFu;
    size_t k;
    int bit;
    for (k = 0; k < n; k++) {
        crc ^= p[k];
        for (bit = 0; bit < 8; bit++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

void core_encode(const Snapshot *snap, unsigned char *buf) {
    size_t k, off = SER_HEADER_SIZE;
    const CoreState *s = &snap->s;
    memset(buf, 0, SER_SIZE);
    memcpy(buf, "FMUSTATE", 8);
    put_u32(buf + 8, SER_VERSION);
    put_u32(buf + 12, (uint32_t)SER_SIZE);
    memcpy(buf + 16, MODEL_GUID, strlen(MODEL_GUID) < SER_GUID_LEN ? strlen(MODEL_GUID) : SER_GUID_LEN);
    put_u32(buf + 56, N_REAL);
    put_u32(buf + 60, N_INTEGER);
    put_u32(buf + 64, N_INTERNAL);
    put_u32(buf + 68, (uint32_t)s->mode);
    put_f64(buf + 72, s->time);
    put_f64(buf + 80, s->stop_time);
    put_u32(buf + 88, (uint32_t)s->stop_defined);
    for (k = 0; k < N_REAL; k++, off += 8) put_f64(buf + off, s->data.real[k]);
    for (k = 0; k < n_integer_values; k++, off += 4) put_u32(buf + off, (uint32_t)s->data.integer[k]);
    for (k = 0; k < n_internal_values; k++, off += 8) put_f64(buf + off, s->data.internal[k]);
    put_u32(buf + off, crc32_ieee(buf, off));
}

int core_decode(const unsigned char *buf, size_t size, Snapshot *snap, char msg[CORE_MSG_LEN]) {
    unsigned char guid[SER_GUID_LEN];
    size_t k, off = SER_HEADER_SIZE;
    uint32_t mode;
    CoreState *s = &snap->s;
    if (size != SER_SIZE) {
        snprintf(msg, CORE_MSG_LEN, "size = %lu, expected %lu bytes", (unsigned long)size, (unsigned long)SER_SIZE);
        return 1;
    }
    if (memcmp(buf, "FMUSTATE", 8) != 0) { snprintf(msg, CORE_MSG_LEN, "not a serialized FMU state (bad magic)"); return 1; }
    if (get_u32(buf + 8) != SER_VERSION) {
        snprintf(msg, CORE_MSG_LEN, "format version %lu is not %u", (unsigned long)get_u32(buf + 8), SER_VERSION);
        return 1;
    }
    if (get_u32(buf + 12) != SER_SIZE) { snprintf(msg, CORE_MSG_LEN, "size field does not match the buffer size"); return 1; }
    if (get_u32(buf + SER_SIZE - 4) != crc32_ieee(buf, SER_SIZE - 4)) { snprintf(msg, CORE_MSG_LEN, "checksum mismatch (corrupted state)"); return 1; }
    memset(guid, 0, sizeof guid); /* the whole field, padding included, so that an accepted buffer is canonical */
    memcpy(guid, MODEL_GUID, sizeof MODEL_GUID - 1);
    if (memcmp(guid, buf + 16, SER_GUID_LEN) != 0) {
        snprintf(msg, CORE_MSG_LEN, "state belongs to another FMU (GUID mismatch)");
        return 1;
    }
    if (get_u32(buf + 56) != N_REAL || get_u32(buf + 60) != N_INTEGER || get_u32(buf + 64) != N_INTERNAL) {
        snprintf(msg, CORE_MSG_LEN, "variable counts do not match this FMU");
        return 1;
    }
    mode = get_u32(buf + 68);
    if (!(mode == MODE_INSTANTIATED || mode == MODE_INIT || mode == MODE_STEP_COMPLETE || mode == MODE_STEP_FAILED ||
          mode == MODE_TERMINATED || (MODEL_HAS_ME && (mode == MODE_EVENT || mode == MODE_CONTINUOUS)))) {
        snprintf(msg, CORE_MSG_LEN, "invalid FMI state %lu", (unsigned long)mode);
        return 1;
    }
    core_set_tag(&snap->tag, SNAPSHOT_MAGIC);
    s->mode = (Mode)mode;
    s->time = get_f64(buf + 72);
    s->stop_time = get_f64(buf + 80);
    if (get_u32(buf + 88) > 1u || get_u32(buf + 92) != 0u) {
        snprintf(msg, CORE_MSG_LEN, "invalid stop-time flag %lu or reserved field %lu", (unsigned long)get_u32(buf + 88),
                 (unsigned long)get_u32(buf + 92));
        return 1;
    }
    s->stop_defined = (int)get_u32(buf + 88);
    if (!isfinite(s->time) || !isfinite(s->stop_time)) {
        snprintf(msg, CORE_MSG_LEN, "invalid time fields");
        return 1;
    }
    for (k = 0; k < N_REAL; k++, off += 8) s->data.real[k] = get_f64(buf + off);
    for (k = 0; k < n_integer_values; k++, off += 4) s->data.integer[k] = (int)get_u32(buf + off);
    for (k = 0; k < n_internal_values; k++, off += 8) {
        s->data.internal[k] = get_f64(buf + off);
        if (!isfinite(s->data.internal[k])) { snprintf(msg, CORE_MSG_LEN, "internal state %lu is not finite", (unsigned long)k); return 1; }
    }
    for (k = 0; k < N_VARIABLES; k++) {
        const VarInfo *var = &MODEL_VARIABLES[k];
        double value = var->type == VT_REAL ? s->data.real[var->index] : (double)s->data.integer[var->index];
        if (!isfinite(value)) { snprintf(msg, CORE_MSG_LEN, "%s is not finite", var->name); return 1; }
        if (var->causality != CAUS_OUTPUT && check_bounds(var, value, msg)) return 1;
    }
    if (mode != MODE_INSTANTIATED && mode != MODE_INIT && model_validate(&s->data, msg)) return 1;
    return 0;
}
