/* TypesFeedthrough equations for the shared framework; specification: TypesFeedthrough.mo.
 * Every type fed through, der(x) = -x, and the faults of fail_phase, terminate_time and nonfinite_time. */
#include <math.h>
#include <signal.h>
#include <string.h>
#include "fmu_framework.h"

enum {
    FAIL_NONE,
    FAIL_ENTER_INITIALIZATION,
    FAIL_EXIT_INITIALIZATION,
    FAIL_DO_STEP,
    FAIL_GET_REAL,
    FAIL_SET_REAL_INPUT,
    FAIL_TERMINATE,
    FAIL_DO_STEP_FATAL,
    FAIL_SETUP_EXPERIMENT,
    FAIL_DO_STEP_CRASH
};

#define FAIL_INSTANTIATE_PREFIX "fail_instantiate"

FwStatus model_check_parameters(ModelInstance *m) {
    (void)m; /* fail_phase in [0, 9] is checked by the table; any Real gain or time will do */
    return FW_OK;
}

/* x keeps its start value, the table's or the one set before (initial = "exact"). */
void model_initialize(ModelInstance *m) { fw_terminate_at(m, m->v.terminate_time, "terminate_time reached"); }

void model_begin_step(ModelInstance *m) { (void)m; }

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    (void)m;
    (void)t;
    dx[STATE_x] = -x[STATE_x];
}

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    v->real_out = fw_time_reached(t, v->nonfinite_time) ? NAN : v->real_in * v->real_gain;
    /* unsigned arithmetic wraps where int would overflow (undefined) */
    v->int_out = (int)((unsigned int)v->int_in + (unsigned int)v->int_offset);
    v->bool_out = (v->bool_in != 0) != (v->bool_invert != 0);
    fw_set_string_concat(m, &v->string_out, v->string_prefix, v->string_in);
    v->enum_out = v->enum_in;
    v->enum_param_out = v->enum_param;
    v->x_out = v->x;
    v->counter = (int)m->steps_completed;
}

/* Log which call failed, of which variable, when and why; return the failure. */
static FwStatus injected(ModelInstance *m, FwStatus status, const char *function, const VariableInfo *variable,
                         const char *what) {
    fw_log(m, status, "%s%s%s%s fails at t = %g s: fault injected by fail_phase = %d%s", function,
           variable ? " of '" : "", variable ? variable->name : "", variable ? "'" : "", m->time, m->v.fail_phase,
           what);
    return status;
}

/* The faults: each phase fails its one call; those "from fail_time" only in step mode, from the
 * communication point fail_time on. */
FwStatus model_on_call(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable) {
    const ModelVariables *v = &m->v;
    const int from_fail_time = m->state == MODEL_STEP_MODE && fw_time_reached(m->time, v->fail_time);
    switch (call) {
    case FW_CALL_INSTANTIATE:
        if (strncmp(m->instance_name, FAIL_INSTANTIATE_PREFIX, strlen(FAIL_INSTANTIATE_PREFIX)) == 0) {
            fw_log(m, FW_ERROR, "%s fails: fault injected by the instance name '%s' (it starts with '%s')", function,
                   m->instance_name, FAIL_INSTANTIATE_PREFIX);
            return FW_ERROR;
        }
        break;
    case FW_CALL_SETUP_EXPERIMENT:
        if (v->fail_phase == FAIL_SETUP_EXPERIMENT) return injected(m, FW_ERROR, function, NULL, "");
        break;
    case FW_CALL_ENTER_INITIALIZATION:
        if (v->fail_phase == FAIL_ENTER_INITIALIZATION) return injected(m, FW_ERROR, function, NULL, "");
        break;
    case FW_CALL_EXIT_INITIALIZATION:
        if (v->fail_phase == FAIL_EXIT_INITIALIZATION) return injected(m, FW_ERROR, function, NULL, "");
        break;
    case FW_CALL_DO_STEP:
        if (v->fail_phase == FAIL_DO_STEP && from_fail_time)
            return injected(m, FW_ERROR, function, NULL, " (from fail_time)");
        if (v->fail_phase == FAIL_DO_STEP_FATAL && from_fail_time)
            return injected(m, FW_FATAL, function, NULL, " (from fail_time, fatal)");
        if (v->fail_phase == FAIL_DO_STEP_CRASH && from_fail_time) {
            injected(m, FW_FATAL, function, NULL, " (from fail_time: a segmentation fault)");
            raise(SIGSEGV); /* what a native bug does to its process */
        }
        break;
    case FW_CALL_GET:
        if (v->fail_phase == FAIL_GET_REAL && from_fail_time && variable->type == TYPE_REAL)
            return injected(m, FW_ERROR, function, variable, " (from fail_time)");
        break;
    case FW_CALL_SET:
        if (v->fail_phase == FAIL_SET_REAL_INPUT && from_fail_time && variable->type == TYPE_REAL &&
            variable->causality == CAUSALITY_INPUT)
            return injected(m, FW_ERROR, function, variable, " (from fail_time)");
        break;
    case FW_CALL_TERMINATE:
        if (v->fail_phase == FAIL_TERMINATE) return injected(m, FW_ERROR, function, NULL, "");
        break;
    }
    return FW_OK;
}
