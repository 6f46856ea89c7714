/* The instance API the FMI layers (fmi2_api.c, fmi3_api.c) call, independent of the FMI version;
 * models use fmu_framework.h only.
 *
 * `function` is the name of the FMI function being carried out, for messages. A refused call (wrong
 * state, unknown value reference, a variable not settable now, an invalid value) logs why, returns
 * FW_ERROR and leaves the instance as it was (FMI 3.0 then puts it into the error state: fmi3_api.c).
 * A failure of the model (model_on_call, its parameters at the end of initialization, the integration)
 * puts it into the error or fatal state.
 */
#ifndef FMU_CORE_H
#define FMU_CORE_H

#include "fmu_framework.h"

#define FW_ST(s) (1u << (s))
#define FW_LIVE (FW_ST(MODEL_INSTANTIATED) | FW_ST(MODEL_INITIALIZATION_MODE) | FW_ST(MODEL_STEP_MODE) \
                 | FW_ST(MODEL_STEP_DISCARDED) | FW_ST(MODEL_ENDED) | FW_ST(MODEL_TERMINATED))
#define FW_NOT_FATAL (FW_LIVE | FW_ST(MODEL_ERROR))

/* The value reference FMI 3.0 gives the independent variable `time`: the first one the table does
 * not use (value references are the table's rows). */
#define FW_VR_TIME ((unsigned int)N_VARIABLES)

/* FW_OK when the instance's state is one of `allowed` (FW_ST masks), else log and FW_ERROR. */
FwStatus fw_check_state(ModelInstance *m, const char *function, unsigned int allowed);

/* Fill the instance m, the first member of the FMI layer's own instance, which the layer allocated
 * zeroed (malloc family) and gave its callbacks: name, logger, start values, state instantiated; then
 * FW_CALL_INSTANTIATE. On failure it frees the layer's instance (fw_instance_free). */
FwStatus fw_instance_init(ModelInstance *m, const char *function, const char *instance_name,
                          FwLogMessage log_message, int logging_on);
/* Free what the instance owns and the FMI layer's instance whose first member it is; NULL: nothing. */
void fw_instance_free(ModelInstance *m);

FwStatus fw_setup_experiment(ModelInstance *m, const char *function, double start_time, int stop_time_defined,
                             double stop_time);
FwStatus fw_enter_initialization(ModelInstance *m, const char *function);
FwStatus fw_exit_initialization(ModelInstance *m, const char *function);
FwStatus fw_terminate(ModelInstance *m, const char *function);
FwStatus fw_reset(ModelInstance *m, const char *function);

/* One doStep from t over h [s]. `ended` NULL (FMI 2.0): a step the model cuts short (fw_terminate_at)
 * is logged and returns FW_DISCARD, and the instance enters MODEL_STEP_DISCARDED, as it does when
 * model_on_call discards the step. `ended` not NULL (FMI 3.0): *ended tells whether the model ended the
 * simulation in this step (the instance then in MODEL_ENDED, the call's status OK: the time reached is
 * m->time); a step model_on_call discards returns FW_DISCARD and leaves the instance in step mode. */
FwStatus fw_do_step(ModelInstance *m, const char *function, double t, double h, int *ended);

/* How one get or set function of an FMI layer reaches the variables: their type (and Enumerations
 * too, FMI 2.0 through Integer, FMI 3.0 through Int64), and how the int-backed types (Integer,
 * Boolean, Enumeration) travel in the importer's array. Every other type travels as its member's C
 * type; a String as a const char * (a get returns the framework's own, valid until the variable
 * changes; a set copies), a Binary as a pointer beside its size in `sizes` (the same). */
typedef enum { FW_INT_AS_INT, FW_INT_AS_BOOL, FW_INT_AS_INT64 } FwIntAs;
typedef struct {
    const char *type_name; /* for messages: "Real", "Float64", ... */
    VariableType type;
    int enumerations;
    FwIntAs int_as;
    int time;              /* FW_VR_TIME is `time`, read only (FMI 3.0 Float64) */
} FwAccess;

/* Get or set the variables of value references vr[0..nvr) with `n_values` values in all, each
 * variable's n_elements consecutive (an array whole, row-major): a count that differs is an error.
 * `sizes` is for Binary only. */
FwStatus fw_get(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                void *values, size_t sizes[], size_t n_values);
FwStatus fw_set(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                const void *values, const size_t sizes[], size_t n_values);

/* FMU state (fmu_state.c): a snapshot of everything that defines the instance's future (with copies
 * of its Strings and Binaries); serialized as the snapshot's fixed part followed by each String and
 * Binary variable's length and bytes. fw_get_state reuses *s when not NULL. */
typedef struct ModelSnapshot ModelSnapshot;
FwStatus fw_get_state(ModelInstance *m, const char *function, ModelSnapshot **s);
FwStatus fw_set_state(ModelInstance *m, const char *function, const ModelSnapshot *s);
void fw_free_state(ModelSnapshot *s);
size_t fw_serialized_size(const ModelSnapshot *s);
FwStatus fw_serialize_state(ModelInstance *m, const char *function, const ModelSnapshot *s, unsigned char *buffer,
                            size_t size);
FwStatus fw_deserialize_state(ModelInstance *m, const char *function, const unsigned char *buffer, size_t size,
                              ModelSnapshot **s);

/* The integrator (fmu_solver.c): the states from t0 over h [s] to t1 (t0 + h, given exactly: the time
 * reported) in ceil(h / solver_step) equal substeps, model_after_substep after each; *reached is t1, or
 * earlier when the model ended the simulation during the span (fw_terminate_at). FW_ERROR (logged) on
 * a non-finite state or no Newton convergence. */
FwStatus fw_integrate(ModelInstance *m, double t0, double h, double t1, double *reached);

/* The framework's tolerance on times [s] near t: communication points, the model's end time. */
double fw_time_tolerance(double t);

/* ---- shared by the framework's own files (fmu_framework.c, fmu_access.c, fmu_memory.c, fmu_state.c) */

extern const VariableInfo fw_variables[N_VARIABLES]; /* generated: model_table.c */

/* A variable's ModelVariables member in `v`. */
static inline void *fw_field(ModelVariables *v, const VariableInfo *info) { return (char *)v + info->offset; }

/* The types whose member is an int: Integer, Boolean, Enumeration. */
static inline int fw_int_backed(VariableType type) {
    return type == TYPE_INTEGER || type == TYPE_BOOLEAN || type == TYPE_ENUMERATION;
}

/* The size of one element of a variable's ModelVariables member (fmu_framework.h, VariableType). */
size_t fw_member_size(VariableType type);

/* For get and set, from the instance (fmu_framework.c): fw_announce tells model_on_call of a call
 * (FW_CALL_GET, FW_CALL_SET with the variable) and returns the status the call goes on with (a failure
 * of the model puts the instance into the error or fatal state; FW_OK for a model without the hook);
 * fw_prepare_outputs brings the outputs up to date for a get. */
FwStatus fw_announce(ModelInstance *m, FwCall call, const char *function, const VariableInfo *variable);
FwStatus fw_prepare_outputs(ModelInstance *m);

/* The checks of a value (fmu_access.c), also at the end of initialization: element k of a numeric
 * member as a number; FW_OK when `value` is finite and within the variable's min, max and positive,
 * else logged naming the variable and FW_ERROR. */
double fw_number_at(const void *field, VariableType type, size_t k);
FwStatus fw_check_limits(ModelInstance *m, const VariableInfo *info, double value);

/* String and Binary variables ("owned": their bytes are the framework's; fmu_memory.c). */
int fw_owned(const VariableInfo *info);
/* The bytes of an owned variable of `v` (a String's without its terminating NUL). */
const unsigned char *fw_owned_bytes(const ModelVariables *v, const VariableInfo *info, size_t *size);
/* Give an owned variable of `v` a copy of its own of `size` bytes (the previous one is not freed);
 * 0 when out of memory (the variable then holds nothing). */
int fw_owned_assign(ModelVariables *v, const VariableInfo *info, const unsigned char *data, size_t size);
/* Free every owned variable of `v`; copy every one of `from` into `to` (the pointers `to` holds are not
 * its own: a struct copy): 0 when out of memory, `to` then holds copies or nothing, for fw_free_owned. */
void fw_free_owned(ModelVariables *v);
int fw_copy_owned(ModelVariables *to, const ModelVariables *from);
/* Forget (not free) every owned variable of `v`: pointers that mean nothing here (a serialization). */
void fw_forget_owned(ModelVariables *v);
/* Log out of memory (what for) and put the instance into the fatal state. */
void fw_out_of_memory(ModelInstance *m, const char *what);

#endif
