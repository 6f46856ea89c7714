/* The FMI 2.0 Co-Simulation functions of the shared framework: thin wrappers of the version-independent
 * instance (fmu_core.h) that add what is FMI 2.0's own: the component and its callbacks, the GUID
 * check, the logger's calling convention and the status queries of a discarded step. C99. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

/* The fmi2Component: the instance and the environment's callbacks. */
typedef struct {
    ModelInstance m; /* first: a pointer to the instance is one to its Fmi2Instance */
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
} Fmi2Instance;

#define INSTANCE(c) ((ModelInstance *)(c))

static void call_logger(fmi2CallbackLogger logger, fmi2ComponentEnvironment env, const char *instance_name,
                        FwStatus status, const char *category, const char *message) {
    char text[1024];
    char *p;
    /* Importers written in Python cannot read C varargs, so the message is passed pre-formatted as the
     * format string itself; a '%' in it would then be read as a conversion, hence replaced. */
    snprintf(text, sizeof text, "%s", message);
    for (p = text; *p; p++)
        if (*p == '%') *p = '#';
    logger(env, instance_name ? instance_name : "", (fmi2Status)status, category, text);
}

static void log_message(const ModelInstance *m, FwStatus status, const char *category, const char *message) {
    const Fmi2Instance *c = (const Fmi2Instance *)m;
    call_logger(c->logger, c->env, m->instance_name, status, category, message);
}

/* ---- common functions ------------------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (fw_check_state(INSTANCE(c), "fmi2SetDebugLogging", FW_NOT_FATAL) != FW_OK) return fmi2Error;
    INSTANCE(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance *c;
    char message[512];
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (fmuType != fmi2CoSimulation) {
        snprintf(message, sizeof message, "fmi2Instantiate: %s supports Co-Simulation only", MODEL_IDENTIFIER_STRING);
        call_logger(functions->logger, functions->componentEnvironment, instanceName, FW_ERROR, "logError", message);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        snprintf(message, sizeof message, "fmi2Instantiate: wrong GUID '%s', expected '%s'",
                 fmuGUID ? fmuGUID : "(null)", INSTANTIATION_TOKEN);
        call_logger(functions->logger, functions->componentEnvironment, instanceName, FW_ERROR, "logError", message);
        return NULL;
    }
    c = (Fmi2Instance *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->logger = functions->logger;
    c->env = functions->componentEnvironment;
    /* on failure fw_instance_init has freed c */
    return fw_instance_init(&c->m, "fmi2Instantiate", instanceName, log_message, loggingOn) < FW_ERROR ? c : NULL;
}

void fmi2FreeInstance(fmi2Component c) { fw_instance_free(INSTANCE(c)); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    return (fmi2Status)fw_setup_experiment(INSTANCE(c), "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    return (fmi2Status)fw_enter_initialization(INSTANCE(c), "fmi2EnterInitializationMode");
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)fw_exit_initialization(INSTANCE(c), "fmi2ExitInitializationMode");
}

fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)fw_terminate(INSTANCE(c), "fmi2Terminate"); }

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)fw_reset(INSTANCE(c), "fmi2Reset"); }

/* ---- get and set ------------------------------------------------------------------------------ */

/* fmi2Integer and fmi2Boolean are int; an Enumeration is read and written as an Integer. */
static const FwAccess REAL = {"Real", TYPE_REAL, 0, FW_INT_AS_INT, 0};
static const FwAccess INTEGER = {"Integer", TYPE_INTEGER, 1, FW_INT_AS_INT, 0};
static const FwAccess BOOLEAN = {"Boolean", TYPE_BOOLEAN, 0, FW_INT_AS_INT, 0};
static const FwAccess STRING = {"String", TYPE_STRING, 0, FW_INT_AS_INT, 0};

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    return (fmi2Status)fw_get(INSTANCE(c), "fmi2GetReal", &REAL, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return (fmi2Status)fw_get(INSTANCE(c), "fmi2GetInteger", &INTEGER, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return (fmi2Status)fw_get(INSTANCE(c), "fmi2GetBoolean", &BOOLEAN, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    return (fmi2Status)fw_get(INSTANCE(c), "fmi2GetString", &STRING, vr, nvr, (void *)value, NULL, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    return (fmi2Status)fw_set(INSTANCE(c), "fmi2SetReal", &REAL, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return (fmi2Status)fw_set(INSTANCE(c), "fmi2SetInteger", &INTEGER, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return (fmi2Status)fw_set(INSTANCE(c), "fmi2SetBoolean", &BOOLEAN, vr, nvr, value, NULL, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    return (fmi2Status)fw_set(INSTANCE(c), "fmi2SetString", &STRING, vr, nvr, (const void *)value, NULL, nvr);
}

/* ---- FMU state -------------------------------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelSnapshot *s;
    FwStatus status;
    if (!FMUstate) return fmi2Error;
    s = (ModelSnapshot *)*FMUstate;
    status = fw_get_state(INSTANCE(c), "fmi2GetFMUstate", &s);
    if (status <= FW_WARNING) *FMUstate = s;
    return (fmi2Status)status;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)fw_set_state(INSTANCE(c), "fmi2SetFMUstate", (const ModelSnapshot *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate) {
        fw_free_state((ModelSnapshot *)*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    if (!FMUstate || !size) return fmi2Error;
    *size = fw_serialized_size((const ModelSnapshot *)FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)fw_serialize_state(INSTANCE(c), "fmi2SerializeFMUstate", (const ModelSnapshot *)FMUstate,
                                          (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelSnapshot *s = NULL;
    FwStatus status;
    if (!FMUstate) return fmi2Error;
    status = fw_deserialize_state(INSTANCE(c), "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState,
                                  size, &s);
    if (status <= FW_WARNING) *FMUstate = s;
    return (fmi2Status)status;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    fw_log(INSTANCE(c), FW_ERROR, "fmi2GetDirectionalDerivative is not provided");
    return fmi2Error;
}

/* ---- co-simulation ---------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log(INSTANCE(c), FW_ERROR, "fmi2SetRealInputDerivatives is not supported (inputs are held)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log(INSTANCE(c), FW_ERROR, "fmi2GetRealOutputDerivatives is not supported");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)fw_do_step(INSTANCE(c), "fmi2DoStep", currentCommunicationPoint, communicationStepSize,
                                  NULL);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    fw_log(INSTANCE(c), FW_ERROR, "fmi2CancelStep: steps are synchronous, nothing to cancel");
    return fmi2Error;
}

/* Steps are synchronous: what a step returned is known at once, there is never a pending status. */
static fmi2Status no_status(fmi2Component c, const char *function) {
    fw_log(INSTANCE(c), FW_DISCARD, "%s: steps are synchronous; no asynchronous status", function);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStatus");
}

/* fmi2LastSuccessfulTime: the communication point reached, also by a step the model cut short. */
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (fw_check_state(INSTANCE(c), "fmi2GetRealStatus", FW_NOT_FATAL) != FW_OK) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = INSTANCE(c)->time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

/* fmi2Terminated: whether the model ended the simulation (fw_terminate_at). */
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (fw_check_state(INSTANCE(c), "fmi2GetBooleanStatus", FW_NOT_FATAL) != FW_OK) return fmi2Error;
    if (s == fmi2Terminated && value) {
        *value = INSTANCE(c)->terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
