/* Mass equations for the shared framework; specification: Mass.mo. */
#include "fmu_framework.h"

FwStatus model_check_parameters(ModelInstance *m) {
    (void)m; /* the mass is checked > 0 by the table */
    return FW_OK;
}

void model_initialize(ModelInstance *m) {
    m->v.x = m->v.x0;
    m->v.v = m->v.v0;
}

void model_begin_step(ModelInstance *m) { (void)m; /* nothing depends on the inputs alone */ }

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    const ModelVariables *p = &m->v; /* p->m is the mass parameter, p->f the input force */
    (void)t;
    dx[STATE_x] = x[STATE_v];
    dx[STATE_v] = p->f / p->m;
}

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    (void)m; /* the outputs x and v are the states themselves */
    (void)t;
}
