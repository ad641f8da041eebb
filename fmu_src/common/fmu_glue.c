/* Shared FMI 2.0 API layer for every model of this project: Co-Simulation, and Model Exchange for a model that
 * declares it (MODEL_HAS_ME: its continuous states, derivatives and event indicators from model.toml).
 *
 * This file owns the FMI 2.0 side of everything that is not physics: the entry points, their argument checks, the
 * state machine and logging. Value references, bounds, initialization, stepping and FMU states are the
 * version-independent core (fmu_core.c, shared with the FMI 3.0 glue fmu3_glue.c); the model (model.c) only
 * supplies the hooks declared in fmu_glue.h. No global mutable state: everything lives in the instance.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "fmu_core.h"

#define INSTANCE_MAGIC 0x464d5532u /* "FMU2": an Instance of this glue's layout (any model) */

typedef struct {
    Tag tag;                  /* the members up to logging_on are the same for every model */
    fmi2CallbackFunctions cb; /* the host's callbacks; never serialized */
    char *name;
    int logging_on;
    Core core;
} Instance;

/* ------------------------------------------------------------------------------------------------ logging */

static void vlog_message(const Instance *inst, fmi2Status status, const char *category, const char *fmt, va_list ap) {
    char text[CORE_LOG_LEN];
    if (inst == NULL || inst->cb.logger == NULL) return;
    if (status == fmi2OK && !inst->logging_on) return;
    core_format(text, fmt, ap);
    inst->cb.logger(inst->cb.componentEnvironment, inst->name, status, category, text);
}

static void log_info(const Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2OK, "logAll", fmt, ap);
    va_end(ap);
}

/* Logs an error, puts the instance into the error state, and returns fmi2Error. */
static fmi2Status fail(Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
    inst->core.s.mode = MODE_ERROR;
    return fmi2Error;
}

/* Logs a discard (an unsupported request that leaves the instance usable). */
static fmi2Status discard(Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi2Discard, "logStatusWarning", fmt, ap);
    va_end(ap);
    return fmi2Discard;
}

/* Logs an error through an instance of another model without touching it (its callbacks are at the same place). */
static void log_foreign(const Instance *other, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(other, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}


/* Returns the instance if c is one of ours and its mode is in allowed; otherwise NULL (after logging an illegal call
 * sequence and entering the error state, when c is a valid instance). */
static Instance *enter(fmi2Component c, const char *fn, int allowed) {
    Instance *inst = (Instance *)c;
    if (inst == NULL || inst->tag.magic != INSTANCE_MAGIC) return NULL;
    if (!core_tag_is_ours(&inst->tag)) {
        log_foreign(inst, "%s: the component is an instance of another FMU (GUID %.40s), not of %s %s", fn,
                    inst->tag.guid, MODEL_IDENTIFIER, MODEL_GUID);
        return NULL;
    }
    if (!(inst->core.s.mode & allowed)) {
        fail(inst, "%s: illegal call sequence: not allowed in state %s", fn,
             core_mode_name(ADDR_FMI2, inst->core.s.mode));
        return NULL;
    }
    return inst;
}

#define ENTER(fn, allowed)                        \
    Instance *inst = enter(c, #fn, (allowed));    \
    if (inst == NULL) return fmi2Error

#define REQUIRE_NONNULL(fn, ptr)                                         \
    if ((ptr) == NULL) return fail(inst, "%s: argument %s is NULL", #fn, #ptr)

/* Checks that p (the argument named arg) is an FMU state of this model. */
static fmi2Status check_snapshot(Instance *inst, const char *fn, const char *arg, const void *p) {
    char msg[CORE_MSG_LEN];
    if (core_check_snapshot(p, msg)) return fail(inst, "%s: %s %s", fn, arg, msg);
    return fmi2OK;
}

#define REQUIRE_SNAPSHOT(fn, arg, ptr)                                         \
    if (check_snapshot(inst, #fn, arg, (ptr)) != fmi2OK) return fmi2Error

#define REQUIRE_ARRAY(fn, n, ptr)                                                        \
    if ((n) > 0 && (ptr) == NULL) return fail(inst, "%s: argument %s is NULL with n = %lu", #fn, #ptr, (unsigned long)(n))

/* A Model Exchange function called on a Co-Simulation instance, or the reverse. */
#define REQUIRE_ME(fn)                                                                                      \
    if (!inst->core.model_exchange)                                                                         \
    return fail(inst, "%s: a Model Exchange function, but the instance was instantiated for Co-Simulation", #fn)
#define REQUIRE_CS(fn)                                                                                      \
    if (inst->core.model_exchange)                                                                          \
    return fail(inst, "%s: a Co-Simulation function, but the instance was instantiated for Model Exchange", #fn)

/* ------------------------------------------------------------------------------------------------ variables */

static fmi2Status set_values(Instance *inst, const char *fn, VarType type, const fmi2ValueReference vr[], size_t nvr,
                             const fmi2Real real_value[], const fmi2Integer int_value[]) {
    char msg[CORE_MSG_LEN];
    if (core_set(&inst->core, ADDR_FMI2, type, vr, nvr, real_value, int_value, nvr, msg))
        return fail(inst, "%s: %s", fn, msg);
    return fmi2OK;
}

static fmi2Status get_values(Instance *inst, const char *fn, VarType type, const fmi2ValueReference vr[], size_t nvr,
                             fmi2Real real_value[], fmi2Integer int_value[]) {
    char msg[CORE_MSG_LEN];
    if (core_get(&inst->core, ADDR_FMI2, type, vr, nvr, real_value, int_value, nvr, msg))
        return fail(inst, "%s: %s", fn, msg);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ lifecycle */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance probe, *inst;
    size_t name_len;
    (void)fmuResourceLocation; /* this FMU has no resources */
    (void)visible;
    if (functions == NULL) return NULL;
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    probe.name = (char *)(instanceName != NULL ? instanceName : "?");
    if (instanceName == NULL) {
        fail(&probe, "fmi2Instantiate: argument instanceName is NULL");
        return NULL;
    }
    if (functions->allocateMemory == NULL || functions->freeMemory == NULL) {
        fail(&probe, "fmi2Instantiate: callback functions allocateMemory and freeMemory must not be NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation && !(MODEL_HAS_ME && fmuType == fmi2ModelExchange)) {
        fail(&probe, "fmi2Instantiate: fmuType = %d is not supported: %s is %s", (int)fmuType, MODEL_IDENTIFIER,
             MODEL_HAS_ME ? "a Co-Simulation and Model Exchange FMU" : "a Co-Simulation FMU only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fail(&probe, "fmi2Instantiate: fmuGUID %s does not match %s", fmuGUID != NULL ? fmuGUID : "(NULL)", MODEL_GUID);
        return NULL;
    }
    inst = (Instance *)functions->allocateMemory(1, sizeof(Instance));
    name_len = strlen(instanceName);
    if (inst == NULL) {
        fail(&probe, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(inst, 0, sizeof *inst);
    inst->name = (char *)functions->allocateMemory(name_len + 1, 1);
    if (inst->name == NULL) {
        functions->freeMemory(inst);
        fail(&probe, "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(inst->name, instanceName, name_len + 1);
    core_set_tag(&inst->tag, INSTANCE_MAGIC);
    inst->cb = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->core.s.mode = MODE_INSTANTIATED;
    inst->core.model_exchange = fmuType == fmi2ModelExchange;
    core_reset(&inst->core);
    log_info(inst, "fmi2Instantiate: %s instantiated", MODEL_IDENTIFIER);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *inst = enter(c, "fmi2FreeInstance", MODES_ALL);
    fmi2CallbackFreeMemory free_memory;
    if (inst == NULL) return; /* NULL, not an instance, or another FMU's instance (logged): never freed here */
    free_memory = inst->cb.freeMemory;
    inst->tag.magic = 0;
    free_memory(inst->name);
    free_memory(inst);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    static const char *const known[] = {"logStatusWarning", "logStatusError", "logAll"};
    size_t k, j;
    ENTER(fmi2SetDebugLogging, MODES_ALL);
    REQUIRE_ARRAY(fmi2SetDebugLogging, nCategories, categories);
    for (k = 0; k < nCategories; k++) {
        int found = 0;
        if (categories[k] == NULL) return fail(inst, "fmi2SetDebugLogging: categories[%lu] is NULL", (unsigned long)k);
        for (j = 0; j < sizeof known / sizeof known[0]; j++) found |= strcmp(categories[k], known[j]) == 0;
        if (!found) return fail(inst, "fmi2SetDebugLogging: unknown log category \"%.64s\"", categories[k]);
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER(fmi2SetupExperiment, MODE_INSTANTIATED);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return fail(inst, "fmi2SetupExperiment: tolerance = %g must be finite and > 0", tolerance);
    if (!isfinite(startTime)) return fail(inst, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(inst, "fmi2SetupExperiment: stopTime = %g must be finite and >= startTime = %g", stopTime,
                    startTime);
    inst->core.s.time = startTime;
    inst->core.s.stop_defined = stopTimeDefined ? 1 : 0;
    inst->core.s.stop_time = stopTimeDefined ? stopTime : 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER(fmi2EnterInitializationMode, MODE_INSTANTIATED);
    inst->core.s.mode = MODE_INIT;
    inst->core.outputs_dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2ExitInitializationMode, MODE_INIT);
    if (inst->core.model_exchange && core_check_model_exchange(&inst->core, msg))
        return fail(inst, "fmi2ExitInitializationMode: %s", msg);
    if (core_exit_initialization(&inst->core, msg)) return fail(inst, "fmi2ExitInitializationMode: %s", msg);
    inst->core.s.mode = inst->core.model_exchange ? MODE_EVENT : MODE_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER(fmi2Terminate, MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_EVENT | MODE_CONTINUOUS);
    inst->core.s.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER(fmi2Reset, MODES_ALL);
    core_reset(&inst->core);
    inst->core.s.mode = MODE_INSTANTIATED;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ENTER(fmi2GetReal, MODES_GET);
    REQUIRE_ARRAY(fmi2GetReal, nvr, vr);
    REQUIRE_ARRAY(fmi2GetReal, nvr, value);
    return get_values(inst, "fmi2GetReal", VT_REAL, vr, nvr, value, NULL);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ENTER(fmi2GetInteger, MODES_GET);
    REQUIRE_ARRAY(fmi2GetInteger, nvr, vr);
    REQUIRE_ARRAY(fmi2GetInteger, nvr, value);
    return get_values(inst, "fmi2GetInteger", VT_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ENTER(fmi2GetBoolean, MODES_GET);
    REQUIRE_ARRAY(fmi2GetBoolean, nvr, vr);
    REQUIRE_ARRAY(fmi2GetBoolean, nvr, value);
    if (nvr > 0) return fail(inst, "fmi2GetBoolean: vr[0] = %u: %s has no Boolean variables", vr[0], MODEL_IDENTIFIER);
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER(fmi2GetString, MODES_GET);
    REQUIRE_ARRAY(fmi2GetString, nvr, vr);
    REQUIRE_ARRAY(fmi2GetString, nvr, value);
    if (nvr > 0) return fail(inst, "fmi2GetString: vr[0] = %u: %s has no String variables", vr[0], MODEL_IDENTIFIER);
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ENTER(fmi2SetReal, MODES_SET);
    REQUIRE_ARRAY(fmi2SetReal, nvr, vr);
    REQUIRE_ARRAY(fmi2SetReal, nvr, value);
    return set_values(inst, "fmi2SetReal", VT_REAL, vr, nvr, value, NULL);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    ENTER(fmi2SetInteger, MODES_SET);
    REQUIRE_ARRAY(fmi2SetInteger, nvr, vr);
    REQUIRE_ARRAY(fmi2SetInteger, nvr, value);
    return set_values(inst, "fmi2SetInteger", VT_INTEGER, vr, nvr, NULL, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ENTER(fmi2SetBoolean, MODES_SET);
    REQUIRE_ARRAY(fmi2SetBoolean, nvr, vr);
    REQUIRE_ARRAY(fmi2SetBoolean, nvr, value);
    if (nvr > 0) return fail(inst, "fmi2SetBoolean: vr[0] = %u: %s has no Boolean variables", vr[0], MODEL_IDENTIFIER);
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER(fmi2SetString, MODES_SET);
    REQUIRE_ARRAY(fmi2SetString, nvr, vr);
    REQUIRE_ARRAY(fmi2SetString, nvr, value);
    if (nvr > 0) return fail(inst, "fmi2SetString: vr[0] = %u: %s has no String variables", vr[0], MODEL_IDENTIFIER);
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    ENTER(fmi2GetFMUstate, MODES_HEALTHY);
    REQUIRE_NONNULL(fmi2GetFMUstate, FMUstate);
    snap = (Snapshot *)*FMUstate;
    if (snap == NULL) {
        snap = (Snapshot *)inst->cb.allocateMemory(1, sizeof(Snapshot));
        if (snap == NULL) return fail(inst, "fmi2GetFMUstate: out of memory");
    } else {
        REQUIRE_SNAPSHOT(fmi2GetFMUstate, "*FMUstate", snap);
    }
    core_take_snapshot(&inst->core, snap);
    *FMUstate = snap;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const Snapshot *snap = (const Snapshot *)FMUstate;
    ENTER(fmi2SetFMUstate, MODES_ALL);
    REQUIRE_NONNULL(fmi2SetFMUstate, FMUstate);
    REQUIRE_SNAPSHOT(fmi2SetFMUstate, "FMUstate", snap);
    {
        char msg[CORE_MSG_LEN];
        if (core_check_snapshot_kind(&inst->core, snap, msg)) return fail(inst, "fmi2SetFMUstate: FMUstate %s", msg);
    }
    core_restore_snapshot(&inst->core, snap);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    Snapshot *snap;
    ENTER(fmi2FreeFMUstate, MODES_ALL);
    REQUIRE_NONNULL(fmi2FreeFMUstate, FMUstate);
    snap = (Snapshot *)*FMUstate;
    if (snap == NULL) return fmi2OK;
    REQUIRE_SNAPSHOT(fmi2FreeFMUstate, "*FMUstate", snap);
    snap->tag.magic = 0;
    inst->cb.freeMemory(snap);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER(fmi2SerializedFMUstateSize, MODES_ALL);
    REQUIRE_NONNULL(fmi2SerializedFMUstateSize, FMUstate);
    REQUIRE_NONNULL(fmi2SerializedFMUstateSize, size);
    REQUIRE_SNAPSHOT(fmi2SerializedFMUstateSize, "FMUstate", FMUstate);
    *size = core_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER(fmi2SerializeFMUstate, MODES_ALL);
    REQUIRE_NONNULL(fmi2SerializeFMUstate, FMUstate);
    REQUIRE_NONNULL(fmi2SerializeFMUstate, serializedState);
    REQUIRE_SNAPSHOT(fmi2SerializeFMUstate, "FMUstate", FMUstate);
    if (size < core_serialized_size())
        return fail(inst, "fmi2SerializeFMUstate: size = %lu is smaller than the %lu bytes needed", (unsigned long)size,
                    (unsigned long)core_serialized_size());
    core_encode((const Snapshot *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    Snapshot decoded, *snap;
    char msg[CORE_MSG_LEN];
    ENTER(fmi2DeSerializeFMUstate, MODES_ALL);
    REQUIRE_NONNULL(fmi2DeSerializeFMUstate, serializedState);
    REQUIRE_NONNULL(fmi2DeSerializeFMUstate, FMUstate);
    memset(&decoded, 0, sizeof decoded);
    if (core_decode((const unsigned char *)serializedState, size, &decoded, msg))
        return fail(inst, "fmi2DeSerializeFMUstate: rejected: %s", msg);
    snap = (Snapshot *)*FMUstate;
    if (snap == NULL) {
        snap = (Snapshot *)inst->cb.allocateMemory(1, sizeof(Snapshot));
        if (snap == NULL) return fail(inst, "fmi2DeSerializeFMUstate: out of memory");
    } else {
        REQUIRE_SNAPSHOT(fmi2DeSerializeFMUstate, "*FMUstate", snap);
    }
    *snap = decoded;
    *FMUstate = snap;
    return fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2DoStep, MODE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize, msg))
        return fail(inst, "fmi2DoStep: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER(fmi2CancelStep, 0);
    return fmi2Error; /* unreachable: no asynchronous step is ever in progress */
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ENTER(fmi2SetRealInputDerivatives, MODE_INSTANTIATED | MODE_INIT | MODE_STEP_COMPLETE);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs = false), nvr = %lu",
                (unsigned long)nvr);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ENTER(fmi2GetRealOutputDerivatives, MODE_STEP_COMPLETE | MODE_STEP_FAILED | MODE_TERMINATED | MODE_ERROR);
    (void)vr; (void)order; (void)value;
    if (nvr == 0) return fmi2OK;
    return fail(inst, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder = 0), nvr = %lu",
                (unsigned long)nvr);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER(fmi2GetDirectionalDerivative, MODES_GET);
    (void)vUnknown_ref; (void)vKnown_ref; (void)dvKnown; (void)dvUnknown;
    return fail(inst, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative = false), "
                      "nUnknown = %lu, nKnown = %lu", (unsigned long)nUnknown, (unsigned long)nKnown);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ENTER(fmi2GetStatus, MODES_STATUS);
    REQUIRE_CS(fmi2GetStatus);
    REQUIRE_NONNULL(fmi2GetStatus, value);
    if (s != fmi2DoStepStatus) return discard(inst, "fmi2GetStatus: status kind %d is not provided", (int)s);
    *value = fmi2OK; /* steps are synchronous: the last one has completed */
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ENTER(fmi2GetRealStatus, MODES_STATUS);
    REQUIRE_CS(fmi2GetRealStatus);
    REQUIRE_NONNULL(fmi2GetRealStatus, value);
    if (s != fmi2LastSuccessfulTime) return discard(inst, "fmi2GetRealStatus: status kind %d is not provided", (int)s);
    *value = inst->core.s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ENTER(fmi2GetIntegerStatus, MODES_STATUS);
    REQUIRE_CS(fmi2GetIntegerStatus);
    REQUIRE_NONNULL(fmi2GetIntegerStatus, value);
    return discard(inst, "fmi2GetIntegerStatus: status kind %d is not provided", (int)s);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ENTER(fmi2GetBooleanStatus, MODES_STATUS);
    REQUIRE_CS(fmi2GetBooleanStatus);
    REQUIRE_NONNULL(fmi2GetBooleanStatus, value);
    if (s != fmi2Terminated) return discard(inst, "fmi2GetBooleanStatus: status kind %d is not provided", (int)s);
    *value = fmi2False; /* the FMU never asks the master to terminate */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ENTER(fmi2GetStringStatus, MODES_STATUS);
    REQUIRE_CS(fmi2GetStringStatus);
    REQUIRE_NONNULL(fmi2GetStringStatus, value);
    return discard(inst, "fmi2GetStringStatus: status kind %d is not provided", (int)s);
}

/* ------------------------------------------------------------------------------------------------ Model Exchange */

#if MODEL_HAS_ME

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ENTER(fmi2EnterEventMode, MODE_CONTINUOUS);
    inst->core.s.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    char msg[CORE_MSG_LEN];
    int changed;
    ENTER(fmi2NewDiscreteStates, MODE_EVENT);
    REQUIRE_NONNULL(fmi2NewDiscreteStates, fmi2eventInfo);
    if (core_event_update(&inst->core, &changed, msg)) return fail(inst, "fmi2NewDiscreteStates: %s", msg);
    fmi2eventInfo->newDiscreteStatesNeeded = fmi2False; /* one update settles the end stops */
    fmi2eventInfo->terminateSimulation = fmi2False;
    fmi2eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    fmi2eventInfo->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    fmi2eventInfo->nextEventTimeDefined = fmi2False; /* no time events */
    fmi2eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ENTER(fmi2EnterContinuousTimeMode, MODE_EVENT);
    inst->core.s.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    ENTER(fmi2CompletedIntegratorStep, MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_NONNULL(fmi2CompletedIntegratorStep, enterEventMode);
    REQUIRE_NONNULL(fmi2CompletedIntegratorStep, terminateSimulation);
    *enterEventMode = fmi2False; /* the end stops are state events: the event indicators say when */
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2SetTime, MODE_EVENT | MODE_CONTINUOUS);
    if (core_set_time(&inst->core, time, msg)) return fail(inst, "fmi2SetTime: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2SetContinuousStates, MODE_CONTINUOUS);
    REQUIRE_ARRAY(fmi2SetContinuousStates, nx, x);
    if (core_set_states(&inst->core, x, nx, msg)) return fail(inst, "fmi2SetContinuousStates: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2GetDerivatives, MODES_ME_GET);
    REQUIRE_ME(fmi2GetDerivatives);
    REQUIRE_ARRAY(fmi2GetDerivatives, nx, derivatives);
    if (core_get_derivatives(&inst->core, derivatives, nx, msg)) return fail(inst, "fmi2GetDerivatives: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2GetEventIndicators, MODES_ME_GET);
    REQUIRE_ME(fmi2GetEventIndicators);
    REQUIRE_ARRAY(fmi2GetEventIndicators, ni, eventIndicators);
    if (core_get_event_indicators(&inst->core, eventIndicators, ni, msg))
        return fail(inst, "fmi2GetEventIndicators: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2GetContinuousStates, MODES_ME_GET);
    REQUIRE_ME(fmi2GetContinuousStates);
    REQUIRE_ARRAY(fmi2GetContinuousStates, nx, x);
    if (core_get_states(&inst->core, x, nx, msg)) return fail(inst, "fmi2GetContinuousStates: %s", msg);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi2GetNominalsOfContinuousStates, MODES_ME_GET | MODE_INSTANTIATED);
    REQUIRE_ME(fmi2GetNominalsOfContinuousStates);
    REQUIRE_ARRAY(fmi2GetNominalsOfContinuousStates, nx, x_nominal);
    if (core_get_nominals(x_nominal, nx, msg)) return fail(inst, "fmi2GetNominalsOfContinuousStates: %s", msg);
    return fmi2OK;
}

#endif
