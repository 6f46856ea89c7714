/* Fmi3Types equations for the shared framework; specification: Fmi3Types.mo.
 * Every FMI 3.0 scalar type fed through, Float64 arrays, and the faults of fail_phase, terminate_time
 * and nonfinite_time (those of TypesFeedthrough, at the FMI 3.0 calls: README.md). */
#include <math.h>
#include <string.h>
#include "fmu_framework.h"

enum {
    FAIL_NONE,
    FAIL_ENTER_INITIALIZATION,
    FAIL_EXIT_INITIALIZATION,
    FAIL_DO_STEP,
    FAIL_GET_FLOAT64,
    FAIL_SET_FLOAT64_INPUT,
    FAIL_TERMINATE,
    FAIL_DO_STEP_FATAL,
    FAIL_EXPERIMENT /* the experiment part of fmi3EnterInitializationMode: FMI 2.0's fmi2SetupExperiment */
};

#define FAIL_INSTANTIATE_PREFIX "fail_instantiate"

FwStatus model_check_parameters(ModelInstance *m) {
    (void)m; /* fail_phase in [0, 8] is checked by the table; any gain or time will do */
    return FW_OK;
}

void model_initialize(ModelInstance *m) { fw_terminate_at(m, m->v.terminate_time, "terminate_time reached"); }

void model_begin_step(ModelInstance *m) { (void)m; }

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    (void)m; /* no states */
    (void)t;
    (void)x;
    (void)dx;
}

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    int i, j;
    v->float64_out = fw_time_reached(t, v->nonfinite_time) ? NAN : v->float64_in;
    v->float32_out = v->float32_in;
    v->int8_out = v->int8_in;
    v->uint8_out = v->uint8_in;
    v->int16_out = v->int16_in;
    v->uint16_out = v->uint16_in;
    v->int32_out = v->int32_in;
    v->uint32_out = v->uint32_in;
    v->int64_out = v->int64_in;
    v->uint64_out = v->uint64_in;
    v->boolean_out = v->boolean_in;
    fw_set_string(m, &v->string_out, v->string_in);
    fw_set_binary(m, &v->binary_out, v->binary_in.data, v->binary_in.size);
    v->enum_out = v->enum_in;
    for (i = 0; i < 3; i++) v->vector_out[i] = 2.0 * v->vector_in[i];
    for (i = 0; i < 2; i++)
        for (j = 0; j < 2; j++) v->matrix_out[i][j] = (double)(2 * i + j + 1) * v->matrix_gain;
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
        if (v->fail_phase == FAIL_EXPERIMENT) return injected(m, FW_ERROR, function, NULL, " (its experiment)");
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
        break;
    case FW_CALL_GET:
        if (v->fail_phase == FAIL_GET_FLOAT64 && from_fail_time && variable->type == TYPE_REAL)
            return injected(m, FW_ERROR, function, variable, " (from fail_time)");
        break;
    case FW_CALL_SET:
        if (v->fail_phase == FAIL_SET_FLOAT64_INPUT && from_fail_time && variable->type == TYPE_REAL &&
            variable->causality == CAUSALITY_INPUT)
            return injected(m, FW_ERROR, function, variable, " (from fail_time)");
        break;
    case FW_CALL_TERMINATE:
        if (v->fail_phase == FAIL_TERMINATE) return injected(m, FW_ERROR, function, NULL, "");
        break;
    }
    return FW_OK;
}
