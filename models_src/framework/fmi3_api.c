/* The FMI 3.0 Co-Simulation functions of the shared framework: thin wrappers of the version-independent
 * instance (fmu_core.h) that add what is FMI 3.0's own: the instance and its callbacks, the
 * instantiation token check, the logger's calling convention, fmi3DoStep's output arguments, every
 * FMI 3.0 type's get and set (arrays whole, nValues checked), the independent variable `time`, and
 * the state machine after an error. Every function of fmi3Functions.h is defined; those the FMU does
 * not support log why and return fmi3Error. C99.
 *
 * What it does (the capability flags of cosim/fmu_xml.py, FMI3_CAPABILITIES, say the same):
 *   - Co-Simulation only: fmi3InstantiateModelExchange and fmi3InstantiateScheduledExecution log and
 *     return NULL;
 *   - no event mode (hasEventMode = false): fmi3InstantiateCoSimulation refuses eventModeUsed = true,
 *     and fmi3EnterEventMode, fmi3EnterStepMode, fmi3UpdateDiscreteStates, ... return fmi3Error;
 *   - no intermediate update: a non-empty requiredIntermediateVariables is refused, the callback never
 *     called;
 *   - fmi3DoStep: eventHandlingNeeded is always false; when the model ends the simulation
 *     (fw_terminate_at) terminateSimulation is true and lastSuccessfulTime the time it ended at, with
 *     earlyReturn true if the importer allowed early return (earlyReturnAllowed) and the end lies within
 *     the step (else earlyReturn false: FMI 3.0 allows lastSuccessfulTime < t + h then too); the
 *     status is fmi3OK. Afterwards get, fmi3Terminate, fmi3Reset and the FMU state functions are
 *     allowed, another fmi3DoStep or a set is not;
 *   - FMI 3.0, 2.3.1: any function that returns fmi3Error leaves the instance in the Terminated state
 *     (the framework's error state: get for diagnostics, fmi3SetFMUState, fmi3Reset,
 *     fmi3FreeInstance); after fmi3Fatal only fmi3FreeInstance is accepted;
 *   - messages are passed to logMessage with '#' doubled (FMI 3.0's escape of its #<valueReference>#
 *     references); as in the FMI 2.0 layer warnings and errors are always passed, debug messages only
 *     with loggingOn (fmi3SetDebugLogging switches them, its categories are not distinguished).
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

/* An Int32 (and its arrays) is read and written in place of the framework's int. */
typedef char fw_int_is_fmi3Int32[sizeof(int) == sizeof(fmi3Int32) ? 1 : -1];

/* The fmi3Instance: the instance and the environment's callbacks. */
typedef struct {
    ModelInstance m; /* first: a pointer to the instance is one to its Fmi3Instance */
    fmi3LogMessageCallback log;
    fmi3InstanceEnvironment env;
    int early_return_allowed;
} Fmi3Instance;

#define INSTANCE(i) ((ModelInstance *)(i))

static void call_logger(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, FwStatus status,
                        const char *category, const char *message) {
    char text[2048];
    size_t n = 0;
    if (!log) return;
    for (; *message && n + 2 < sizeof text; message++) {
        if (*message == '#') text[n++] = '#';
        text[n++] = *message;
    }
    text[n] = '\0';
    log(env, (fmi3Status)status, category, text);
}

static void log_message(const ModelInstance *m, FwStatus status, const char *category, const char *message) {
    const Fmi3Instance *c = (const Fmi3Instance *)m;
    call_logger(c->log, c->env, status, category, message);
}

/* Log why there is no instance (it does not exist yet, or never will). */
static void refuse(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *fmt, ...) {
    char message[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    call_logger(log, env, FW_ERROR, "logError", message);
}

/* The status of a call, as FMI 3.0 leaves the instance after it: an error, Terminated. */
static fmi3Status done(fmi3Instance instance, FwStatus status) {
    ModelInstance *m = INSTANCE(instance);
    if (status == FW_ERROR && m && m->state != MODEL_FATAL) m->state = MODEL_ERROR;
    return (fmi3Status)status;
}

static fmi3Status unsupported(fmi3Instance instance, const char *function, const char *why) {
    fw_log(INSTANCE(instance), FW_ERROR, "%s is not supported: %s", function, why);
    return done(instance, FW_ERROR);
}

#define NO_EVENT_MODE "the FMU has no event mode (hasEventMode = false; eventModeUsed must be false)"
#define NO_CLOCKS "the FMU has no clocks"
#define CO_SIMULATION_ONLY "the FMU is for Co-Simulation only"

/* ---- common functions ------------------------------------------------------------------------- */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    if (fw_check_state(INSTANCE(instance), "fmi3SetDebugLogging", FW_NOT_FATAL) != FW_OK)
        return done(instance, FW_ERROR);
    INSTANCE(instance)->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    refuse(logMessage, instanceEnvironment, "fmi3InstantiateModelExchange: %s supports Co-Simulation only",
           MODEL_IDENTIFIER_STRING);
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    refuse(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: %s supports Co-Simulation only",
           MODEL_IDENTIFIER_STRING);
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    static const char function[] = "fmi3InstantiateCoSimulation";
    Fmi3Instance *c;
    (void)resourcePath; (void)visible; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        refuse(logMessage, instanceEnvironment, "%s: wrong instantiation token '%s', expected '%s'", function,
               instantiationToken ? instantiationToken : "(null)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (eventModeUsed) {
        refuse(logMessage, instanceEnvironment, "%s: eventModeUsed = true, but %s", function, NO_EVENT_MODE);
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        refuse(logMessage, instanceEnvironment,
               "%s: %zu required intermediate variables, but the FMU provides no intermediate update", function,
               nRequiredIntermediateVariables);
        return NULL;
    }
    c = (Fmi3Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->log = logMessage;
    c->env = instanceEnvironment;
    c->early_return_allowed = earlyReturnAllowed;
    /* on failure fw_instance_init has freed c */
    return fw_instance_init(&c->m, function, instanceName, log_message, loggingOn) < FW_ERROR ? c : NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { fw_instance_free(INSTANCE(instance)); }

/* FMI 2.0's fmi2SetupExperiment and fmi2EnterInitializationMode in one: the model's
 * FW_CALL_SETUP_EXPERIMENT, then FW_CALL_ENTER_INITIALIZATION, both as this function. The tolerance
 * is not used (fixed substeps). */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    static const char function[] = "fmi3EnterInitializationMode";
    FwStatus status, entered;
    (void)toleranceDefined;
    (void)tolerance;
    status = fw_setup_experiment(INSTANCE(instance), function, startTime, stopTimeDefined, stopTime);
    if (status < FW_ERROR) {
        entered = fw_enter_initialization(INSTANCE(instance), function);
        status = entered > status ? entered : status;
    }
    return done(instance, status);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return done(instance, fw_exit_initialization(INSTANCE(instance), "fmi3ExitInitializationMode"));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterEventMode", NO_EVENT_MODE);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return done(instance, fw_terminate(INSTANCE(instance), "fmi3Terminate"));
}

fmi3Status fmi3Reset(fmi3Instance instance) { return done(instance, fw_reset(INSTANCE(instance), "fmi3Reset")); }

/* ---- get and set: one access per type (fmu_core.h, FwAccess) ---------------------------------- */

static const FwAccess FLOAT64 = {"Float64", TYPE_REAL, 0, FW_INT_AS_INT, 1};
static const FwAccess FLOAT32 = {"Float32", TYPE_FLOAT32, 0, FW_INT_AS_INT, 1};
static const FwAccess INT8 = {"Int8", TYPE_INT8, 0, FW_INT_AS_INT, 1};
static const FwAccess UINT8 = {"UInt8", TYPE_UINT8, 0, FW_INT_AS_INT, 1};
static const FwAccess INT16 = {"Int16", TYPE_INT16, 0, FW_INT_AS_INT, 1};
static const FwAccess UINT16 = {"UInt16", TYPE_UINT16, 0, FW_INT_AS_INT, 1};
static const FwAccess INT32 = {"Int32", TYPE_INTEGER, 0, FW_INT_AS_INT, 1};
static const FwAccess UINT32 = {"UInt32", TYPE_UINT32, 0, FW_INT_AS_INT, 1};
static const FwAccess INT64 = {"Int64", TYPE_INT64, 1, FW_INT_AS_INT64, 1}; /* and Enumerations */
static const FwAccess UINT64 = {"UInt64", TYPE_UINT64, 0, FW_INT_AS_INT, 1};
static const FwAccess BOOLEAN = {"Boolean", TYPE_BOOLEAN, 0, FW_INT_AS_BOOL, 1};
static const FwAccess STRING = {"String", TYPE_STRING, 0, FW_INT_AS_INT, 1};
static const FwAccess BINARY = {"Binary", TYPE_BINARY, 0, FW_INT_AS_INT, 1};

#define GET_AND_SET(Type, ctype, access)                                                                         \
    fmi3Status fmi3Get##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                  \
                             size_t nValueReferences, ctype values[], size_t nValues) {                           \
        return done(instance, fw_get(INSTANCE(instance), "fmi3Get" #Type, &access, valueReferences,              \
                                     nValueReferences, (void *)values, NULL, nValues));                          \
    }                                                                                                            \
    fmi3Status fmi3Set##Type(fmi3Instance instance, const fmi3ValueReference valueReferences[],                  \
                             size_t nValueReferences, const ctype values[], size_t nValues) {                     \
        return done(instance, fw_set(INSTANCE(instance), "fmi3Set" #Type, &access, valueReferences,              \
                                     nValueReferences, (const void *)values, NULL, nValues));                    \
    }

GET_AND_SET(Float64, fmi3Float64, FLOAT64)
GET_AND_SET(Float32, fmi3Float32, FLOAT32)
GET_AND_SET(Int8, fmi3Int8, INT8)
GET_AND_SET(UInt8, fmi3UInt8, UINT8)
GET_AND_SET(Int16, fmi3Int16, INT16)
GET_AND_SET(UInt16, fmi3UInt16, UINT16)
GET_AND_SET(Int32, fmi3Int32, INT32)
GET_AND_SET(UInt32, fmi3UInt32, UINT32)
GET_AND_SET(Int64, fmi3Int64, INT64)
GET_AND_SET(UInt64, fmi3UInt64, UINT64)
GET_AND_SET(Boolean, fmi3Boolean, BOOLEAN)
GET_AND_SET(String, fmi3String, STRING)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    return done(instance, fw_get(INSTANCE(instance), "fmi3GetBinary", &BINARY, valueReferences, nValueReferences,
                                 (void *)values, valueSizes, nValues));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    return done(instance, fw_set(INSTANCE(instance), "fmi3SetBinary", &BINARY, valueReferences, nValueReferences,
                                 (const void *)values, valueSizes, nValues));
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3GetClock", NO_CLOCKS);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return unsupported(instance, "fmi3SetClock", NO_CLOCKS);
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies",
                       "the dependencies are those of <ModelStructure> (providesPerElementDependencies = false)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies",
                       "the dependencies are those of <ModelStructure> (providesPerElementDependencies = false)");
}

/* ---- FMU state -------------------------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    ModelSnapshot *s;
    FwStatus status;
    if (!FMUState) return done(instance, FW_ERROR);
    s = (ModelSnapshot *)*FMUState;
    status = fw_get_state(INSTANCE(instance), "fmi3GetFMUState", &s);
    if (status <= FW_WARNING) *FMUState = s;
    return done(instance, status);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return done(instance, fw_set_state(INSTANCE(instance), "fmi3SetFMUState", (const ModelSnapshot *)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState) {
        fw_free_state((ModelSnapshot *)*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    if (!FMUState || !size) return done(instance, FW_ERROR);
    *size = fw_serialized_size((const ModelSnapshot *)FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    return done(instance, fw_serialize_state(INSTANCE(instance), "fmi3SerializeFMUState",
                                             (const ModelSnapshot *)FMUState, serializedState, size));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    ModelSnapshot *s = NULL;
    FwStatus status;
    if (!FMUState) return done(instance, FW_ERROR);
    status = fw_deserialize_state(INSTANCE(instance), "fmi3DeserializeFMUState", serializedState, size, &s);
    if (status <= FW_WARNING) *FMUState = s;
    return done(instance, status);
}

/* ---- derivatives, configuration, clocks, discrete states: not provided ------------------------- */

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

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", "the FMU has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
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
    return unsupported(instance, "fmi3EvaluateDiscreteStates", NO_EVENT_MODE);
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates", NO_EVENT_MODE);
}

/* ---- Model Exchange: not provided ------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterContinuousTimeMode", CO_SIMULATION_ONLY);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return unsupported(instance, "fmi3SetTime", CO_SIMULATION_ONLY);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators", CO_SIMULATION_ONLY);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates", CO_SIMULATION_ONLY);
}

/* ---- co-simulation ---------------------------------------------------------------------------- */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterStepMode", NO_EVENT_MODE);
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    ModelInstance *m = INSTANCE(instance);
    int ended = 0;
    FwStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    status = fw_do_step(m, "fmi3DoStep", currentCommunicationPoint, communicationStepSize, &ended);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = ended ? fmi3True : fmi3False;
    if (earlyReturn) *earlyReturn = ended && ((Fmi3Instance *)instance)->early_return_allowed ? fmi3True : fmi3False;
    if (lastSuccessfulTime && m) *lastSuccessfulTime = m->time;
    return done(instance, status);
}

/* ---- Scheduled Execution: not provided -------------------------------------------------------- */

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", CO_SIMULATION_ONLY);
}
