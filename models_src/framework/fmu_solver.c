/* The fixed-substep integrator of the shared framework (see fmu_core.h, fw_integrate): explicit RK4
 * or Alexander's L-stable SDIRK3 with simplified Newton, the substep the parameter `solver_step`; or
 * (solver_method 3) the model's own exact step over the whole span (model_exact_step). C99. */
#include <math.h>
#include <string.h>

#include "fmu_core.h"

extern const size_t fw_state_offsets[N_STATES_ALLOC];  /* generated: model_table.c */

#define NEWTON_MAX_ITER 12
#define MAX_SUBSTEP_HALVINGS 12

static void gather_states(const ModelInstance *m, double *x) {
    size_t k;
    for (k = 0; k < N_STATES; k++) x[k] = *(const double *)((const char *)&m->v + fw_state_offsets[k]);
}

static void scatter_states(ModelInstance *m, const double *x) {
    size_t k;
    for (k = 0; k < N_STATES; k++) *(double *)((char *)&m->v + fw_state_offsets[k]) = x[k];
}

static int all_finite(const double *x) {
    size_t k;
    for (k = 0; k < N_STATES; k++)
        if (!isfinite(x[k])) return 0;
    return 1;
}

static int rk4_step(const ModelInstance *m, double t, double h, double *x) {
    double k1[N_STATES_ALLOC], k2[N_STATES_ALLOC], k3[N_STATES_ALLOC], k4[N_STATES_ALLOC], z[N_STATES_ALLOC];
    size_t i;
    model_derivatives(m, t, x, k1);
    for (i = 0; i < N_STATES; i++) z[i] = x[i] + 0.5 * h * k1[i];
    model_derivatives(m, t + 0.5 * h, z, k2);
    for (i = 0; i < N_STATES; i++) z[i] = x[i] + 0.5 * h * k2[i];
    model_derivatives(m, t + 0.5 * h, z, k3);
    for (i = 0; i < N_STATES; i++) z[i] = x[i] + h * k3[i];
    model_derivatives(m, t + h, z, k4);
    for (i = 0; i < N_STATES; i++) x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return all_finite(x);
}

/* LU factorisation with partial pivoting of the n x n matrix a (row-major), in place. */
static int lu_factor(double *a, int *pivot, size_t n) {
    size_t i, j, k;
    for (k = 0; k < n; k++) {
        size_t p = k;
        for (i = k + 1; i < n; i++)
            if (fabs(a[i * n + k]) > fabs(a[p * n + k])) p = i;
        if (a[p * n + k] == 0.0) return 0;
        pivot[k] = (int)p;
        if (p != k)
            for (j = 0; j < n; j++) {
                double tmp = a[k * n + j];
                a[k * n + j] = a[p * n + j];
                a[p * n + j] = tmp;
            }
        for (i = k + 1; i < n; i++) {
            a[i * n + k] /= a[k * n + k];
            for (j = k + 1; j < n; j++) a[i * n + j] -= a[i * n + k] * a[k * n + j];
        }
    }
    return 1;
}

static void lu_solve(const double *a, const int *pivot, size_t n, double *b) {
    size_t i, j;
    for (i = 0; i < n; i++) {
        double tmp = b[pivot[i]];
        b[pivot[i]] = b[i];
        b[i] = tmp;
        for (j = 0; j < i; j++) b[i] -= a[i * n + j] * b[j];
    }
    for (i = n; i-- > 0;) {
        for (j = i + 1; j < n; j++) b[i] -= a[i * n + j] * b[j];
        b[i] /= a[i * n + i];
    }
}

/* Newton iteration matrix I - h*gamma*J, LU-factorised; reused over the substeps of one macro step
 * and refreshed when Newton fails to converge with it (or the substep changed). Work space only:
 * rebuilt at the start of every doStep, so results never depend on earlier steps' matrices. */
typedef struct {
    double lu[N_STATES_ALLOC * N_STATES_ALLOC];
    int pivot[N_STATES_ALLOC];
    double h;    /* substep it was built for; 0 = none */
    int fresh;   /* built at the current state */
} IterationMatrix;

static int build_iteration_matrix(const ModelInstance *m, double t, double h, const double *x, const double *f0,
                                  IterationMatrix *im) {
    static const double g = 0.43586652150845899942;
    double f1[N_STATES_ALLOC], xp[N_STATES_ALLOC];
    size_t i, j;
    const size_t n = N_STATES;
    for (j = 0; j < n; j++) {
        double dx = 1e-7 * fmax(fabs(x[j]), fw_state_nominals[j]);
        memcpy(xp, x, sizeof xp);
        xp[j] += dx;
        model_derivatives(m, t, xp, f1);
        for (i = 0; i < n; i++) im->lu[i * n + j] = -h * g * (f1[i] - f0[i]) / dx;
    }
    for (i = 0; i < n; i++) im->lu[i * n + i] += 1.0;
    im->h = h;
    im->fresh = 1;
    return lu_factor(im->lu, im->pivot, n);
}

/* Alexander's three-stage SDIRK: L-stable, stiffly accurate, order 3 (Hairer & Wanner, IV.6).
 * Each stage solves z = x + h*sum(a_ij k_j) + h*gamma*f(z) by simplified Newton with the
 * finite-difference iteration matrix (see IterationMatrix). */
static int sdirk3_step(const ModelInstance *m, double t, double h, double *x, IterationMatrix *im) {
    static const double g = 0.43586652150845899942;
    const double b1 = -(6.0 * g * g - 16.0 * g + 1.0) / 4.0;
    const double b2 = (6.0 * g * g - 20.0 * g + 5.0) / 4.0;
    const double a[3][3] = {{g, 0.0, 0.0}, {(1.0 - g) / 2.0, g, 0.0}, {b1, b2, g}};
    const double c[3] = {g, (1.0 + g) / 2.0, 1.0};
    double f0[N_STATES_ALLOC], k[3][N_STATES_ALLOC], z[N_STATES_ALLOC], base[N_STATES_ALLOC];
    double residual[N_STATES_ALLOC];
    size_t i, j, s;
    const size_t n = N_STATES;

    model_derivatives(m, t, x, f0);
    for (;;) {
        int failed = 0;
        if (im->h != h && !build_iteration_matrix(m, t, h, x, f0, im)) return 0;
        for (s = 0; s < 3 && !failed; s++) {
            int iter, converged = 0;
            for (i = 0; i < n; i++) {
                base[i] = x[i];
                for (j = 0; j < s; j++) base[i] += h * a[s][j] * k[j][i];
                z[i] = base[i] + h * g * (s == 0 ? f0[i] : k[s - 1][i]); /* predictor */
            }
            for (iter = 0; iter < NEWTON_MAX_ITER && !converged; iter++) {
                model_derivatives(m, t + c[s] * h, z, k[s]);
                for (i = 0; i < n; i++) residual[i] = base[i] + h * g * k[s][i] - z[i];
                lu_solve(im->lu, im->pivot, n, residual);
                converged = 1;
                for (i = 0; i < n; i++) {
                    z[i] += residual[i];
                    if (fabs(residual[i]) > 1e-10 * (fabs(z[i]) + fw_state_nominals[i])) converged = 0;
                }
            }
            if (!converged || !all_finite(z)) failed = 1;
            else model_derivatives(m, t + c[s] * h, z, k[s]);
        }
        if (!failed) break;
        if (im->fresh) return 0;  /* even a matrix of this state does not converge: halve the substep */
        if (!build_iteration_matrix(m, t, h, x, f0, im)) return 0;
    }
    im->fresh = 0;
    memcpy(x, z, n * sizeof(double)); /* stiffly accurate: the last stage is the solution */
    return 1;
}

#if MODEL_EXACT_STEP
static int exact_step(ModelInstance *m, double t, double h, double *x) {
    return model_exact_step(m, t, h, x) && all_finite(x);
}
#else
/* refused at initialization (fmu_framework.c): never reached */
static int exact_step(ModelInstance *m, double t, double h, double *x) {
    (void)m;
    (void)t;
    (void)h;
    (void)x;
    return 0;
}
#endif

/* One substep; a failed Newton iteration is retried as two half substeps. */
static int substep(ModelInstance *m, double t, double h, double *x, int depth, IterationMatrix *im) {
    double trial[N_STATES_ALLOC];
    int ok;
    memcpy(trial, x, sizeof trial);
    switch (m->v.solver_method) {
    case SOLVER_RK4: ok = rk4_step(m, t, h, trial); break;
    case SOLVER_EXACT: ok = exact_step(m, t, h, trial); break;
    default: ok = sdirk3_step(m, t, h, trial, im); break;
    }
    if (ok) {
        memcpy(x, trial, sizeof trial);
        return 1;
    }
    if (m->v.solver_method != SOLVER_SDIRK3 || depth >= MAX_SUBSTEP_HALVINGS) return 0;
    return substep(m, t, 0.5 * h, x, depth + 1, im) && substep(m, t + 0.5 * h, 0.5 * h, x, depth + 1, im);
}


/* The model may end the simulation during the span (fw_terminate_at from model_after_substep): at
 * once when its end is reached, else the rest is integrated up to that end. */
FwStatus fw_integrate(ModelInstance *m, double t0, double h, double t1, double *reached) {
    double x[N_STATES_ALLOC];
    IterationMatrix im;
    /* the exact step spans the whole doStep: solver_step is not used */
    long n_sub = m->v.solver_method == SOLVER_EXACT ? 1 : (long)ceil(h / m->v.solver_step - 1e-9), k;
    double dt;
    if (n_sub < 1) n_sub = 1;
    dt = h / (double)n_sub;
    im.h = 0.0; /* none yet: built at the first implicit substep of this span */
    im.fresh = 0;
    for (k = 0; k < n_sub; k++) {
        double t = t0 + (double)k * dt;
        gather_states(m, x);
        if (N_STATES > 0 && !substep(m, t, dt, x, 0, &im)) {
            fw_log(m, FW_ERROR, "integration failed at t = %.9g s (substep %g s, solver_method %d): "
                                "non-finite state or no Newton convergence", t, dt, m->v.solver_method);
            return FW_ERROR;
        }
        scatter_states(m, x);
        model_after_substep(m, t + dt);
        if (m->end_time < t1 - fw_time_tolerance(t1) && k + 1 < n_sub) {
            const double now = t0 + (double)(k + 1) * dt;
            if (m->end_time <= now + fw_time_tolerance(now)) {
                *reached = now;
                return FW_OK;
            }
            return fw_integrate(m, now, m->end_time - now, m->end_time, reached);
        }
    }
    *reached = t1;
    return FW_OK;
}
