/* Shared FMI 2.0 Co-Simulation framework (see fmu_framework.h). C99. */
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_framework.h"

extern const VariableInfo fw_variables[N_VARIABLES];   /* generated: model_table.c */
extern const size_t fw_state_offsets[N_STATES_ALLOC];  /* generated: model_table.c */

#define SNAPSHOT_MAGIC 0x57534653u /* "WSFS" */
#define NEWTON_MAX_ITER 12
#define MAX_SUBSTEP_HALVINGS 12

/* ---- small helpers ---------------------------------------------------------------------------- */

void fw_log(const ModelInstance *m, fmi2Status status, const char *fmt, ...) {
    static const char *categories[] = {"logDebug", "logWarning", "logDiscard", "logError", "logFatal"};
    char message[1024];
    va_list args;
    if (!m || !m->logger) return;
    if (status == fmi2OK && !m->logging_on) return;
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    /* Importers written in Python cannot read C varargs, so the message is passed pre-formatted as
     * the format string itself; a '%' in it would then be read as a conversion, hence replaced. */
    {
        char *p;
        for (p = message; *p; p++)
            if (*p == '%') *p = '#';
    }
    m->logger(m->env, m->instance_name, status, categories[status <= fmi2Fatal ? status : fmi2Fatal], message);
}

double fw_smooth_sign(double x, double scale) { return tanh(x / scale); }

fmi2Status fw_invalid(const ModelInstance *m, const char *name, double value, const char *expected) {
    fw_log(m, fmi2Error, "invalid value %g for variable '%s': %s", value, name, expected);
    return fmi2Error;
}

static double *real_at(ModelInstance *m, const VariableInfo *info) {
    return (double *)((char *)&m->v + info->offset);
}

static int *int_at(ModelInstance *m, const VariableInfo *info) { return (int *)((char *)&m->v + info->offset); }

static double value_of(ModelInstance *m, const VariableInfo *info) {
    return info->type == TYPE_REAL ? *real_at(m, info) : (double)*int_at(m, info);
}

static void set_start_values(ModelInstance *m) {
    size_t k;
    memset(&m->v, 0, sizeof m->v);
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        if (info->type == TYPE_REAL) *real_at(m, info) = info->start;
        else *int_at(m, info) = (int)info->start;
    }
}

static fmi2Status check_state(ModelInstance *m, const char *function, unsigned int allowed) {
    if (!m) return fmi2Error;
    if (!(allowed & (1u << m->state))) {
        static const char *names[] = {"instantiated", "initialization mode", "step mode", "terminated", "error"};
        fw_log(m, fmi2Error, "%s must not be called in state '%s'", function, names[m->state]);
        return fmi2Error;
    }
    return fmi2OK;
}

#define ST(s) (1u << (s))
#define ANY_LIVE (ST(MODEL_INSTANTIATED) | ST(MODEL_INITIALIZATION_MODE) | ST(MODEL_STEP_MODE) | ST(MODEL_TERMINATED))

/* A value-reference is the variable's row in the table; check it and its type. */
static const VariableInfo *lookup(ModelInstance *m, fmi2ValueReference vr, VariableType type, const char *function) {
    static const char *type_names[] = {"Real", "Integer", "Boolean"};
    if (vr >= N_VARIABLES) {
        fw_log(m, fmi2Error, "%s: unknown value reference %u", function, (unsigned)vr);
        return NULL;
    }
    if (fw_variables[vr].type != type) {
        fw_log(m, fmi2Error, "%s: variable '%s' (value reference %u) is not of type %s", function,
               fw_variables[vr].name, (unsigned)vr, type_names[type]);
        return NULL;
    }
    return &fw_variables[vr];
}

static fmi2Status check_limits(ModelInstance *m, const VariableInfo *info, double value) {
    if (value != value || (info->type == TYPE_REAL && !isfinite(value))) {
        fw_log(m, fmi2Error, "invalid value %g for variable '%s' [%s]: not a finite number", value, info->name,
               info->unit);
        return fmi2Error;
    }
    if (info->positive && !(value > 0.0)) {
        fw_log(m, fmi2Error, "invalid value %g for variable '%s' [%s]: must be > 0", value, info->name, info->unit);
        return fmi2Error;
    }
    if ((info->has_min && value < info->min) || (info->has_max && value > info->max)) {
        fw_log(m, fmi2Error, "invalid value %g for variable '%s' [%s]: must lie in [%g, %g]", value, info->name,
               info->unit, info->has_min ? info->min : -DBL_MAX, info->has_max ? info->max : DBL_MAX);
        return fmi2Error;
    }
    return fmi2OK;
}

/* May this variable be set now? FMI 2.0, section 4.2.4: inputs always; fixed parameters before the
 * end of initialization; tunable parameters also in step mode; outputs and locals never. */
static fmi2Status check_settable(ModelInstance *m, const VariableInfo *info) {
    int settable = 0;
    switch (info->causality) {
    case CAUSALITY_INPUT: settable = 1; break;
    case CAUSALITY_PARAMETER:
        settable = m->state != MODEL_STEP_MODE || info->variability == VARIABILITY_TUNABLE;
        break;
    default: settable = 0;
    }
    if (!settable) {
        fw_log(m, fmi2Error, "variable '%s' cannot be set %s", info->name,
               info->causality == CAUSALITY_PARAMETER ? "after initialization (it is a fixed parameter)"
                                                       : "(it is computed by the model)");
        return fmi2Error;
    }
    return fmi2OK;
}

static fmi2Status check_all_parameters(ModelInstance *m) {
    size_t k;
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        if (info->causality == CAUSALITY_PARAMETER || info->causality == CAUSALITY_INPUT) {
            if (check_limits(m, info, value_of(m, info)) != fmi2OK) return fmi2Error;
        }
    }
    if (m->v.solver_method != SOLVER_RK4 && m->v.solver_method != SOLVER_SDIRK3) {
        fw_log(m, fmi2Error, "invalid value %d for variable 'solver_method': 1 (RK4) or 2 (SDIRK3) expected",
               m->v.solver_method);
        return fmi2Error;
    }
    return model_check_parameters(m);
}

static void refresh_outputs(ModelInstance *m) {
    model_update_outputs(m, m->time);
    m->outputs_stale = 0;
}

/* ---- the integrator --------------------------------------------------------------------------- */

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

/* One substep; a failed Newton iteration is retried as two half substeps. */
static int substep(ModelInstance *m, double t, double h, double *x, int depth, IterationMatrix *im) {
    double trial[N_STATES_ALLOC];
    int ok;
    memcpy(trial, x, sizeof trial);
    ok = m->v.solver_method == SOLVER_RK4 ? rk4_step(m, t, h, trial) : sdirk3_step(m, t, h, trial, im);
    if (ok) {
        memcpy(x, trial, sizeof trial);
        return 1;
    }
    if (m->v.solver_method == SOLVER_RK4 || depth >= MAX_SUBSTEP_HALVINGS) return 0;
    return substep(m, t, 0.5 * h, x, depth + 1, im) && substep(m, t + 0.5 * h, 0.5 * h, x, depth + 1, im);
}

static fmi2Status integrate(ModelInstance *m, double t0, double h) {
    double x[N_STATES_ALLOC];
    IterationMatrix im;
    long n_sub = (long)ceil(h / m->v.solver_step - 1e-9), k;
    double dt;
    if (n_sub < 1) n_sub = 1;
    dt = h / (double)n_sub;
    im.h = 0.0; /* none yet: built at the first implicit substep of this step */
    im.fresh = 0;
    for (k = 0; k < n_sub; k++) {
        double t = t0 + (double)k * dt;
        gather_states(m, x);
        if (N_STATES > 0 && !substep(m, t, dt, x, 0, &im)) {
            fw_log(m, fmi2Error, "integration failed at t = %.9g s (substep %g s, solver_method %d): "
                                 "non-finite state or no Newton convergence", t, dt, m->v.solver_method);
            return fmi2Error;
        }
        scatter_states(m, x);
        model_after_substep(m, t + dt);
    }
    return fmi2OK;
}

/* ---- FMI 2.0 common functions ----------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ModelInstance *m = (ModelInstance *)c;
    (void)nCategories;
    (void)categories;
    if (check_state(m, "fmi2SetDebugLogging", ANY_LIVE | ST(MODEL_ERROR)) != fmi2OK) return fmi2Error;
    m->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance *m;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    m = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (!m) return NULL;
    m->logger = functions->logger;
    m->env = functions->componentEnvironment;
    m->logging_on = loggingOn;
    m->instance_name = (char *)malloc(strlen(instanceName ? instanceName : "") + 1);
    if (!m->instance_name) {
        free(m);
        return NULL;
    }
    strcpy(m->instance_name, instanceName ? instanceName : "");
    if (fmuType != fmi2CoSimulation) {
        fw_log(m, fmi2Error, "fmi2Instantiate: %s supports Co-Simulation only", MODEL_IDENTIFIER_STRING);
        free(m->instance_name);
        free(m);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        fw_log(m, fmi2Error, "fmi2Instantiate: wrong GUID '%s', expected '%s'", fmuGUID ? fmuGUID : "(null)",
               INSTANTIATION_TOKEN);
        free(m->instance_name);
        free(m);
        return NULL;
    }
    set_start_values(m);
    m->state = MODEL_INSTANTIATED;
    m->outputs_stale = 1;
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (!m) return;
    free(m->instance_name);
    free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *m = (ModelInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    if (check_state(m, "fmi2SetupExperiment", ST(MODEL_INSTANTIATED)) != fmi2OK) return fmi2Error;
    m->start_time = startTime;
    m->time = startTime;
    m->stop_time = stopTime;
    m->stop_time_defined = stopTimeDefined;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (check_state(m, "fmi2EnterInitializationMode", ST(MODEL_INSTANTIATED)) != fmi2OK) return fmi2Error;
    m->state = MODEL_INITIALIZATION_MODE;
    m->outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (check_state(m, "fmi2ExitInitializationMode", ST(MODEL_INITIALIZATION_MODE)) != fmi2OK) return fmi2Error;
    if (check_all_parameters(m) != fmi2OK) {
        m->state = MODEL_ERROR;
        return fmi2Error;
    }
    model_initialize(m);
    refresh_outputs(m);
    m->state = MODEL_STEP_MODE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (check_state(m, "fmi2Terminate", ST(MODEL_STEP_MODE) | ST(MODEL_ERROR)) != fmi2OK) return fmi2Error;
    m->state = MODEL_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    if (check_state(m, "fmi2Reset", ANY_LIVE | ST(MODEL_ERROR)) != fmi2OK) return fmi2Error;
    set_start_values(m);
    m->time = m->start_time = m->stop_time = 0.0;
    m->stop_time_defined = 0;
    m->outputs_stale = 1;
    m->state = MODEL_INSTANTIATED;
    return fmi2OK;
}

/* ---- get and set ------------------------------------------------------------------------------ */

/* In initialization mode outputs are computed from the values set so far, without committing. */
static fmi2Status prepare_outputs(ModelInstance *m) {
    if (!m->outputs_stale) return fmi2OK;
    if (m->state == MODEL_INITIALIZATION_MODE || m->state == MODEL_INSTANTIATED) {
        ModelVariables saved = m->v;
        if (check_all_parameters(m) != fmi2OK) return fmi2Error;
        model_initialize(m);
        model_update_outputs(m, m->time);
        {   /* keep computed values, but let later sets of parameters and inputs take effect */
            ModelVariables computed = m->v;
            size_t k;
            m->v = saved;
            for (k = 0; k < N_VARIABLES; k++) {
                const VariableInfo *info = &fw_variables[k];
                if (info->causality == CAUSALITY_OUTPUT || info->causality == CAUSALITY_CALCULATED_PARAMETER) {
                    size_t size = info->type == TYPE_REAL ? sizeof(double) : sizeof(int);
                    memcpy((char *)&m->v + info->offset, (char *)&computed + info->offset, size);
                }
            }
        }
        return fmi2OK;
    }
    if (m->state == MODEL_STEP_MODE && MODEL_FEEDTHROUGH) refresh_outputs(m);
    return fmi2OK;
}

#define GET_STATES (ST(MODEL_INSTANTIATED) | ST(MODEL_INITIALIZATION_MODE) | ST(MODEL_STEP_MODE) | ST(MODEL_TERMINATED) | ST(MODEL_ERROR))
#define SET_STATES (ST(MODEL_INSTANTIATED) | ST(MODEL_INITIALIZATION_MODE) | ST(MODEL_STEP_MODE))

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ModelInstance *m = (ModelInstance *)c;
    size_t k;
    if (check_state(m, "fmi2GetReal", GET_STATES) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    if (prepare_outputs(m) != fmi2OK) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *info = lookup(m, vr[k], TYPE_REAL, "fmi2GetReal");
        if (!info) return fmi2Error;
        value[k] = *real_at(m, info);
    }
    return fmi2OK;
}

static fmi2Status get_ints(ModelInstance *m, const fmi2ValueReference vr[], size_t nvr, int value[],
                           VariableType type, const char *function) {
    size_t k;
    if (check_state(m, function, GET_STATES) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    if (prepare_outputs(m) != fmi2OK) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *info = lookup(m, vr[k], type, function);
        if (!info) return fmi2Error;
        value[k] = *int_at(m, info);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    return get_ints((ModelInstance *)c, vr, nvr, value, TYPE_INTEGER, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    return get_ints((ModelInstance *)c, vr, nvr, value, TYPE_BOOLEAN, "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ModelInstance *m = (ModelInstance *)c;
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    fw_log(m, fmi2Error, "fmi2GetString: %s has no String variables", MODEL_IDENTIFIER_STRING);
    return fmi2Error;
}

/* A tunable parameter set in step mode is checked at once; in initialization mode the check waits
 * for fmi2ExitInitializationMode, where every parameter is checked together. */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ModelInstance *m = (ModelInstance *)c;
    size_t k;
    if (check_state(m, "fmi2SetReal", SET_STATES) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *info = lookup(m, vr[k], TYPE_REAL, "fmi2SetReal");
        if (!info || check_settable(m, info) != fmi2OK) return fmi2Error;
        if (m->state == MODEL_STEP_MODE && info->causality == CAUSALITY_PARAMETER) {
            /* a tunable parameter changed during the run: the same checks as at initialization */
            double previous = *real_at(m, info);
            if (check_limits(m, info, value[k]) != fmi2OK) return fmi2Error;
            *real_at(m, info) = value[k];
            if (model_check_parameters(m) != fmi2OK) {
                *real_at(m, info) = previous;
                return fmi2Error;
            }
            continue;
        }
        if (m->state == MODEL_STEP_MODE && check_limits(m, info, value[k]) != fmi2OK) return fmi2Error;
        *real_at(m, info) = value[k];
    }
    m->outputs_stale = 1;
    return fmi2OK;
}

static fmi2Status set_ints(ModelInstance *m, const fmi2ValueReference vr[], size_t nvr, const int value[],
                           VariableType type, const char *function) {
    size_t k;
    if (check_state(m, function, SET_STATES) != fmi2OK) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        const VariableInfo *info = lookup(m, vr[k], type, function);
        int v = type == TYPE_BOOLEAN ? (value[k] != 0) : value[k];
        if (!info || check_settable(m, info) != fmi2OK) return fmi2Error;
        if (m->state == MODEL_STEP_MODE && check_limits(m, info, (double)v) != fmi2OK) return fmi2Error;
        *int_at(m, info) = v;
    }
    m->outputs_stale = 1;
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    return set_ints((ModelInstance *)c, vr, nvr, value, TYPE_INTEGER, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    return set_ints((ModelInstance *)c, vr, nvr, value, TYPE_BOOLEAN, "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ModelInstance *m = (ModelInstance *)c;
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    fw_log(m, fmi2Error, "fmi2SetString: %s has no String variables", MODEL_IDENTIFIER_STRING);
    return fmi2Error;
}

/* ---- FMU state -------------------------------------------------------------------------------- */

static void take_snapshot(const ModelInstance *m, ModelSnapshot *s) {
    memset(s, 0, sizeof *s);
    s->magic = SNAPSHOT_MAGIC;
    s->size = (unsigned int)sizeof *s;
    s->state = m->state;
    s->time = m->time;
    s->start_time = m->start_time;
    s->stop_time = m->stop_time;
    s->stop_time_defined = m->stop_time_defined;
    s->outputs_stale = m->outputs_stale;
    s->v = m->v;
}

static fmi2Status restore_snapshot(ModelInstance *m, const ModelSnapshot *s) {
    if (s->magic != SNAPSHOT_MAGIC || s->size != sizeof *s) {
        fw_log(m, fmi2Error, "FMU state is not a %s state (wrong magic number or size)", MODEL_IDENTIFIER_STRING);
        return fmi2Error;
    }
    m->state = s->state;
    m->time = s->time;
    m->start_time = s->start_time;
    m->stop_time = s->stop_time;
    m->stop_time_defined = s->stop_time_defined;
    m->outputs_stale = s->outputs_stale;
    m->v = s->v;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *m = (ModelInstance *)c;
    ModelSnapshot *s;
    if (check_state(m, "fmi2GetFMUstate", ANY_LIVE) != fmi2OK || !FMUstate) return fmi2Error;
    s = *FMUstate ? (ModelSnapshot *)*FMUstate : (ModelSnapshot *)malloc(sizeof(ModelSnapshot));
    if (!s) return fmi2Error;
    take_snapshot(m, s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ModelInstance *m = (ModelInstance *)c;
    if (check_state(m, "fmi2SetFMUstate", ANY_LIVE) != fmi2OK || !FMUstate) return fmi2Error;
    return restore_snapshot(m, (const ModelSnapshot *)FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = sizeof(ModelSnapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ModelInstance *m = (ModelInstance *)c;
    if (!FMUstate || !serializedState) return fmi2Error;
    if (size < sizeof(ModelSnapshot)) {
        fw_log(m, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size, sizeof(ModelSnapshot));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(ModelSnapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelInstance *m = (ModelInstance *)c;
    ModelSnapshot *s;
    if (!serializedState || !FMUstate) return fmi2Error;
    if (size != sizeof(ModelSnapshot)) {
        fw_log(m, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes given, a %s state has %zu", size,
               MODEL_IDENTIFIER_STRING, sizeof(ModelSnapshot));
        return fmi2Error;
    }
    s = (ModelSnapshot *)malloc(sizeof(ModelSnapshot));
    if (!s) return fmi2Error;
    memcpy(s, serializedState, sizeof(ModelSnapshot));
    if (s->magic != SNAPSHOT_MAGIC) {
        fw_log(m, fmi2Error, "fmi2DeSerializeFMUstate: not a %s state", MODEL_IDENTIFIER_STRING);
        free(s);
        return fmi2Error;
    }
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    fw_log((ModelInstance *)c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
    return fmi2Error;
}

/* ---- co-simulation ---------------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log((ModelInstance *)c, fmi2Error, "fmi2SetRealInputDerivatives is not supported (inputs are held)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    fw_log((ModelInstance *)c, fmi2Error, "fmi2GetRealOutputDerivatives is not supported");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *m = (ModelInstance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (check_state(m, "fmi2DoStep", ST(MODEL_STEP_MODE)) != fmi2OK) return fmi2Error;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        fw_log(m, fmi2Error, "fmi2DoStep: communication step size %g s must be > 0", communicationStepSize);
        return fmi2Error;
    }
    if (fabs(currentCommunicationPoint - m->time) > 1e-9 * fmax(1.0, fabs(m->time))) {
        fw_log(m, fmi2Error, "fmi2DoStep: communication point %.12g s differs from the FMU's time %.12g s",
               currentCommunicationPoint, m->time);
        return fmi2Error;
    }
    model_begin_step(m);
    if (integrate(m, currentCommunicationPoint, communicationStepSize) != fmi2OK) {
        m->state = MODEL_ERROR;
        return fmi2Error;
    }
    m->time = currentCommunicationPoint + communicationStepSize;
    refresh_outputs(m);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    fw_log((ModelInstance *)c, fmi2Error, "fmi2CancelStep: steps are synchronous, nothing to cancel");
    return fmi2Error;
}

static fmi2Status no_status(fmi2Component c, const char *function) {
    fw_log((ModelInstance *)c, fmi2Discard, "%s: steps are synchronous; no asynchronous status", function);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *m = (ModelInstance *)c;
    if (s == fmi2LastSuccessfulTime && value && m) {
        *value = m->time;
        return fmi2OK;
    }
    return no_status(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return no_status(c, "fmi2GetStringStatus");
}
