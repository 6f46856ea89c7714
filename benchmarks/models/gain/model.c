/* Gain equations for the shared framework; specification: Gain.mo. No states. */
#include "fmu_framework.h"

FwStatus model_check_parameters(ModelInstance *m) {
    (void)m;
    return FW_OK;
}

void model_initialize(ModelInstance *m) { (void)m; }

void model_begin_step(ModelInstance *m) { (void)m; }

void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx) {
    (void)m; /* no states: never called with any */
    (void)t;
    (void)x;
    (void)dx;
}

void model_after_substep(ModelInstance *m, double t) {
    (void)m;
    (void)t;
}

void model_update_outputs(ModelInstance *m, double t) {
    (void)t;
    m->v.y = m->v.k * m->v.u;
}
