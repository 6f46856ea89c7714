/* ServoMotor equations for the shared framework; specification: ServoMotor.mo. */
#include <math.h>
#include "fmu_framework.h"

static double applied_voltage(const ModelVariables *v) { return fmin(fmax(v->u, -v->u_max), v->u_max); }

/* Explicit RK4 is stable on the negative real axis for h lambda >= -2.785 (where |1 + z + z^2/2 + z^3/6 +
 * z^4/24| = 1; Hairer & Wanner, Solving Ordinary Differential Equations II, sec. IV.2) */
#define RK4_REAL_STABILITY 2.785293563405282

FwStatus model_check_parameters(ModelInstance *m) {
    const ModelVariables *v = &m->v;
    /* R, L, k_t, k_emf and u_max are range-checked by the table. The armature circuit has the one
     * eigenvalue -R/L: RK4 diverges on substeps beyond 2.785 L/R (a 1 ms substep gave i = -2e97 A);
     * the L-stable SDIRK3 has no such limit. solver_step is the longest substep the FMU takes. */
    if (v->solver_method == SOLVER_RK4 && v->solver_step * v->R / v->L > RK4_REAL_STABILITY) {
        fw_log(m, FW_ERROR,
               "invalid value %g for variable 'solver_step' [s]: explicit RK4 (solver_method 1) is unstable on "
               "substeps above 2.785 L/R = %g s (the armature's electrical time constant L/R = %g H / %g Ohm = "
               "%g s); take a shorter solver_step or the L-stable SDIRK3 (solver_method 2)",
               v->solver_step, RK4_REAL_STABILITY * v->L / v->R, v->L, v->R, v->L / v->R);
        return FW_ERROR;
    }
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
