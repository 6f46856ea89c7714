/* Shared FMI 2.0 Co-Simulation framework: written once, used by every model in models_src/.
 *
 * A model folder provides
 *   - variables.toml  : the variable table; `cosim build` turns it into model_variables.h
 *                       (the ModelVariables struct, value references, start values, limits)
 *                       and modelDescription.xml, so the two can never disagree;
 *   - model.c         : the equations, through the five hooks declared at the end of this file.
 *
 * The framework owns everything else: the FMI instance state machine, get/set by value reference
 * with checks, logging, FMU state save/restore/serialization and the fixed-substep integrator
 * (explicit RK4 or L-stable SDIRK3) whose substep is the parameter `solver_step`.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <stddef.h>
#include "fmi2Functions.h"
#include "model_variables.h" /* generated from variables.toml */

typedef enum { TYPE_REAL, TYPE_INTEGER, TYPE_BOOLEAN } VariableType;

typedef enum {
    CAUSALITY_PARAMETER,
    CAUSALITY_CALCULATED_PARAMETER,
    CAUSALITY_INPUT,
    CAUSALITY_OUTPUT,
    CAUSALITY_LOCAL
} Causality;

typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } Variability;

/* One row of the variable table (generated). */
typedef struct {
    const char *name;
    const char *unit;
    VariableType type;
    Causality causality;
    Variability variability;
    size_t offset;   /* offsetof(ModelVariables, name) */
    double start;
    double min;      /* used when has_min */
    double max;      /* used when has_max */
    int has_min;
    int has_max;
    int positive;    /* value must be > 0 (e.g. an inductance) */
} VariableInfo;

typedef enum {
    MODEL_INSTANTIATED,
    MODEL_INITIALIZATION_MODE,
    MODEL_STEP_MODE,
    MODEL_TERMINATED,
    MODEL_ERROR
} ModelState;

enum { SOLVER_RK4 = 1, SOLVER_SDIRK3 = 2 };

typedef struct ModelInstance {
    char *instance_name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    fmi2Boolean logging_on;
    ModelState state;
    double time;          /* [s] current communication point */
    double start_time;    /* [s] */
    double stop_time;     /* [s] */
    int stop_time_defined;
    int outputs_stale;    /* inputs or tunable parameters changed since the outputs were computed */
    ModelVariables v;     /* every variable of the table, by name */
} ModelInstance;

/* Snapshot for fmi2GetFMUstate / serialization: everything that defines the instance's future. */
typedef struct {
    unsigned int magic;
    unsigned int size;
    ModelState state;
    double time;
    double start_time;
    double stop_time;
    int stop_time_defined;
    int outputs_stale;
    ModelVariables v;
} ModelSnapshot;

/* Log through the environment's callback; debug messages (fmi2OK) only when logging is on. */
void fw_log(const ModelInstance *m, fmi2Status status, const char *fmt, ...);

/* Log "invalid value <value> for variable '<name>': <expected>" and return fmi2Error: the message
 * model_check_parameters gives for a physically invalid parameter. */
fmi2Status fw_invalid(const ModelInstance *m, const char *name, double value, const char *expected);

/* Smooth sign: tanh(x / scale); the regularisation every friction law of the models shares. */
double fw_smooth_sign(double x, double scale);

/* ---- hooks each model.c implements ------------------------------------------------------------ */

/* Check parameter values beyond the table's min/max/positive; log and return fmi2Error naming the
 * variable and value when one is invalid. */
fmi2Status model_check_parameters(ModelInstance *m);

/* Compute calculated parameters and the initial states from the parameters (end of initialization). */
void model_initialize(ModelInstance *m);

/* Start of a doStep, inputs and parameters now fixed for the whole step: precompute what depends on
 * them only (the integrator then evaluates model_derivatives many times with the same inputs). */
void model_begin_step(ModelInstance *m);

/* dx/dt of the continuous states (order of N_STATES in model_variables.h), inputs held constant. */
void model_derivatives(const ModelInstance *m, double t, const double *x, double *dx);

/* Discrete updates after each accepted substep (peak holds, clamps); states are already stored. */
void model_after_substep(ModelInstance *m, double t);

/* Outputs from the current states, inputs and parameters. */
void model_update_outputs(ModelInstance *m, double t);

#endif
