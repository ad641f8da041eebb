/* Shared FMI 3.0 API layer for every model of this project: Co-Simulation, and Model Exchange for a model that
 * declares it (MODEL_HAS_ME).
 *
 * The FMI 3.0 side of everything that is not physics: the entry points, their argument checks, the state machine
 * (Instantiated, Initialization Mode, Step Mode, Terminated; Model Exchange: Event Mode and Continuous-Time Mode;
 * Co-Simulation has no Event Mode; no Configuration Mode, no clocks) and
 * logging. Value references, bounds, initialization, stepping and FMU states are the version-independent core
 * (fmu_core.c, shared with the FMI 2.0 glue fmu_glue.c). Float64 and Int32 variables, scalars or arrays (one value
 * reference per array, nValues counting the elements). Every entry point of fmi3Functions.h exists; the ones this
 * FMU does not support check the instance and fail with a message naming the function. No global mutable state.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#include "fmu_core.h"

#define INSTANCE_MAGIC 0x464d5533u /* "FMU3": an Instance of this glue's layout (any model) */

typedef struct {
    Tag tag;                     /* the members up to logging_on are the same for every model */
    fmi3InstanceEnvironment env; /* the host's environment and logger; never serialized */
    fmi3LogMessageCallback logger;
    char *name;
    int logging_on;
    Core core;
} Instance;

/* ------------------------------------------------------------------------------------------------ logging */

static void vlog_message(const Instance *inst, fmi3Status status, const char *category, const char *fmt, va_list ap) {
    char text[CORE_LOG_LEN];
    if (inst == NULL || inst->logger == NULL) return;
    if (status == fmi3OK && !inst->logging_on) return;
    core_format(text, fmt, ap);
    inst->logger(inst->env, status, category, text);
}

static void log_info(const Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi3OK, "logAll", fmt, ap);
    va_end(ap);
}

/* Logs an error, puts the instance into the error state, and returns fmi3Error. */
static fmi3Status fail(Instance *inst, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(inst, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
    inst->core.s.mode = MODE_ERROR;
    return fmi3Error;
}

/* Logs an error through an instance of another model without touching it (its logger is at the same place). */
static void log_foreign(const Instance *other, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vlog_message(other, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
}

/* Returns the instance if c is one of ours and its mode is in allowed; otherwise NULL (after logging an illegal call
 * sequence and entering the error state, when c is a valid instance). */
static Instance *enter(fmi3Instance c, const char *fn, int allowed) {
    Instance *inst = (Instance *)c;
    if (inst == NULL || inst->tag.magic != INSTANCE_MAGIC) return NULL;
    if (!core_tag_is_ours(&inst->tag)) {
        log_foreign(inst, "%s: the instance belongs to another FMU (instantiation token %.40s), not to %s %s", fn,
                    inst->tag.guid, MODEL_IDENTIFIER, MODEL_GUID);
        return NULL;
    }
    if (!(inst->core.s.mode & allowed)) {
        fail(inst, "%s: illegal call sequence: not allowed in state %s", fn,
             core_mode_name(ADDR_FMI3, inst->core.s.mode));
        return NULL;
    }
    return inst;
}

#define ENTER(fn, allowed)                           \
    Instance *inst = enter(instance, #fn, (allowed)); \
    if (inst == NULL) return fmi3Error

#define REQUIRE_NONNULL(fn, ptr)                                         \
    if ((ptr) == NULL) return fail(inst, "%s: argument %s is NULL", #fn, #ptr)

#define REQUIRE_ARRAY(fn, n, ptr)                                                        \
    if ((n) > 0 && (ptr) == NULL) return fail(inst, "%s: argument %s is NULL with n = %lu", #fn, #ptr, (unsigned long)(n))

/* Checks that p (the argument named arg) is an FMU state of this model. */
static fmi3Status check_snapshot(Instance *inst, const char *fn, const char *arg, const void *p) {
    char msg[CORE_MSG_LEN];
    if (core_check_snapshot(p, msg)) return fail(inst, "%s: %s %s", fn, arg, msg);
    return fmi3OK;
}

#define REQUIRE_SNAPSHOT(fn, arg, ptr)                                         \
    if (check_snapshot(inst, #fn, arg, (ptr)) != fmi3OK) return fmi3Error

/* The common end of every entry point this FMU does not provide: the instance is checked, then the call fails. */
static fmi3Status unsupported(fmi3Instance instance, const char *fn, const char *why) {
    Instance *inst = enter(instance, fn, MODES_ALL);
    if (inst == NULL) return fmi3Error;
    return fail(inst, "%s: not supported: %s", fn, why);
}

#define NO_EVENT_MODE "the FMU has no Event Mode (hasEventMode = false)"
#define NO_CLOCKS "the FMU has no clocks"
#define NO_MODEL_EXCHANGE "a Model Exchange function, and this is a Co-Simulation FMU only"

/* The instance for a Model Exchange function: the FMU must provide Model Exchange, the instance must have been
 * instantiated for it, and its mode must be in allowed; otherwise NULL (after logging). */
static Instance *enter_me(fmi3Instance instance, const char *fn, int allowed) {
    Instance *inst;
    if (!MODEL_HAS_ME) {
        unsupported(instance, fn, NO_MODEL_EXCHANGE);
        return NULL;
    }
    inst = enter(instance, fn, MODES_ALL);
    if (inst == NULL) return NULL;
    if (!inst->core.model_exchange) {
        fail(inst, "%s: not supported: a Model Exchange function, and the instance was instantiated for "
                   "Co-Simulation", fn);
        return NULL;
    }
    return enter(instance, fn, allowed);
}

#define ENTER_ME(fn, allowed)                              \
    Instance *inst = enter_me(instance, #fn, (allowed));   \
    if (inst == NULL) return fmi3Error

/* ------------------------------------------------------------------------------------------------ lifecycle */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    static const char *const known[] = {"logStatusWarning", "logStatusError", "logAll"};
    size_t k, j;
    ENTER(fmi3SetDebugLogging, MODES_ALL);
    REQUIRE_ARRAY(fmi3SetDebugLogging, nCategories, categories);
    for (k = 0; k < nCategories; k++) {
        int found = 0;
        if (categories[k] == NULL) return fail(inst, "fmi3SetDebugLogging: categories[%lu] is NULL", (unsigned long)k);
        for (j = 0; j < sizeof known / sizeof known[0]; j++) found |= strcmp(categories[k], known[j]) == 0;
        if (!found) return fail(inst, "fmi3SetDebugLogging: unknown log category \"%.64s\"", categories[k]);
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

/* Logs through the host's logger before an instance exists. */
static void log_instantiate(fmi3InstanceEnvironment env, fmi3LogMessageCallback logger, const char *fmt, ...) {
    Instance probe;
    va_list ap;
    memset(&probe, 0, sizeof probe);
    probe.env = env;
    probe.logger = logger;
    va_start(ap, fmt);
    vlog_message(&probe, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
}

/* A new instance in state Instantiated (the name and token checked by the caller); NULL when out of memory. */
static Instance *new_instance(const char *fn, fmi3String instanceName, fmi3Boolean loggingOn,
                              fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
                              int model_exchange) {
    Instance *inst = (Instance *)calloc(1, sizeof(Instance));
    const size_t name_len = strlen(instanceName);
    if (inst == NULL || (inst->name = (char *)malloc(name_len + 1)) == NULL) {
        free(inst);
        log_instantiate(instanceEnvironment, logMessage, "%s: out of memory", fn);
        return NULL;
    }
    memcpy(inst->name, instanceName, name_len + 1);
    core_set_tag(&inst->tag, INSTANCE_MAGIC);
    inst->env = instanceEnvironment;
    inst->logger = logMessage;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->core.s.mode = MODE_INSTANTIATED;
    inst->core.model_exchange = model_exchange;
    core_reset(&inst->core);
    log_info(inst, "%s: %s instantiated as %s", fn, MODEL_IDENTIFIER, inst->name);
    return inst;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; /* this FMU has no resources */
    (void)visible;
    (void)earlyReturnAllowed; /* the FMU never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate; /* providesIntermediateUpdate = false: never called */
    if (instanceName == NULL) {
        log_instantiate(instanceEnvironment, logMessage, "fmi3InstantiateCoSimulation: argument instanceName is NULL");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0) {
        log_instantiate(instanceEnvironment, logMessage,
                        "fmi3InstantiateCoSimulation: instantiationToken %.60s does not match %s",
                        instantiationToken != NULL ? instantiationToken : "(NULL)", MODEL_GUID);
        return NULL;
    }
    if (eventModeUsed) {
        log_instantiate(instanceEnvironment, logMessage,
                        "fmi3InstantiateCoSimulation: eventModeUsed = true, but " NO_EVENT_MODE);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        log_instantiate(instanceEnvironment, logMessage,
                        "fmi3InstantiateCoSimulation: nRequiredIntermediateVariables = %lu, but the FMU provides no "
                        "intermediate update", (unsigned long)nRequiredIntermediateVariables);
        return NULL;
    }
    return new_instance("fmi3InstantiateCoSimulation", instanceName, loggingOn, instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; /* this FMU has no resources */
    (void)visible;
    if (!MODEL_HAS_ME) {
        log_instantiate(instanceEnvironment, logMessage,
                        "fmi3InstantiateModelExchange: not supported: %s is a Co-Simulation FMU only",
                        MODEL_IDENTIFIER);
        return NULL;
    }
    if (instanceName == NULL) {
        log_instantiate(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange: argument instanceName is NULL");
        return NULL;
    }
    if (instantiationToken == NULL || strcmp(instantiationToken, MODEL_GUID) != 0) {
        log_instantiate(instanceEnvironment, logMessage,
                        "fmi3InstantiateModelExchange: instantiationToken %.60s does not match %s",
                        instantiationToken != NULL ? instantiationToken : "(NULL)", MODEL_GUID);
        return NULL;
    }
    return new_instance("fmi3InstantiateModelExchange", instanceName, loggingOn, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    log_instantiate(instanceEnvironment, logMessage,
                    "fmi3InstantiateScheduledExecution: not supported: %s is a Co-Simulation FMU only",
                    MODEL_IDENTIFIER);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *inst = enter(instance, "fmi3FreeInstance", MODES_ALL);
    if (inst == NULL) return; /* NULL, not an instance, or another FMU's instance (logged): never freed here */
    inst->tag.magic = 0;
    free(inst->name);
    free(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    ENTER(fmi3EnterInitializationMode, MODE_INSTANTIATED);
    if (toleranceDefined && !(isfinite(tolerance) && tolerance > 0))
        return fail(inst, "fmi3EnterInitializationMode: tolerance = %g must be finite and > 0", tolerance);
    if (!isfinite(startTime)) return fail(inst, "fmi3EnterInitializationMode: startTime = %g is not finite", startTime);
    if (stopTimeDefined && !(isfinite(stopTime) && stopTime >= startTime))
        return fail(inst, "fmi3EnterInitializationMode: stopTime = %g must be finite and >= startTime = %g", stopTime,
                    startTime);
    inst->core.s.time = startTime;
    inst->core.s.stop_defined = stopTimeDefined ? 1 : 0;
    inst->core.s.stop_time = stopTimeDefined ? stopTime : 0.0;
    inst->core.s.mode = MODE_INIT;
    inst->core.outputs_dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3ExitInitializationMode, MODE_INIT);
    if (inst->core.model_exchange && core_check_model_exchange(&inst->core, msg))
        return fail(inst, "fmi3ExitInitializationMode: %s", msg);
    if (core_exit_initialization(&inst->core, msg)) return fail(inst, "fmi3ExitInitializationMode: %s", msg);
    /* Model Exchange: into Event Mode; Co-Simulation has no Event Mode: straight into Step Mode */
    inst->core.s.mode = inst->core.model_exchange ? MODE_EVENT : MODE_STEP_COMPLETE;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    Instance *inst = enter(instance, "fmi3EnterEventMode", MODES_ALL);
    if (inst == NULL) return fmi3Error;
    if (!inst->core.model_exchange) return fail(inst, "fmi3EnterEventMode: not supported: " NO_EVENT_MODE);
    if (enter(instance, "fmi3EnterEventMode", MODE_CONTINUOUS) == NULL) return fmi3Error;
    inst->core.s.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ENTER(fmi3Terminate, MODE_STEP_COMPLETE | MODE_EVENT | MODE_CONTINUOUS);
    inst->core.s.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    ENTER(fmi3Reset, MODES_ALL);
    core_reset(&inst->core);
    inst->core.s.mode = MODE_INSTANTIATED;
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------------------ get / set */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3GetFloat64, MODES_GET);
    REQUIRE_ARRAY(fmi3GetFloat64, nValueReferences, valueReferences);
    REQUIRE_ARRAY(fmi3GetFloat64, nValues, values);
    if (core_get(&inst->core, ADDR_FMI3, VT_REAL, valueReferences, nValueReferences, values, NULL, nValues, msg))
        return fail(inst, "fmi3GetFloat64: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3GetInt32, MODES_GET);
    REQUIRE_ARRAY(fmi3GetInt32, nValueReferences, valueReferences);
    REQUIRE_ARRAY(fmi3GetInt32, nValues, values);
    if (core_get(&inst->core, ADDR_FMI3, VT_INTEGER, valueReferences, nValueReferences, NULL, values, nValues, msg))
        return fail(inst, "fmi3GetInt32: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3SetFloat64, MODES_SET);
    REQUIRE_ARRAY(fmi3SetFloat64, nValueReferences, valueReferences);
    REQUIRE_ARRAY(fmi3SetFloat64, nValues, values);
    if (core_set(&inst->core, ADDR_FMI3, VT_REAL, valueReferences, nValueReferences, values, NULL, nValues, msg))
        return fail(inst, "fmi3SetFloat64: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3SetInt32, MODES_SET);
    REQUIRE_ARRAY(fmi3SetInt32, nValueReferences, valueReferences);
    REQUIRE_ARRAY(fmi3SetInt32, nValues, values);
    if (core_set(&inst->core, ADDR_FMI3, VT_INTEGER, valueReferences, nValueReferences, NULL, values, nValues, msg))
        return fail(inst, "fmi3SetInt32: %s", msg);
    return fmi3OK;
}

/* The variable types this FMU has none of: the arguments are checked, and any value reference is an error. */
static fmi3Status no_variables(fmi3Instance instance, const char *fn, int allowed, const char *type,
                               const fmi3ValueReference vr[], size_t nvr, const void *values, size_t nValues) {
    Instance *inst = enter(instance, fn, allowed);
    if (inst == NULL) return fmi3Error;
    if (nvr > 0 && vr == NULL) return fail(inst, "%s: argument valueReferences is NULL with n = %lu", fn, (unsigned long)nvr);
    if (nValues > 0 && values == NULL) return fail(inst, "%s: argument values is NULL with n = %lu", fn, (unsigned long)nValues);
    if (nvr > 0) return fail(inst, "%s: vr[0] = %u: %s has no %s variables", fn, vr[0], MODEL_IDENTIFIER, type);
    if (nValues > 0) return fail(inst, "%s: nValues = %lu with no value references", fn, (unsigned long)nValues);
    return fmi3OK;
}

#define NO_VARIABLES(Type, CType)                                                                                   \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                             size_t nValueReferences, CType values[], size_t nValues) {                           \
        return no_variables(instance, "fmi3Get" #Type, MODES_GET, #Type, valueReferences, nValueReferences, values, \
                            nValues);                                                                               \
    }                                                                                                               \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                             size_t nValueReferences, const CType values[], size_t nValues) {                     \
        return no_variables(instance, "fmi3Set" #Type, MODES_SET, #Type, valueReferences, nValueReferences, values, \
                            nValues);                                                                               \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(Boolean, fmi3Boolean)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables(instance, "fmi3GetBinary", MODES_GET, "Binary", valueReferences, nValueReferences, values,
                        nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    return no_variables(instance, "fmi3SetBinary", MODES_SET, "Binary", valueReferences, nValueReferences, values,
                        nValues);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    return no_variables(instance, "fmi3GetClock", MODES_GET, "Clock", valueReferences, nValueReferences, values,
                        nValueReferences);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    return no_variables(instance, "fmi3SetClock", MODES_SET, "Clock", valueReferences, nValueReferences, values,
                        nValueReferences);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are in modelDescription.xml (providesPerElementDependencies = false)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are in modelDescription.xml (providesPerElementDependencies = false)");
}

/* ------------------------------------------------------------------------------------------------ FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Snapshot *snap;
    ENTER(fmi3GetFMUState, MODES_HEALTHY);
    REQUIRE_NONNULL(fmi3GetFMUState, FMUState);
    snap = (Snapshot *)*FMUState;
    if (snap == NULL) {
        snap = (Snapshot *)calloc(1, sizeof(Snapshot));
        if (snap == NULL) return fail(inst, "fmi3GetFMUState: out of memory");
    } else {
        REQUIRE_SNAPSHOT(fmi3GetFMUState, "*FMUState", snap);
    }
    core_take_snapshot(&inst->core, snap);
    *FMUState = snap;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    const Snapshot *snap = (const Snapshot *)FMUState;
    ENTER(fmi3SetFMUState, MODES_ALL);
    REQUIRE_NONNULL(fmi3SetFMUState, FMUState);
    REQUIRE_SNAPSHOT(fmi3SetFMUState, "FMUState", snap);
    {
        char msg[CORE_MSG_LEN];
        if (core_check_snapshot_kind(&inst->core, snap, msg)) return fail(inst, "fmi3SetFMUState: FMUState %s", msg);
    }
    core_restore_snapshot(&inst->core, snap);
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Snapshot *snap;
    ENTER(fmi3FreeFMUState, MODES_ALL);
    REQUIRE_NONNULL(fmi3FreeFMUState, FMUState);
    snap = (Snapshot *)*FMUState;
    if (snap == NULL) return fmi3OK;
    REQUIRE_SNAPSHOT(fmi3FreeFMUState, "*FMUState", snap);
    snap->tag.magic = 0;
    free(snap);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    ENTER(fmi3SerializedFMUStateSize, MODES_ALL);
    REQUIRE_NONNULL(fmi3SerializedFMUStateSize, FMUState);
    REQUIRE_NONNULL(fmi3SerializedFMUStateSize, size);
    REQUIRE_SNAPSHOT(fmi3SerializedFMUStateSize, "FMUState", FMUState);
    *size = core_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    ENTER(fmi3SerializeFMUState, MODES_ALL);
    REQUIRE_NONNULL(fmi3SerializeFMUState, FMUState);
    REQUIRE_NONNULL(fmi3SerializeFMUState, serializedState);
    REQUIRE_SNAPSHOT(fmi3SerializeFMUState, "FMUState", FMUState);
    if (size < core_serialized_size())
        return fail(inst, "fmi3SerializeFMUState: size = %lu is smaller than the %lu bytes needed", (unsigned long)size,
                    (unsigned long)core_serialized_size());
    core_encode((const Snapshot *)FMUState, serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    Snapshot decoded, *snap;
    char msg[CORE_MSG_LEN];
    ENTER(fmi3DeserializeFMUState, MODES_ALL);
    REQUIRE_NONNULL(fmi3DeserializeFMUState, serializedState);
    REQUIRE_NONNULL(fmi3DeserializeFMUState, FMUState);
    memset(&decoded, 0, sizeof decoded);
    if (core_decode(serializedState, size, &decoded, msg)) return fail(inst, "fmi3DeserializeFMUState: rejected: %s", msg);
    snap = (Snapshot *)*FMUState;
    if (snap == NULL) {
        snap = (Snapshot *)calloc(1, sizeof(Snapshot));
        if (snap == NULL) return fail(inst, "fmi3DeserializeFMUState: out of memory");
    } else {
        REQUIRE_SNAPSHOT(fmi3DeserializeFMUState, "*FMUState", snap);
    }
    *snap = decoded;
    *FMUState = snap;
    return fmi3OK;
}

/* ------------------------------------------------------------------------------------------------ derivatives */

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", "providesDirectionalDerivatives = false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", "providesAdjointDerivatives = false");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    size_t k, count;
    ENTER(fmi3GetOutputDerivatives, MODE_STEP_COMPLETE | MODE_TERMINATED | MODE_ERROR);
    if (inst->core.model_exchange)
        return fail(inst, "fmi3GetOutputDerivatives: a Co-Simulation function, but the instance was instantiated "
                          "for Model Exchange");
    REQUIRE_ARRAY(fmi3GetOutputDerivatives, nValueReferences, valueReferences);
    REQUIRE_ARRAY(fmi3GetOutputDerivatives, nValueReferences, orders);
    REQUIRE_ARRAY(fmi3GetOutputDerivatives, nValues, values);
    for (k = 0; k < nValueReferences; k++)
        if (!core_is_real_output(ADDR_FMI3, valueReferences[k], &count))
            return fail(inst, "fmi3GetOutputDerivatives: vr[%lu] = %u is not a Float64 output of %s", (unsigned long)k,
                        valueReferences[k], MODEL_IDENTIFIER);
    if (nValueReferences == 0 && nValues == 0) return fmi3OK;
    return fail(inst, "fmi3GetOutputDerivatives: not supported (maxOutputDerivativeOrder = 0: the outputs are "
                      "piecewise constant between communication points), nValueReferences = %lu",
                (unsigned long)nValueReferences);
}

/* ------------------------------------------------------------------------------------------------ unsupported modes */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", NO_CLOCKS);
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", NO_CLOCKS);
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", NO_CLOCKS);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", "providesEvaluateDiscreteStates = false");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    char msg[CORE_MSG_LEN];
    int changed;
    Instance *inst = enter(instance, "fmi3UpdateDiscreteStates", MODES_ALL);
    if (inst == NULL) return fmi3Error;
    if (!inst->core.model_exchange) return fail(inst, "fmi3UpdateDiscreteStates: not supported: " NO_EVENT_MODE);
    if (enter(instance, "fmi3UpdateDiscreteStates", MODE_EVENT) == NULL) return fmi3Error;
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, discreteStatesNeedUpdate);
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, terminateSimulation);
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, nominalsOfContinuousStatesChanged);
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, valuesOfContinuousStatesChanged);
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, nextEventTimeDefined);
    REQUIRE_NONNULL(fmi3UpdateDiscreteStates, nextEventTime);
    if (core_event_update(&inst->core, &changed, msg)) return fail(inst, "fmi3UpdateDiscreteStates: %s", msg);
    *discreteStatesNeedUpdate = fmi3False; /* one update settles the end stops */
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = fmi3False; /* no time events */
    *nextEventTime = 0.0;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    ENTER_ME(fmi3EnterContinuousTimeMode, MODE_EVENT);
    inst->core.s.mode = MODE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    ENTER_ME(fmi3CompletedIntegratorStep, MODE_CONTINUOUS);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_NONNULL(fmi3CompletedIntegratorStep, enterEventMode);
    REQUIRE_NONNULL(fmi3CompletedIntegratorStep, terminateSimulation);
    *enterEventMode = fmi3False; /* the end stops are state events: the event indicators say when */
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3SetTime, MODE_EVENT | MODE_CONTINUOUS);
    if (core_set_time(&inst->core, time, msg)) return fail(inst, "fmi3SetTime: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3SetContinuousStates, MODE_CONTINUOUS);
    REQUIRE_ARRAY(fmi3SetContinuousStates, nContinuousStates, continuousStates);
    if (core_set_states(&inst->core, continuousStates, nContinuousStates, msg))
        return fail(inst, "fmi3SetContinuousStates: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3GetContinuousStateDerivatives, MODES_ME_GET);
    REQUIRE_ARRAY(fmi3GetContinuousStateDerivatives, nContinuousStates, derivatives);
    if (core_get_derivatives(&inst->core, derivatives, nContinuousStates, msg))
        return fail(inst, "fmi3GetContinuousStateDerivatives: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3GetEventIndicators, MODES_ME_GET);
    REQUIRE_ARRAY(fmi3GetEventIndicators, nEventIndicators, eventIndicators);
    if (core_get_event_indicators(&inst->core, eventIndicators, nEventIndicators, msg))
        return fail(inst, "fmi3GetEventIndicators: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3GetContinuousStates, MODES_ME_GET);
    REQUIRE_ARRAY(fmi3GetContinuousStates, nContinuousStates, continuousStates);
    if (core_get_states(&inst->core, continuousStates, nContinuousStates, msg))
        return fail(inst, "fmi3GetContinuousStates: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    char msg[CORE_MSG_LEN];
    ENTER_ME(fmi3GetNominalsOfContinuousStates, MODES_ME_GET | MODE_INSTANTIATED);
    REQUIRE_ARRAY(fmi3GetNominalsOfContinuousStates, nContinuousStates, nominals);
    if (core_get_nominals(nominals, nContinuousStates, msg))
        return fail(inst, "fmi3GetNominalsOfContinuousStates: %s", msg);
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    ENTER_ME(fmi3GetNumberOfEventIndicators, MODES_ALL);
    REQUIRE_NONNULL(fmi3GetNumberOfEventIndicators, nEventIndicators);
    *nEventIndicators = N_EVENT_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    ENTER_ME(fmi3GetNumberOfContinuousStates, MODES_ALL);
    REQUIRE_NONNULL(fmi3GetNumberOfContinuousStates, nContinuousStates);
    *nContinuousStates = N_CONTINUOUS_STATES;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", NO_EVENT_MODE " (fmi3ExitInitializationMode enters Step Mode)");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", "a Scheduled Execution function");
}

/* ------------------------------------------------------------------------------------------------ stepping */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    char msg[CORE_MSG_LEN];
    ENTER(fmi3DoStep, MODE_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    REQUIRE_NONNULL(fmi3DoStep, eventHandlingNeeded);
    REQUIRE_NONNULL(fmi3DoStep, terminateSimulation);
    REQUIRE_NONNULL(fmi3DoStep, earlyReturn);
    REQUIRE_NONNULL(fmi3DoStep, lastSuccessfulTime);
    *eventHandlingNeeded = fmi3False; /* no events, no early return, never asks the importer to stop */
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    if (core_do_step(&inst->core, currentCommunicationPoint, communicationStepSize, msg)) {
        *lastSuccessfulTime = inst->core.s.time;
        return fail(inst, "fmi3DoStep: %s", msg);
    }
    *lastSuccessfulTime = inst->core.s.time;
    return fmi3OK;
}
