/* ServoMotor equations for the shared framework; specification: ServoMotor.mo. */
#include <math.h>
#include "fmu_framework.h"

static double applied_voltage(const ModelVariables *v) { return fmin(fmax(v->u, -v->u_max), v->u_max); }

FwStatus model_check_parameters(ModelInstance *m) {
    (void)m; /* R, L, k_t, k_emf and u_max are checked > 0 by the table */
    return FW_OK;
}

void model_initialize(ModelInstance *m) { m->v.i = m->v.i_start; }

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    const ModelVariables *v = &m->v;
    (void)t;
    dx[STATE_i] = (applied_voltage(v) - v->R * x[STATE_i] - v->k_emf * v->w) / v->L;
}

void model_begin_step(ModelInstance *m) { (void)m; /* nothing depends on the inputs alone */ }

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    ModelVariables *v = &m->v;
    (void)t;
    v->u_applied = applied_voltage(v);
    v->tau = v->k_t * v->i;
}
