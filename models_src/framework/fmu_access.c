/* Get and set by value reference, independent of the FMI version (see fmu_core.h, FwAccess): every
 * type, arrays whole, and the checks of a value: its type, whether it may be set now, its limits. The
 * instance itself (its state machine, the outputs a get reads): fmu_framework.c; the memory of String
 * and Binary variables: fmu_memory.c. C99. */
#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

/* ---- the checks of a value -------------------------------------------------------------------- */

static int floating(VariableType type) { return type == TYPE_REAL || type == TYPE_FLOAT32; }

double fw_number_at(const void *field, VariableType type, size_t k) {
    switch (type) {
    case TYPE_REAL: return ((const double *)field)[k];
    case TYPE_FLOAT32: return ((const float *)field)[k];
    case TYPE_INT8: return ((const int8_t *)field)[k];
    case TYPE_UINT8: return ((const uint8_t *)field)[k];
    case TYPE_INT16: return ((const int16_t *)field)[k];
    case TYPE_UINT16: return ((const uint16_t *)field)[k];
    case TYPE_UINT32: return ((const uint32_t *)field)[k];
    case TYPE_INT64: return (double)((const int64_t *)field)[k];
    case TYPE_UINT64: return (double)((const uint64_t *)field)[k];
    default: return ((const int *)field)[k];
    }
}

/* "'name' [unit]", or "'name'" for a variable without a unit: how messages name a variable. */
static const char *named(const VariableInfo *info, char *buffer, size_t size) {
    if (info->unit[0]) snprintf(buffer, size, "'%s' [%s]", info->name, info->unit);
    else snprintf(buffer, size, "'%s'", info->name);
    return buffer;
}

FwStatus fw_check_limits(ModelInstance *m, const VariableInfo *info, double value) {
    char name[160];
    if (value != value || (floating(info->type) && !isfinite(value))) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: not a finite number", value,
               named(info, name, sizeof name));
        return FW_ERROR;
    }
    if (info->positive && !(value > 0.0)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: must be > 0", value, named(info, name, sizeof name));
        return FW_ERROR;
    }
    if ((info->has_min && value < info->min) || (info->has_max && value > info->max)) {
        fw_log(m, FW_ERROR, "invalid value %g for variable %s: must lie in [%g, %g]", value,
               named(info, name, sizeof name), info->has_min ? info->min : -DBL_MAX,
               info->has_max ? info->max : DBL_MAX);
        return FW_ERROR;
    }
    return FW_OK;
}

/* A value-reference is the variable's row in the table; check it and its type (see FwAccess). */
static const VariableInfo *lookup(ModelInstance *m, unsigned int vr, const FwAccess *access, const char *function) {
    const VariableInfo *info;
    if (access->time && vr == FW_VR_TIME && access->type != TYPE_REAL) {
        fw_log(m, FW_ERROR, "%s: variable 'time' (value reference %u) is not of type %s", function, vr,
               access->type_name);
        return NULL;
    }
    if (vr >= N_VARIABLES) {
        fw_log(m, FW_ERROR, "%s: unknown value reference %u", function, vr);
        return NULL;
    }
    info = &fw_variables[vr];
    if (info->type != access->type && !(access->enumerations && info->type == TYPE_ENUMERATION)) {
        fw_log(m, FW_ERROR, "%s: variable '%s' (value reference %u) is not of type %s", function, info->name, vr,
               access->type_name);
        return NULL;
    }
    return info;
}

/* May this variable be set now? FMI 2.0, section 4.2.4 (FMI 3.0, 2.3.2-2.3.4 the same): inputs
 * always; fixed parameters before the end of initialization; tunable parameters also in step mode; a
 * variable with initial exact before the end of initialization, with initial approx before
 * initialization; outputs and others never. */
static FwStatus check_settable(ModelInstance *m, const VariableInfo *info) {
    int settable;
    const char *when;
    if (info->causality == CAUSALITY_INPUT) return FW_OK;
    if (info->causality == CAUSALITY_PARAMETER) {
        settable = m->state != MODEL_STEP_MODE || info->variability == VARIABILITY_TUNABLE;
        when = "after initialization (it is a fixed parameter)";
    } else if (info->initial == INITIAL_EXACT) {
        settable = m->state != MODEL_STEP_MODE;
        when = "after initialization (its start value is set before)";
    } else if (info->initial == INITIAL_APPROX) {
        settable = m->state == MODEL_INSTANTIATED;
        when = "once initialization has begun (its start value is an initial guess)";
    } else {
        settable = 0;
        when = "(it is computed by the model)";
    }
    if (!settable) {
        fw_log(m, FW_ERROR, "variable '%s' cannot be set %s", info->name, when);
        return FW_ERROR;
    }
    return FW_OK;
}

/* ---- get and set ------------------------------------------------------------------------------ */

#define GET_STATES FW_NOT_FATAL
#define SET_STATES (FW_ST(MODEL_INSTANTIATED) | FW_ST(MODEL_INITIALIZATION_MODE) | FW_ST(MODEL_STEP_MODE))

static FwStatus worst(FwStatus a, FwStatus b) { return a > b ? a : b; }

/* The state, the arrays, and the number of values: each variable's elements (an unknown value
 * reference counts one; looking it up reports it). */
static FwStatus begin_access(ModelInstance *m, const char *function, unsigned int allowed, const FwAccess *access,
                             const unsigned int vr[], size_t nvr, const void *values, const void *sizes,
                             size_t n_values) {
    size_t k, total = 0;
    if (fw_check_state(m, function, allowed) != FW_OK) return FW_ERROR;
    if ((nvr > 0 && !vr) || (n_values > 0 && (!values || (access->type == TYPE_BINARY && !sizes)))) {
        fw_log(m, FW_ERROR, "%s: NULL array of value references or values", function);
        return FW_ERROR;
    }
    for (k = 0; k < nvr; k++) total += vr[k] < N_VARIABLES ? fw_variables[vr[k]].n_elements : 1;
    if (total != n_values) {
        fw_log(m, FW_ERROR, "%s: nValues = %zu, but the %zu value reference(s) given have %zu value(s)", function,
               n_values, nvr, total);
        return FW_ERROR;
    }
    return FW_OK;
}

/* The variable of a get, announced to the model; NULL when refused or failed (*status says). */
static const VariableInfo *get_one(ModelInstance *m, const char *function, unsigned int vr, const FwAccess *access,
                                   FwStatus *status) {
    const VariableInfo *info = lookup(m, vr, access, function);
    FwStatus announced;
    if (!info) {
        *status = FW_ERROR;
        return NULL;
    }
    announced = fw_announce(m, FW_CALL_GET, function, info);
    *status = worst(*status, announced);
    return announced >= FW_ERROR ? NULL : info;
}

/* Element e of a variable's member into element j of the importer's array. */
static void load(const VariableInfo *info, const void *field, size_t e, const FwAccess *access, void *values,
                 size_t sizes[], size_t j) {
    if (fw_int_backed(info->type)) {
        const int x = ((const int *)field)[e];
        if (access->int_as == FW_INT_AS_BOOL) ((bool *)values)[j] = x != 0;
        else if (access->int_as == FW_INT_AS_INT64) ((int64_t *)values)[j] = x;
        else ((int *)values)[j] = x;
    } else if (info->type == TYPE_BINARY) {
        ((const unsigned char **)values)[j] = ((const FwBinary *)field)[e].data;
        sizes[j] = ((const FwBinary *)field)[e].size;
    } else {
        const size_t size = fw_member_size(info->type);
        memcpy((char *)values + j * size, (const char *)field + e * size, size);
    }
}

FwStatus fw_get(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                void *values, size_t sizes[], size_t n_values) {
    FwStatus status = begin_access(m, function, GET_STATES, access, vr, nvr, values, sizes, n_values);
    size_t k, e, at = 0;
    if (status == FW_OK) status = fw_prepare_outputs(m);
    for (k = 0; k < nvr && status < FW_ERROR; k++) {
        const VariableInfo *info;
        if (access->time && vr[k] == FW_VR_TIME && access->type == TYPE_REAL) {
            ((double *)values)[at++] = m->time;
            continue;
        }
        info = get_one(m, function, vr[k], access, &status);
        if (!info) break;
        for (e = 0; e < info->n_elements; e++) load(info, fw_field(&m->v, info), e, access, values, sizes, at + e);
        at += info->n_elements;
    }
    return status;
}

/* One value of a variable's member type. */
typedef union {
    double f64;
    float f32;
    int8_t i8;
    uint8_t u8;
    int16_t i16;
    uint16_t u16;
    int i;
    uint32_t u32;
    int64_t i64;
    uint64_t u64;
    const char *s;
    FwBinary binary;
} Element;

/* Element j of the importer's array as the variable's member type; 0 when it does not fit (an Int64
 * for an Enumeration, whose member is an int). */
static int fetch(const VariableInfo *info, const FwAccess *access, const void *values, const size_t sizes[],
                 size_t j, Element *x) {
    if (fw_int_backed(info->type)) {
        if (access->int_as == FW_INT_AS_BOOL) x->i = ((const bool *)values)[j] ? 1 : 0;
        else if (access->int_as == FW_INT_AS_INT64) {
            const int64_t y = ((const int64_t *)values)[j];
            if (y < INT_MIN || y > INT_MAX) return 0;
            x->i = (int)y;
        } else x->i = ((const int *)values)[j];
        if (info->type == TYPE_BOOLEAN) x->i = x->i != 0;
    } else if (info->type == TYPE_BINARY) {
        x->binary.data = ((const unsigned char *const *)values)[j];
        x->binary.size = sizes[j];
    } else memcpy(x, (const char *)values + j * fw_member_size(info->type), fw_member_size(info->type));
    return 1;
}

/* Store a String or Binary value (a scalar): the instance's own copy; *previous the old value, for
 * the caller to free or put back. */
static FwStatus store_owned(ModelInstance *m, const VariableInfo *info, const Element *x, Element *previous) {
    void *field = fw_field(&m->v, info);
    const unsigned char *data = info->type == TYPE_BINARY ? x->binary.data : (const unsigned char *)x->s;
    memcpy(previous, field, fw_member_size(info->type));
    if (!fw_owned_assign(&m->v, info, data, info->type == TYPE_BINARY ? x->binary.size : strlen(x->s))) {
        memcpy(field, previous, fw_member_size(info->type));
        fw_out_of_memory(m, info->type == TYPE_BINARY ? "a Binary variable" : "a String variable");
        return FW_FATAL;
    }
    return FW_OK;
}

/* Store the values of one variable (an array whole) from element `at` of the importer's array. In step
 * mode each is checked at once: against the table's limits, and a tunable parameter also by
 * model_check_parameters (refused: the old value stays). Before, the checks wait for the end of
 * initialization, where every parameter is checked together. */
static FwStatus set_one(ModelInstance *m, const char *function, const FwAccess *access, unsigned int vr,
                        const void *values, const size_t sizes[], size_t at) {
    const VariableInfo *info;
    const size_t size = vr < N_VARIABLES ? fw_member_size(fw_variables[vr].type) : 0;
    FwStatus status;
    Element x, previous;
    unsigned char *saved = NULL; /* an array parameter's values before, in step mode */
    void *field;
    size_t e;
    int recheck;
    if (access->time && vr == FW_VR_TIME && access->type == TYPE_REAL) {
        fw_log(m, FW_ERROR, "%s: the independent variable 'time' (value reference %u) cannot be set", function, vr);
        return FW_ERROR;
    }
    info = lookup(m, vr, access, function);
    if (!info || check_settable(m, info) != FW_OK) return FW_ERROR;
    for (e = 0; e < info->n_elements; e++) {
        char name[160];
        if (!fetch(info, access, values, sizes, at + e, &x)) {
            fw_log(m, FW_ERROR, "%s: invalid value %lld for variable %s: not an item's value", function,
                   (long long)((const int64_t *)values)[at + e], named(info, name, sizeof name));
            return FW_ERROR;
        }
        if ((info->type == TYPE_STRING && !x.s) || (info->type == TYPE_BINARY && !x.binary.data && x.binary.size)) {
            fw_log(m, FW_ERROR, "%s: NULL is no value for %s variable '%s'", function,
                   info->type == TYPE_STRING ? "String" : "Binary", info->name);
            return FW_ERROR;
        }
    }
    status = fw_announce(m, FW_CALL_SET, function, info);
    if (status >= FW_ERROR) return status;
    field = fw_field(&m->v, info);
    if (fw_owned(info)) {
        fetch(info, access, values, sizes, at, &x);
        if (store_owned(m, info, &x, &previous) != FW_OK) return FW_FATAL;
    } else {
        if (m->state == MODEL_STEP_MODE) {
            for (e = 0; e < info->n_elements; e++) {
                fetch(info, access, values, sizes, at + e, &x);
                if (fw_check_limits(m, info, fw_number_at(&x, info->type, 0)) != FW_OK) return FW_ERROR;
            }
        }
        if (info->n_elements == 1) memcpy(&previous, field, size);
        else if (m->state == MODEL_STEP_MODE && info->causality == CAUSALITY_PARAMETER) {
            saved = (unsigned char *)malloc(size * info->n_elements);
            if (!saved) {
                fw_out_of_memory(m, "setting an array");
                return FW_FATAL;
            }
            memcpy(saved, field, size * info->n_elements);
        }
        for (e = 0; e < info->n_elements; e++) {
            fetch(info, access, values, sizes, at + e, &x);
            memcpy((char *)field + e * size, &x, size);
        }
    }
    recheck = m->state == MODEL_STEP_MODE && info->causality == CAUSALITY_PARAMETER;
    if (recheck && model_check_parameters(m) != FW_OK) { /* refused: the old value stays */
        if (fw_owned(info)) {
            size_t n;
            free((void *)fw_owned_bytes(&m->v, info, &n));
            memcpy(field, &previous, size);
        } else memcpy(field, saved ? (const void *)saved : (const void *)&previous, size * info->n_elements);
        free(saved);
        return FW_ERROR;
    }
    free(saved);
    if (info->type == TYPE_STRING) free((void *)previous.s);
    else if (info->type == TYPE_BINARY) free((void *)previous.binary.data);
    m->outputs_stale = 1;
    return status;
}

FwStatus fw_set(ModelInstance *m, const char *function, const FwAccess *access, const unsigned int vr[], size_t nvr,
                const void *values, const size_t sizes[], size_t n_values) {
    FwStatus status = begin_access(m, function, SET_STATES, access, vr, nvr, values, sizes, n_values);
    size_t k, at = 0;
    for (k = 0; k < nvr && status < FW_ERROR; k++) {
        status = worst(status, set_one(m, function, access, vr[k], values, sizes, at));
        at += vr[k] < N_VARIABLES ? fw_variables[vr[k]].n_elements : 1;
    }
    return status;
}
