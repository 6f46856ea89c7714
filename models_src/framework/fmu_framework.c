/* The instance of the shared framework, independent of the FMI version (see fmu_core.h): its start
 * values, its state machine and life cycle with the model's hooks in their order, the outputs a get
 * reads, logging. Get and set by value reference: fmu_access.c; the memory of String and Binary
 * variables: fmu_memory.c. C99. */
#include <math.h>
#include <stdarg.h>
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

/* ---- the instance ----------------------------------------------------------------------------- */

static FwStatus set_start_values(ModelInstance *m) {
    size_t k;
    memset(&m->v, 0, sizeof m->v);
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        void *field = fw_field(&m->v, info);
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
        else if (fw_int_backed(info->type)) *(int *)field = (int)info->start;
        /* the other types without start_data start at 0 (memset) */
    }
    return FW_OK;
}

/* Back to the instantiated state with the start values (instantiation and reset). */
static FwStatus start_over(ModelInstance *m) {
    fw_free_owned(&m->v);
    memset(&m->step_cache, 0, sizeof m->step_cache);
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

#if MODEL_ON_CALL
/* The model failed a call: the instance enters the error or fatal state. */
static FwStatus model_failed(ModelInstance *m, const char *function, FwStatus status, unsigned long errors_before) {
    if (m->errors_logged == errors_before)
        fw_log(m, status, "%s failed: the model reported %s", function,
               status == FW_FATAL ? "a fatal error" : "an error");
    m->state = status == FW_FATAL ? MODEL_FATAL : MODEL_ERROR;
    return status;
}

/* model_on_call, its status as the call carries it on (see fmu_framework.h). */
FwStatus fw_announce(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable) {
    const unsigned long errors_before = m->errors_logged;
    FwStatus status = model_on_call(m, call, function, variable);
    if (status >= FW_ERROR) return model_failed(m, function, status >= FW_FATAL ? FW_FATAL : FW_ERROR, errors_before);
    if (status == FW_DISCARD && call != FW_CALL_DO_STEP) status = FW_WARNING;
    return status;
}
#else
/* A model without the hook ([model] on_call = false): every call goes on. */
FwStatus fw_announce(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable) {
    (void)m;
    (void)call;
    (void)function;
    (void)variable;
    return FW_OK;
}
#endif

static int set_by_user(const VariableInfo *info) {
    return info->causality == CAUSALITY_PARAMETER || info->causality == CAUSALITY_INPUT ||
           info->initial == INITIAL_EXACT || info->initial == INITIAL_APPROX;
}

static FwStatus check_all_parameters(ModelInstance *m) {
    size_t k, e;
    /* before the table's range (whose max is 2 for a model without the exact step): the reason first */
    if (m->v.solver_method == SOLVER_EXACT && !MODEL_EXACT_STEP) {
        fw_log(m, FW_ERROR,
               "invalid value 3 for variable 'solver_method': this model has no exact step (its model.c defines "
               "no model_exact_step, its variables.toml does not say [solver] method = \"exact\"): 1 (RK4) or "
               "2 (SDIRK3) expected");
        return FW_ERROR;
    }
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        if (!set_by_user(info) || fw_owned(info)) continue;
        for (e = 0; e < info->n_elements; e++)
            if (fw_check_limits(m, info, fw_number_at(fw_field(&m->v, info), info->type, e)) != FW_OK)
                return FW_ERROR;
    }
    if (m->v.solver_method != SOLVER_RK4 && m->v.solver_method != SOLVER_SDIRK3 &&
        !(MODEL_EXACT_STEP && m->v.solver_method == SOLVER_EXACT)) {
        fw_log(m, FW_ERROR, "invalid value %d for variable 'solver_method': 1 (RK4), 2 (SDIRK3)%s expected",
               m->v.solver_method, MODEL_EXACT_STEP ? " or 3 (exact)" : "");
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
FwStatus fw_prepare_outputs(ModelInstance *m) {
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
                memcpy(fw_field(&m->v, info), fw_field(&computed, info),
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
    if (status == FW_OK) status = fw_announce(m, FW_CALL_INSTANTIATE, function, NULL);
    if (status >= FW_ERROR) fw_instance_free(m);
    return status;
}

void fw_instance_free(ModelInstance *m) {
    if (!m) return;
    fw_free_owned(&m->v);
    free(m->instance_name);
    free(m); /* the FMI layer's instance: m is its first member */
}

FwStatus fw_setup_experiment(ModelInstance *m, const char *function, double start_time, int stop_time_defined,
                             double stop_time) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_INSTANTIATED)) != FW_OK) return FW_ERROR;
    status = fw_announce(m, FW_CALL_SETUP_EXPERIMENT, function, NULL);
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
    status = fw_announce(m, FW_CALL_ENTER_INITIALIZATION, function, NULL);
    if (status >= FW_ERROR) return status;
    m->state = MODEL_INITIALIZATION_MODE;
    m->outputs_stale = 1;
    return status;
}

FwStatus fw_exit_initialization(ModelInstance *m, const char *function) {
    FwStatus status;
    if (fw_check_state(m, function, FW_ST(MODEL_INITIALIZATION_MODE)) != FW_OK) return FW_ERROR;
    status = fw_announce(m, FW_CALL_EXIT_INITIALIZATION, function, NULL);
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
    status = fw_announce(m, FW_CALL_DO_STEP, function, NULL);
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
    status = fw_announce(m, FW_CALL_TERMINATE, function, NULL);
    if (status >= FW_ERROR) return status;
    m->state = MODEL_TERMINATED;
    return status;
}

FwStatus fw_reset(ModelInstance *m, const char *function) {
    if (fw_check_state(m, function, FW_NOT_FATAL) != FW_OK) return FW_ERROR;
    return start_over(m);
}
