/* The instance of the shared framework, independent of the FMI version (see fmu_core.h): its state
 * machine, get/set of every type with checks (the memory of String and Binary variables: fmu_memory.c).
 * C99. */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

/* ---- small helpers ---------------------------------------------------------------------------- */

void fw_log(const ModelInstance *m, FwStatus status, const char *fmt, ...) {
    static const char *categories[] = {"logDebug", "logWarning", "logDiscard", "logError", "logFatal"};
    char message[1024];
    va_list args;
    if (!m || !m->log_message) return;
    /* counted so that a failure nobody explained gets a message (model_failed); the instance itself
     * is never const, only the view a hook has of it */
    if (status >= FW_ERROR) ((ModelInstance *)m)->errors_logged++;
    if (status == FW_OK && !m->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    m->log_message(m, status, categories[status <= FW_FATAL ? status : FW_FATAL], message);
}

double fw_smooth_sign(double x, double scale) { return tanh(x / scale); }

FwStatus fw_invalid(const ModelInstance *m, const char *name, double value, const char *expected) {
    fw_log(m, FW_ERROR, "invalid value %g for variable '%s': %s", value, name, expected);
    return FW_ERROR;
}

double fw_time_tolerance(double t) { return 1e-9 * fmax(1.0, fabs(t)); }

int fw_time_reached(double t, double t_event) { return t >= t_event - fw_time_tolerance(t_event); }

void fw_terminate_at(ModelInstance *m, double t_end, const char *reason) {
    m->end_time = t_end;
    snprintf(m->end_reason, sizeof m->end_reason, "%s", reason ? reason : "");
}

static FwStatus worst(FwStatus a, FwStatus b) { return a > b ? a : b; }

static void *field_at(ModelVariables *v, const VariableInfo *info) { return (char *)v + info->offset; }

size_t fw_member_size(VariableType type) {
    switch (type) {
    case TYPE_REAL: return sizeof(double);
    case TYPE_FLOAT32: return sizeof(float);
    case TYPE_INT8: case TYPE_UINT8: return 1;
    case TYPE_INT16: case TYPE_UINT16: return 2;
    case TYPE_UINT32: return 4;
    case TYPE_INT64: case TYPE_UINT64: return 8;
    case TYPE_STRING: return sizeof(const char *);
    case TYPE_BINARY: return sizeof(FwBinary);
    default: return sizeof(int); /* Integer, Boolean, Enumeration */
    }
}

static int int_backed(VariableType type) {
    return type == TYPE_INTEGER || type == TYPE_BOOLEAN || type == TYPE_ENUMERATION;
}

static int floating(VariableType type) { return type == TYPE_REAL || type == TYPE_FLOAT32; }

/* Element k of a numeric member as a number (for the limit checks). */
static double number_at(const void *field, VariableType type, size_t k) {
    switch (type) {
    case TYPE_REAL: return ((const double *)field)[k];
    case TYPE_FLOAT32: return ((const float *)field)[k];
    case TYPE_INT8: return ((const int8_t *)field)[k];
    case TYPE_UINT8: return ((const uint8_t *)field)[k];
    case TYPE_INT16: return ((const int16_t *)field)[k];
    case TYPE_UINT16: return ((const uint16_t *)field)[k];
    case TYPE_UINT32: return ((const uint32_t *)field)[k];
    case TYPE_INT64: return (double)((const int64_t *)field)[k];
    case TYPE_UINT64: return (double)((const uint64_t *)field)[k];
    default: return ((const int *)field)[k];
    }
}

/* "'name' [unit]", or "'name'" for a variable without a unit: how messages name a variable. */
static const char *named(const VariableInfo *info, char *buffer, size_t size) {
    if (info->unit[0]) snprintf(buffer, size, "'%s' [%s]", info->name, info->unit);
    else snprintf(buffer, size, "'%s'", info->name);
    return buffer;
}

/* ---- the instance ----------------------------------------------------------------------------- */

static FwStatus set_start_values(ModelInstance *m) {
    size_t k;
    memset(&m->v, 0, sizeof m->v);
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        void *field = field_at(&m->v, info);
        if (fw_owned(info)) {
            const FwBinary *binary = (const FwBinary *)info->start_data;
            const char *text = info->start_string ? info->start_string : "";
            if (!(binary ? fw_owned_assign(&m->v, info, binary->data, binary->size)
                         : fw_owned_assign(&m->v, info, (const unsigned char *)text, strlen(text)))) {
                fw_out_of_memory(m, "start values");
                return FW_FATAL;
            }
        } else if (info->start_data)
            memcpy(field, info->start_data, fw_member_size(info->type) * info->n_elements);
        else if (info->type == TYPE_REAL) *(double *)field = info->start;
        else if (int_backed(info->type)) *(int *)field = (int)info->start;
        /* the other types without start_data start at 0 (memset) */
    }
    return FW_OK;
}

/* Back to the instantiated state with the start values (instantiation and reset). */
static FwStatus start_over(ModelInstance *m) {
    fw_free_owned(&m->v);
    m->time = m->start_time = m->stop_time = 0.0;
    m->stop_time_defined = 0;
    m->end_time = INFINITY;
    m->end_reason[0] = '\0';
    m->terminated = 0;
    m->steps_completed = 0;
    m->outputs_stale = 1;
    m->state = MODEL_INSTANTIATED;
    return set_start_values(m);
}

FwStatus fw_check_state(ModelInstance *m, const char *function, unsigned int allowed) {
    static const char *names[] = {"instantiated",       "initialization mode", "step mode", "step discarded",
                                  "ended by the model", "terminated",          "error",     "fatal"};
    if (!m) return FW_ERROR;
    if (!(allowed & FW_ST(m->state))) {
        fw_log(m, FW_ERROR, "%s must not be called in state '%s'", function, names[m->state]);
        return FW_ERROR;
    }
    return FW_OK;
}

/* The model failed a call: the instance enters the error or fatal state. */
static FwStatus model_failed(ModelInstance *m, const char *function, FwStatus status, unsigned long errors_before) {
    if (m->errors_logged == errors_before)
        fw_log(m, status, "%s failed: the model reported %s", function,
               status == FW_FATAL ? "a fatal error" : "an error");
    m->state = status == FW_FATAL ? MODEL_FATAL : MODEL_ERROR;
    return status;
}

/* model_on_call, its status as the call carries it on (see fmu_framework.h). */
static FwStatus announce(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable) {
    const unsigned long errors_before = m->errors_logged;
    FwStatus status = model_on_call(m, call, function, variable);
    if (status >= FW_ERROR) return model_failed(m, function, status >= FW_FATAL ? FW_FATAL : FW_ERROR, errors_before);
    if (status == FW_DISCARD && call != FW_CALL_DO_STEP) status = FW_WARNING;
    return status;
}

/* A value-reference is the variable's row in the table; check it and its type (see FwAccess). */
static const VariableInfo *lookup(ModelInstance *m, unsigned int vr, const FwAccess *access, const char *function) {
    const VariableInfo *info;
    if (access->time && vr == FW_VR_TIME && access->type != TYPE_REAL) {
        fw_log(m, FW_ERROR, "%s: variable 'time' (value reference %u) is not of type %s", function, vr,
               access->type_name);
        return NULL;
    }
    if (vr >= N_VARIABLES) {
        fw_log(m, FW_ERROR, "%s: unknown value reference %u", function, vr);
        return NULL;
    }
    info = &fw_variables[vr];
    if (info->type != access->type && !(access->enumerations && info->type == TYPE_ENUMERATION)) {
        fw_log(m, FW_ERROR, "%s: variable '%s' (value reference %u) is not of type %s", function, info->name, vr,
               access->type_name);
        return NULL;
    }
    return info;
}

static FwStatus check_limits(ModelInstance *m, const VariableInfo *info, double value) {
    char name[160];
    if (value != value || (floating(info->type) && !isfinite(value))) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: not a finite number", value,
               named(info, name, sizeof name));
        return FW_ERROR;
    }
    if (info->positive && !(value > 0.0)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: must be > 0", value, named(info, name, sizeof name));
        return FW_ERROR;
    }
    if ((info->has_min && value < info->min) || (info->has_max && value > info->max)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: must lie in [%g, %g]", value,
               named(info, name, sizeof name), info->has_min ? info->min : -DBL_MAX,
               info->has_max ? info->max : DBL_MAX);
        return FW_ERROR;
    }
    return FW_OK;
}

/* May this variable be set now? FMI 2.0, section 4.2.4 (FMI 3.0, 2.3.2-2.3.4 the same): inputs
 * always; fixed parameters before the end of initialization; tunable parameters also in step mode; a
 * variable with initial exact before the end of initialization, with initial approx before
 * initialization; outputs and others never. */
static FwStatus check_settable(ModelInstance *m, const VariableInfo *info) {
    int settable;
    const char *when;
    if (info->causality == CAUSALITY_INPUT) return FW_OK;
    if (info->causality == CAUSALITY_PARAMETER) {
        settable = m->state != MODEL_STEP_MODE || info->variability == VARIABILITY_TUNABLE;
        when = "after initialization (it is a fixed parameter)";
    } else if (info->initial == INITIAL_EXACT) {
        settable = m->state != MODEL_STEP_MODE;
        when = "after initialization (its start value is set before)";
    } else if (info->initial == INITIAL_APPROX) {
        settable = m->state == MODEL_INSTANTIATED;
        when = "once initialization has begun (its start value is an initial guess)";
    } else {
        settable = 0;
        when = "(it is computed by the model)";
    }
    if (!settable) {
        fw_log(m, FW_ERROR, "variable '%s' cannot be set %s", info->name, when);
        return FW_ERROR;
    }
    return FW_OK;
}

static int set_by_user(const VariableInfo *info) {
    return info->causality == CAUSALITY_PARAMETER || info->causality == CAUSALITY_INPUT ||
           info->initial == INITIAL_EXACT || info->initial == INITIAL_APPROX;
}

static FwStatus check_all_parameters(ModelInstance *m) {
    size_t k, e;
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        if (!set_by_user(info) || fw_owned(info)) continue;
        for (e = 0; e < info->n_elements; e++)
            if (check_limits(m, info, number_at(field_at(&m->v, info), info->type, e)) != FW_OK) return FW_ERROR;
    }
    if (m->v.solver_method != SOLVER_RK4 && m->v.solver_method != SOLVER_SDIRK3) {
        fw_log(m, FW_ERROR, "invalid value %d for variable 'solver_method': 1 (RK4) or 2 (SDIRK3) expected",
               m->v.solver_method);
        return FW_ERROR;
    }
    return model_check_parameters(m) == FW_OK ? FW_OK : FW_ERROR;
}

static FwStatus refresh_outputs(ModelInstance *m) {
    model_update_outputs(m, m->time);
    m->outputs_stale = 0;
    return m->state == MODEL_FATAL ? FW_FATAL : FW_OK;
}

/* Outputs for a get. In step mode with feed-through they follow the inputs set since. Before the
 * end of initialization they are computed from the values set so far without committing: only the
 * outputs and calculated parameters are kept (a model assigns no other String or Binary, so the
 * struct copy's pointers stay valid). */
static FwStatus prepare_outputs(ModelInstance *m) {
    if (!m->outputs_stale) return FW_OK;
    if (m->state == MODEL_INITIALIZATION_MODE || m->state == MODEL_INSTANTIATED) {
        ModelVariables saved = m->v, computed;
        const double end_time = m->end_time; /* model_initialize may set it (fw_terminate_at) */
        char end_reason[sizeof m->end_reason];
        size_t k;
        memcpy(end_reason, m->end_reason, sizeof end_reason);
        if (check_all_parameters(m) != FW_OK) return FW_ERROR;
        model_initialize(m);
        model_update_outputs(m, m->time);
        computed = m->v;
        m->v = saved;
        m->end_time = end_time;
        memcpy(m->end_reason, end_reason, sizeof end_reason);
        for (k = 0; k < N_VARIABLES; k++) {
            const VariableInfo *info = &fw_variables[k];
            if (info->causality == CAUSALITY_OUTPUT || info->causality == CAUSALITY_CALCULATED_PARAMETER)
                memcpy(field_at(&m->v, info), field_at(&computed, info),
                       fw_member_size(info->type) * info->n_elements);
        }
        return m->state == MODEL_FATAL ? FW_FATAL : FW_OK;
    }
    if (m->state == MODEL_STEP_MODE && MODEL_FEEDTHROUGH) return refresh_outputs(m);
    return FW_OK;
}

/* ---- life cycle ------------------------------------------------------------------------------- */

FwStatus fw_instance_init(ModelInstance *m, const char *function, const char *instance_name,
                          FwLogMessage log_message, int logging_on) {
    FwStatus status;
    size_t n = strlen(instance_name ? instance_name : "") + 1;
    m->log_message = log_message;
    m->logging_on = logging_on;
    m->instance_name = (char *)malloc(n);
    if (m->instance_name) memcpy(m->instance_name, instance_name ? instance_name : "", n);
    status = m->instance_name ? start_over(m) : FW_FATAL;
    if (status == FW_OK) status = announce(m, FW_CALL_INSTANTIATE, function, NULL);
    if (status >= FW_ERROR) fw_instance_release(m);
    return status;
}

void fw_instance_release(ModelInstance *m) {
    fw_free_owned(&m->v);
    free(m->instance_name);
    m->instance_name = NULL;
}

FwStatus fw_setup_experiment(ModelInstance *m, const char *function, double start_time, int stop_time_defined,
                             double stop_time) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_INSTANTIATED)) != FW_OK) return FW_ERROR;
    status = announce(m, FW_CALL_SETUP_EXPERIMENT, function, NULL);
    if (status >= FW_ERROR) return status;
    m->start_time = start_time;
    m->time = start_time;
    m->stop_time = stop_time;
    m->stop_time_defined = stop_time_defined;
    return status;
}

FwStatus fw_enter_initialization(ModelInstance *m, const char *function) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_INSTANTIATED)) != FW_OK) return FW_ERROR;
    status = announce(m, FW_CALL_ENTER_INITIALIZATION, function, NULL);
    if (status >= FW_ERROR) return status;
    m->state = MODEL_INITIALIZATION_MODE;
    m->outputs_stale = 1;
    return status;
}

FwStatus fw_exit_initialization(ModelInstance *m, const char *function) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_INITIALIZATION_MODE)) != FW_OK) return FW_ERROR;
    status = announce(m, FW_CALL_EXIT_INITIALIZATION, function, NULL);
    if (status >= FW_ERROR) return status;
    if (check_all_parameters(m) != FW_OK) {
        m->state = MODEL_ERROR;
        return FW_ERROR;
    }
    model_initialize(m);
    if (refresh_outputs(m) != FW_OK) return FW_FATAL;
    m->state = MODEL_STEP_MODE;
    return status;
}

FwStatus fw_do_step(ModelInstance *m, const char *function, double t, double h, int *ended) {
    FwStatus status;
    double target = t + h, reached = t;
    int cut_short;
    if (ended) *ended = 0;
    if (fw_check_state(m, function, FW_ST(MODEL_STEP_MODE)) != FW_OK) return FW_ERROR;
    if (!(h > 0.0) || !isfinite(h)) {
        fw_log(m, FW_ERROR, "%s: communication step size %g s must be > 0", function, h);
        return FW_ERROR;
    }
    if (!(fabs(t - m->time) <= fw_time_tolerance(m->time))) {
        fw_log(m, FW_ERROR, "%s: communication point %.12g s differs from the FMU's time %.12g s", function, t,
               m->time);
        return FW_ERROR;
    }
    status = announce(m, FW_CALL_DO_STEP, function, NULL);
    if (status >= FW_ERROR) return status;
    if (status == FW_DISCARD) {
        if (!ended) m->state = MODEL_STEP_DISCARDED; /* FMI 3.0: the instance as before the call */
        return status;
    }
    model_begin_step(m);
    if (m->end_time < target - fw_time_tolerance(target)) { /* the model ends the simulation within the step */
        target = m->end_time > t ? m->end_time : t;
        if (target > t && fw_integrate(m, t, target - t, target, &reached) != FW_OK) {
            m->state = MODEL_ERROR;
            return FW_ERROR;
        }
    } else if (fw_integrate(m, t, h, t + h, &reached) != FW_OK) {
        m->state = MODEL_ERROR;
        return FW_ERROR;
    }
    cut_short = m->end_time < t + h - fw_time_tolerance(t + h);
    if (!cut_short) m->steps_completed++;
    m->time = reached;
    if (refresh_outputs(m) != FW_OK) return FW_FATAL;
    if (cut_short) {
        m->terminated = 1;
        m->state = ended ? MODEL_ENDED : MODEL_STEP_DISCARDED;
        if (ended) *ended = 1;
        fw_log(m, ended ? FW_OK : FW_DISCARD,
               "%s: the model ends the simulation at t = %.9g s (%s): the step to %.9g s stops there", function,
               m->time, m->end_reason, t + h);
        return ended ? status : FW_DISCARD;
    }
    return status;
}

FwStatus fw_terminate(ModelInstance *m, const char *function) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_STEP_MODE) | FW_ST(MODEL_STEP_DISCARDED) | FW_ST(MODEL_ENDED)) !=
        FW_OK)
        return FW_ERROR;
    status = announce(m, FW_CALL_TERMINATE, function, NULL);
    if (status >= FW_ERROR) return status;
    m->state = MODEL_TERMINATED;
    return status;
}

FwStatus fw_reset(ModelInstance *m, const char *function) {
    if (fw_check_state(m, function, FW_NOT_FATAL) != FW_OK) return FW_ERROR;
    return start_over(m);
}

/* ---- get and set ------------------------------------------------------------------------------ */

#define GET_STATES FW_NOT_FATAL
#define SET_STATES (FW_ST(MODEL_INSTANTIATED) | FW_ST(MODEL_INITIALIZATION_MODE) | FW_ST(MODEL_STEP_MODE))

/* The state, the arrays, and the number of values: each variable's elements (an unknown value
 * reference counts one; looking it up reports it). */
static FwStatus begin_access(ModelInstance *m, const char *function, unsigned int allowed, const FwAccess *access,
                             const unsigned int vr[], size_t nvr, const void *values, const void *sizes,
                             size_t n_values) {
    size_t k, total = 0;
    if (fw_check_state(m, function, allowed) != FW_OK) return FW_ERROR;
    if ((nvr > 0 && !vr) || (n_values > 0 && (!values || (access->type == TYPE_BINARY && !sizes)))) {
        fw_log(m, FW_ERROR, "%s: NULL array of value references or values", function);
        return FW_ERROR;
    }
    for (k = 0; k < nvr; k++) total += vr[k] < N_VARIABLES ? fw_variables[vr[k]].n_elements : 1;
    if (total != n_values) {
        fw_log(m, FW_ERROR, "%s: nValues = %zu, but the %zu value reference(s) given have %zu value(s)", function,
               n_values, nvr, total);
        return FW_ERROR;
    }
    return FW_OK;
}

/* The variable of a get, announced to the model; NULL when refused or failed (*status says). */
static const VariableInfo *get_one(ModelInstance *m, const char *function, unsigned int vr, const FwAccess *access,
                                   FwStatus *status) {
    const VariableInfo *info = lookup(m, vr, access, function);
    FwStatus announced;
    if (!info) {
        *status = FW_ERROR;
        return NULL;
    }
    announced = announce(m, FW_CALL_GET, function, info);
    *status = worst(*status, announced);
    return announced >= FW_ERROR ? NULL : info;
}

/* Element e of a variable's member into element j of the importer's array. */
static void load(const VariableInfo *info, const void *field, size_t e, const FwAccess *access, void *values,
                 size_t sizes[], size_t j) {
    if (int_backed(info->type)) {
        const int x = ((const int *)field)[e];
        if (access->int_as == FW_INT_AS_BOOL) ((bool *)values)[j] = x != 0;
        else if (access->int_as == FW_INT_AS_INT64) ((int64_t *)values)[j] = x;
        else ((int *)values)[j] = x;
    } else if (info->type == TYPE_BINARY) {
        ((const unsigned char **)values)[j] = ((const FwBinary *)field)[e].data;
        sizes[j] = ((const FwBinary *)field)[e].size;
    } else {
        const size_t size = fw_member_size(info->type);
        memcpy((char *)values + j * size, (const char *)field + e * size, size);
    }
}

FwStatus fw_get(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                void *values, size_t sizes[], size_t n_values) {
    FwStatus status = begin_access(m, function, GET_STATES, access, vr, nvr, values, sizes, n_values);
    size_t k, e, at = 0;
    if (status == FW_OK) status = prepare_outputs(m);
    for (k = 0; k < nvr && status < FW_ERROR; k++) {
        const VariableInfo *info;
        if (access->time && vr[k] == FW_VR_TIME && access->type == TYPE_REAL) {
            ((double *)values)[at++] = m->time;
            continue;
        }
        info = get_one(m, function, vr[k], access, &status);
        if (!info) break;
        for (e = 0; e < info->n_elements; e++) load(info, field_at(&m->v, info), e, access, values, sizes, at + e);
        at += info->n_elements;
    }
    return status;
}

/* One value of a variable's member type. */
typedef union {
    double f64;
    float f32;
    int8_t i8;
    uint8_t u8;
    int16_t i16;
    uint16_t u16;
    int i;
    uint32_t u32;
    int64_t i64;
    uint64_t u64;
    const char *s;
    FwBinary binary;
} Element;

/* Element j of the importer's array as the variable's member type; 0 when it does not fit (an Int64
 * for an Enumeration, whose member is an int). */
static int fetch(const VariableInfo *info, const FwAccess *access, const void *values, const size_t sizes[],
                 size_t j, Element *x) {
    if (int_backed(info->type)) {
        if (access->int_as == FW_INT_AS_BOOL) x->i = ((const bool *)values)[j] ? 1 : 0;
        else if (access->int_as == FW_INT_AS_INT64) {
            const int64_t y = ((const int64_t *)values)[j];
            if (y < INT_MIN || y > INT_MAX) return 0;
            x->i = (int)y;
        } else x->i = ((const int *)values)[j];
        if (info->type == TYPE_BOOLEAN) x->i = x->i != 0;
    } else if (info->type == TYPE_BINARY) {
        x->binary.data = ((const unsigned char *const *)values)[j];
        x->binary.size = sizes[j];
    } else memcpy(x, (const char *)values + j * fw_member_size(info->type), fw_member_size(info->type));
    return 1;
}

/* Store a String or Binary value (a scalar): the instance's own copy; *previous the old value, for
 * the caller to free or put back. */
static FwStatus store_owned(ModelInstance *m, const VariableInfo *info, const Element *x, Element *previous) {
    void *field = field_at(&m->v, info);
    const unsigned char *data = info->type == TYPE_BINARY ? x->binary.data : (const unsigned char *)x->s;
    memcpy(previous, field, fw_member_size(info->type));
    if (!fw_owned_assign(&m->v, info, data, info->type == TYPE_BINARY ? x->binary.size : strlen(x->s))) {
        memcpy(field, previous, fw_member_size(info->type));
        fw_out_of_memory(m, info->type == TYPE_BINARY ? "a Binary variable" : "a String variable");
        return FW_FATAL;
    }
    return FW_OK;
}

/* Store the values of one variable (an array whole) from element `at` of the importer's array. In step
 * mode each is checked at once: against the table's limits, and a tunable parameter also by
 * model_check_parameters (refused: the old value stays). Before, the checks wait for the end of
 * initialization, where every parameter is checked together. */
static FwStatus set_one(ModelInstance *m, const char *function, const FwAccess *access, unsigned int vr,
                        const void *values, const size_t sizes[], size_t at) {
    const VariableInfo *info;
    const size_t size = vr < N_VARIABLES ? fw_member_size(fw_variables[vr].type) : 0;
    FwStatus status;
    Element x, previous;
    unsigned char *saved = NULL; /* an array parameter's values before, in step mode */
    void *field;
    size_t e;
    int recheck;
    if (access->time && vr == FW_VR_TIME && access->type == TYPE_REAL) {
        fw_log(m, FW_ERROR, "%s: the independent variable 'time' (value reference %u) cannot be set", function, vr);
        return FW_ERROR;
    }
    info = lookup(m, vr, access, function);
    if (!info || check_settable(m, info) != FW_OK) return FW_ERROR;
    for (e = 0; e < info->n_elements; e++) {
        char name[160];
        if (!fetch(info, access, values, sizes, at + e, &x)) {
            fw_log(m, FW_ERROR, "%s: invalid value %lld for variable %s: not an item's value", function,
                   (long long)((const int64_t *)values)[at + e], named(info, name, sizeof name));
            return FW_ERROR;
        }
        if ((info->type == TYPE_STRING && !x.s) || (info->type == TYPE_BINARY && !x.binary.data && x.binary.size)) {
            fw_log(m, FW_ERROR, "%s: NULL is no value for %s variable '%s'", function,
                   info->type == TYPE_STRING ? "String" : "Binary", info->name);
            return FW_ERROR;
        }
    }
    status = announce(m, FW_CALL_SET, function, info);
    if (status >= FW_ERROR) return status;
    field = field_at(&m->v, info);
    if (fw_owned(info)) {
        fetch(info, access, values, sizes, at, &x);
        if (store_owned(m, info, &x, &previous) != FW_OK) return FW_FATAL;
    } else {
        if (m->state == MODEL_STEP_MODE) {
            for (e = 0; e < info->n_elements; e++) {
                fetch(info, access, values, sizes, at + e, &x);
                if (check_limits(m, info, number_at(&x, info->type, 0)) != FW_OK) return FW_ERROR;
            }
        }
        if (info->n_elements == 1) memcpy(&previous, field, size);
        else if (m->state == MODEL_STEP_MODE && info->causality == CAUSALITY_PARAMETER) {
            saved = (unsigned char *)malloc(size * info->n_elements);
            if (!saved) {
                fw_out_of_memory(m, "setting an array");
                return FW_FATAL;
            }
            memcpy(saved, field, size * info->n_elements);
        }
        for (e = 0; e < info->n_elements; e++) {
            fetch(info, access, values, sizes, at + e, &x);
            memcpy((char *)field + e * size, &x, size);
        }
    }
    recheck = m->state == MODEL_STEP_MODE && info->causality == CAUSALITY_PARAMETER;
    if (recheck && model_check_parameters(m) != FW_OK) { /* refused: the old value stays */
        if (fw_owned(info)) {
            size_t n;
            free((void *)fw_owned_bytes(&m->v, info, &n));
            memcpy(field, &previous, size);
        } else memcpy(field, saved ? (const void *)saved : (const void *)&previous, size * info->n_elements);
        free(saved);
        return FW_ERROR;
    }
    free(saved);
    if (info->type == TYPE_STRING) free((void *)previous.s);
    else if (info->type == TYPE_BINARY) free((void *)previous.binary.data);
    m->outputs_stale = 1;
    return status;
}

FwStatus fw_set(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                const void *values, const size_t sizes[], size_t n_values) {
    FwStatus status = begin_access(m, function, SET_STATES, access, vr, nvr, values, sizes, n_values);
    size_t k, at = 0;
    for (k = 0; k < nvr && status < FW_ERROR; k++) {
        status = worst(status, set_one(m, function, access, vr[k], values, sizes, at));
        at += vr[k] < N_VARIABLES ? fw_variables[vr[k]].n_elements : 1;
    }
    return status;
}
