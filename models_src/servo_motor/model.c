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
     * the L-stable SDIRK3 and the exact step (the default) have no such limit. solver_step is the
     * longest substep RK4 and SDIRK3 take; the exact step does not use it. */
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

/* The exact step (solver_method 3, the default; fmu_framework.h, model_exact_step). Over a doStep the
 * inputs u and w are held (FMI), so the applied voltage is constant and the circuit is linear with
 * constant coefficients: i(t + h) = i_ss + (i(t) - i_ss) e^(-R h / L), i_ss = (u_applied - k_emf w) / R.
 * Written as i + (i_ss - i) (1 - e^(-R h / L)) with 1 - e^(-a) = -expm1(-a): exact to rounding also for
 * h << L/R. The exponential is kept in the instance's cache for the step size (a master steps at one H):
 * recomputed whenever h, R or L differ from the ones it was computed for, so it is a pure function of its
 * key and results never depend on whether it was cached (an FMU state restored replays bit for bit). */
int model_exact_step(ModelInstance *m, double t, double h, double *x) {
    const ModelVariables *v = &m->v;
    FwStepCache *c = &m->step_cache;
    double i_ss;
    (void)t;
    if (!(c->valid && c->key[0] == h && c->key[1] == v->R && c->key[2] == v->L)) {
        c->key[0] = h;
        c->key[1] = v->R;
        c->key[2] = v->L;
        c->value[0] = -expm1(-v->R * h / v->L); /* 1 - e^(-R h / L) */
        c->valid = 1;
    }
    i_ss = (applied_voltage(v) - v->k_emf * v->w) / v->R;
    x[STATE_i] += (i_ss - x[STATE_i]) * c->value[0];
    return 1;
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
