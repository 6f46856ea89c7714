/* Shared FMU framework: written once, used by every model of a model set (models_src/, tests/models/).
 *
 * A model folder provides
 *   - variables.toml  : the variable table; `cosim build` turns it into model_variables.h
 *                       (the ModelVariables struct, value references, start values, limits),
 *                       model_table.c and modelDescription.xml, so they can never disagree;
 *   - model.c         : the equations, through the six hooks declared at the end of this file, and
 *                       the optional ones: model_on_call when variables.toml says
 *                       `[model] on_call = true`, model_exact_step when it says
 *                       `[solver] method = "exact"`.
 *
 * The framework owns everything else, in layers:
 *   - fmu_framework.c : the instance, independent of the FMI version: its start values, its state
 *                       machine with the hooks in their order, logging (declared for the FMI layers in
 *                       fmu_core.h);
 *   - fmu_access.c    : get and set by value reference with checks (every type, arrays);
 *   - fmu_memory.c    : the memory of String and Binary variables;
 *   - fmu_state.c     : FMU state save/restore/serialization;
 *   - fmu_solver.c    : the fixed-substep integrator (explicit RK4 or L-stable SDIRK3) whose substep is
 *                       the parameter `solver_step`, or the model's own exact step over a whole doStep;
 *   - fmi2_api.c      : the FMI 2.0 Co-Simulation functions, thin wrappers of fmu_core.h;
 *   - fmi3_api.c      : the FMI 3.0 Co-Simulation functions, the same over the same core.
 * An FMU carries the core and one of the two FMI layers. This header is what a model sees; it names no
 * FMI type, so the same model.c serves either FMI layer.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <stddef.h>
#include <stdint.h>

/* A Binary value (FMI 3.0): `size` bytes at `data`, owned by the framework (fw_set_binary). */
typedef struct {
    const unsigned char *data;
    size_t size;
} FwBinary;

#include "model_variables.h" /* generated from variables.toml */

/* Status of a call; the values are those of fmi2Status and fmi3Status. */
typedef enum { FW_OK = 0, FW_WARNING = 1, FW_DISCARD = 2, FW_ERROR = 3, FW_FATAL = 4 } FwStatus;

/* The variable types and the C type of their ModelVariables member. The first five are FMI 2.0's
 * (FMI 3.0: Float64, Int32, Boolean, String, Enumeration); an Enumeration holds its item's value, read
 * and written as an Integer (FMI 2.0) or an Int64 (FMI 3.0). The others exist in FMI 3.0 only. */
typedef enum {
    TYPE_REAL,        /* double */
    TYPE_INTEGER,     /* int (32 bits) */
    TYPE_BOOLEAN,     /* int: 0 or 1 */
    TYPE_STRING,      /* const char *, owned by the framework */
    TYPE_ENUMERATION, /* int */
    TYPE_FLOAT32,     /* float */
    TYPE_INT8,        /* int8_t */
    TYPE_UINT8,       /* uint8_t */
    TYPE_INT16,       /* int16_t */
    TYPE_UINT16,      /* uint16_t */
    TYPE_UINT32,      /* uint32_t */
    TYPE_INT64,       /* int64_t */
    TYPE_UINT64,      /* uint64_t */
    TYPE_BINARY       /* FwBinary, owned by the framework */
} VariableType;

typedef enum {
    CAUSALITY_PARAMETER,
    CAUSALITY_CALCULATED_PARAMETER,
    CAUSALITY_INPUT,
    CAUSALITY_OUTPUT,
    CAUSALITY_LOCAL
} Causality;

typedef enum { VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE, VARIABILITY_CONTINUOUS } Variability;

/* `initial`: INITIAL_NONE for inputs (which have none in FMI 2.0). A local with INITIAL_EXACT can be
 * set before the end of initialization, one with INITIAL_APPROX only before initialization mode. */
typedef enum { INITIAL_NONE, INITIAL_EXACT, INITIAL_APPROX, INITIAL_CALCULATED } Initial;

/* One row of the variable table (generated). */
typedef struct {
    const char *name;
    const char *unit;         /* "" when it has none (every non-float variable, a unitless one) */
    VariableType type;
    Causality causality;
    Variability variability;
    Initial initial;
    size_t offset;            /* offsetof(ModelVariables, name) */
    double start;             /* a scalar Real, Integer, Boolean, Enumeration (start_data NULL) */
    const char *start_string; /* a String; NULL for the other types */
    double min;               /* used when has_min (an Enumeration: its first item's value) */
    double max;               /* used when has_max (an Enumeration: its last item's value) */
    int has_min;
    int has_max;
    int positive;             /* value must be > 0 (e.g. an inductance) */
    size_t n_elements;        /* 1; an FMI 3.0 array's number of elements (the member a C array, row-major) */
    const void *start_data;   /* NULL, or the n_elements start values in the member's C type (FMI 3.0-only
                                 types and arrays; a Binary's: FwBinary) */
} VariableInfo;

typedef enum {
    MODEL_INSTANTIATED,
    MODEL_INITIALIZATION_MODE,
    MODEL_STEP_MODE,
    MODEL_STEP_DISCARDED, /* a doStep returned discard (FMI 2.0 "stepFailed"): get, terminate, reset */
    MODEL_ENDED,          /* FMI 3.0: a doStep returned terminateSimulation: get, terminate, reset */
    MODEL_TERMINATED,
    MODEL_ERROR,          /* get (for diagnostics), FMU state restore, reset, free */
    MODEL_FATAL           /* free only */
} ModelState;

/* solver_method: the framework's integrators, and SOLVER_EXACT, the model's own solution over a whole doStep
 * (model_exact_step; only a model that defines it accepts it) */
enum { SOLVER_RK4 = 1, SOLVER_SDIRK3 = 2, SOLVER_EXACT = 3 };

/* What model_exact_step may keep between doSteps so as not to recompute what depends only on the step
 * size and parameters (an exponential): `key` what it was computed from, `value` the results, `valid` 0
 * until the model fills it. Zero at instantiation and reset; not part of an FMU state (never saved,
 * restored or serialized). Whatever a model keeps here must therefore be a pure function of its key,
 * recomputed whenever the key differs, so that no result depends on it: a restored FMU state replays bit
 * for bit whatever the cache held. */
typedef struct {
    double key[4];
    double value[4];
    int valid;
} FwStepCache;

typedef struct ModelInstance ModelInstance;

/* How the FMI layer passes one formatted message to the environment's logger. */
typedef void (*FwLogMessage)(const ModelInstance *m, FwStatus status, const char *category, const char *message);

struct ModelInstance {
    char *instance_name;
    FwLogMessage log_message;
    int logging_on;
    unsigned long errors_logged; /* messages of status error or fatal so far */
    ModelState state;
    double time;                 /* [s] current communication point */
    double start_time;           /* [s] */
    double stop_time;            /* [s] */
    int stop_time_defined;
    double end_time;             /* [s] the model's own end of the simulation (fw_terminate_at); +inf: none */
    char end_reason[96];
    int terminated;              /* a doStep stopped at end_time: the simulation is over */
    long steps_completed;        /* doSteps that reached their communication point */
    int outputs_stale;           /* inputs or tunable parameters changed since the outputs were computed */
    ModelVariables v;            /* every variable of the table, by name; Strings, Binaries owned by the framework */
    FwStepCache step_cache;      /* model_exact_step's own (see FwStepCache): no FMU state */
};

/* Log through the environment's callback; debug messages (FW_OK) only when logging is on. */
void fw_log(const ModelInstance *m, FwStatus status, const char *fmt, ...);

/* Log "invalid value <value> for variable '<name>': <expected>" and return FW_ERROR: the message
 * model_check_parameters gives for a physically invalid parameter. */
FwStatus fw_invalid(const ModelInstance *m, const char *name, double value, const char *expected);

/* Smooth sign: tanh(x / scale); the regularisation every friction law of the models shares. */
double fw_smooth_sign(double x, double scale);

/* Whether time t [s] has reached t_event [s], within the framework's tolerance on communication
 * points (1e-9 relative): a master's t = 0.1 + 0.1 + 0.1 reaches 0.3. */
int fw_time_reached(double t, double t_event);

/* Assign a String variable of the instance (an output or a calculated parameter: a model never
 * assigns its inputs or parameters): the framework keeps its own copy of `value` and frees the
 * previous one. fw_set_string_concat assigns the concatenation a + b. Out of memory, the instance
 * becomes fatal (the call in progress returns fatal). */
void fw_set_string(ModelInstance *m, const char **field, const char *value);
void fw_set_string_concat(ModelInstance *m, const char **field, const char *a, const char *b);

/* Assign a Binary variable (FMI 3.0) the `size` bytes at `data`, the same way: the framework keeps its
 * own copy (data may be the variable's own or another Binary's). */
void fw_set_binary(ModelInstance *m, FwBinary *field, const unsigned char *data, size_t size);

/* Ask to end the simulation at t_end [s], for `reason` (copied; shown in the message): the doStep
 * that would pass t_end stops there, and the FMI layer reports the termination (FMI 2.0: the step
 * returns discard, fmi2GetBooleanStatus(fmi2Terminated) is true, fmi2LastSuccessfulTime is t_end;
 * FMI 3.0: fmi3DoStep returns terminateSimulation, lastSuccessfulTime t_end). Each call
 * replaces the previous end. From model_after_substep, a t_end already reached ends the step at that
 * substep. */
void fw_terminate_at(ModelInstance *m, double t_end, const char *reason);

/* ---- hooks each model.c implements (model_on_call and model_exact_step only when it asks for them) */

/* Check parameter values beyond the table's min/max/positive; log and return FW_ERROR naming the
 * variable and value when one is invalid. Called at the end of initialization and whenever a tunable
 * parameter changes in step mode. */
FwStatus model_check_parameters(ModelInstance *m);

/* Compute calculated parameters and the initial states from the parameters (end of initialization;
 * also for outputs read during initialization, on values the framework restores afterwards). A state
 * whose table row has initial = "exact" keeps its value: the start value or what was set. */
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

/* ---- the optional hook: model_on_call ----------------------------------------------------------
 * Only a model whose variables.toml says `[model] on_call = true` defines it (the build refuses a
 * definition without that line, and the line without a definition); the generated model_variables.h
 * then has MODEL_ON_CALL 1 and the framework calls it before each FMI call below. Without it
 * (MODEL_ON_CALL 0, the default) every call goes on as if the hook had returned FW_OK. */

/* The FMI calls the framework announces to model_on_call before it carries them out. */
typedef enum {
    FW_CALL_INSTANTIATE,          /* the instance exists, with its name and start values */
    FW_CALL_SETUP_EXPERIMENT,     /* FMI 3.0: fmi3EnterInitializationMode, before FW_CALL_ENTER_INITIALIZATION */
    FW_CALL_ENTER_INITIALIZATION,
    FW_CALL_EXIT_INITIALIZATION,  /* before the parameters are checked and model_initialize runs */
    FW_CALL_DO_STEP,              /* m->time is the step's start; before model_begin_step */
    FW_CALL_GET,                  /* once per variable read: `variable` */
    FW_CALL_SET,                  /* once per variable written, once it is known to be settable now */
    FW_CALL_TERMINATE
} FwCall;

/* An FMI call is about to be carried out: `function` is its name (for messages), `variable` the
 * variable of a get or set (else NULL). Return FW_OK to go on. FW_WARNING: go on, the call returns at
 * least a warning. FW_DISCARD, for FW_CALL_DO_STEP: the step is not taken and the call returns discard
 * (elsewhere as FW_WARNING). FW_ERROR or FW_FATAL: the call fails with that status and the instance
 * enters the error or fatal state (an instantiation returns no instance); log why first, a failure
 * left unexplained gets a generic message. */
FwStatus model_on_call(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable);

/* ---- the optional hook: model_exact_step --------------------------------------------------------
 * Only a model whose variables.toml says `[solver] method = "exact"` defines it (the build refuses a
 * definition without that line, and the line without a definition); the generated model_variables.h then
 * has MODEL_EXACT_STEP 1, the table's solver_method accepts 3 (SOLVER_EXACT, the model's default) and
 * the framework's RK4 (1) and SDIRK3 (2) stay selectable, for comparisons. A model without it refuses
 * solver_method 3 at the end of initialization, saying so.
 *
 * With solver_method 3 a doStep is ONE call over the whole step h (solver_step is not used): advance the
 * states x (order of N_STATES) from t to t + h by the exact solution of model_derivatives' equations with
 * the inputs held (as FMI holds them over a step), then model_after_substep runs once. It may keep work in
 * m->step_cache (see FwStepCache), nothing else of the instance; return 0 when it cannot (the doStep then
 * fails, as with a non-finite state). */
int model_exact_step(ModelInstance *m, double t, double h, double *x);

#endif
