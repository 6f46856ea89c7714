/* FMU state of the shared framework (see fmu_core.h): save, restore, serialize, independent of the
 * FMI version. C99. */
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

#define SNAPSHOT_MAGIC 0x57534654u /* "WSFT" */

struct ModelSnapshot {
    unsigned int magic;
    unsigned int size; /* sizeof(ModelSnapshot): the fixed part of a serialized state */
    ModelState state;
    double time;
    double start_time;
    double stop_time;
    double end_time;
    int stop_time_defined;
    int terminated;
    int outputs_stale;
    long steps_completed;
    char end_reason[sizeof ((ModelInstance *)0)->end_reason];
    ModelVariables v; /* its Strings and Binaries: the snapshot's own copies */
};

static FwStatus take_snapshot(ModelInstance *m, ModelSnapshot *s) {
    memset(s, 0, sizeof *s);
    s->magic = SNAPSHOT_MAGIC;
    s->size = (unsigned int)sizeof *s;
    s->state = m->state;
    s->time = m->time;
    s->start_time = m->start_time;
    s->stop_time = m->stop_time;
    s->end_time = m->end_time;
    s->stop_time_defined = m->stop_time_defined;
    s->terminated = m->terminated;
    s->outputs_stale = m->outputs_stale;
    s->steps_completed = m->steps_completed;
    memcpy(s->end_reason, m->end_reason, sizeof s->end_reason);
    s->v = m->v;
    if (!fw_copy_owned(&s->v, &m->v)) {
        fw_free_owned(&s->v);
        fw_out_of_memory(m, "FMU state");
        return FW_FATAL;
    }
    return FW_OK;
}

FwStatus fw_get_state(ModelInstance *m, const char *function, ModelSnapshot **s) {
    ModelSnapshot *snapshot;
    if (fw_check_state(m, function, FW_NOT_FATAL) != FW_OK) return FW_ERROR;
    if (!s) return FW_ERROR;
    snapshot = *s;
    if (snapshot) fw_free_owned(&snapshot->v); /* reused: its old Strings and Binaries go */
    else snapshot = (ModelSnapshot *)malloc(sizeof *snapshot);
    if (!snapshot) {
        fw_out_of_memory(m, "FMU state");
        return FW_FATAL;
    }
    *s = snapshot;
    return take_snapshot(m, snapshot);
}

static int valid_snapshot(const ModelSnapshot *s) {
    return s->magic == SNAPSHOT_MAGIC && s->size == sizeof *s && (unsigned int)s->state <= (unsigned int)MODEL_FATAL;
}

FwStatus fw_set_state(ModelInstance *m, const char *function, const ModelSnapshot *s) {
    ModelVariables v;
    if (fw_check_state(m, function, FW_NOT_FATAL) != FW_OK) return FW_ERROR;
    if (!s || !valid_snapshot(s)) {
        fw_log(m, FW_ERROR, "%s: not a %s FMU state (wrong magic number or size)", function, MODEL_IDENTIFIER_STRING);
        return FW_ERROR;
    }
    v = s->v;
    if (!fw_copy_owned(&v, &s->v)) { /* before anything changes: out of memory leaves the instance as it was */
        fw_free_owned(&v);
        fw_out_of_memory(m, "FMU state");
        return FW_FATAL;
    }
    fw_free_owned(&m->v);
    m->v = v;
    m->state = s->state;
    m->time = s->time;
    m->start_time = s->start_time;
    m->stop_time = s->stop_time;
    m->end_time = s->end_time;
    m->stop_time_defined = s->stop_time_defined;
    m->terminated = s->terminated;
    m->outputs_stale = s->outputs_stale;
    m->steps_completed = s->steps_completed;
    memcpy(m->end_reason, s->end_reason, sizeof m->end_reason);
    return FW_OK;
}

void fw_free_state(ModelSnapshot *s) {
    if (!s) return;
    fw_free_owned(&s->v);
    free(s);
}

size_t fw_serialized_size(const ModelSnapshot *s) {
    size_t k, n, size = sizeof *s;
    for (k = 0; k < N_VARIABLES; k++)
        if (fw_owned(&fw_variables[k])) {
            fw_owned_bytes(&s->v, &fw_variables[k], &n);
            size += sizeof(unsigned int) + n;
        }
    return size;
}

FwStatus fw_serialize_state(ModelInstance *m, const char *function, const ModelSnapshot *s, unsigned char *buffer,
                            size_t size) {
    ModelSnapshot fixed;
    size_t k, offset = sizeof fixed, needed;
    if (!s || !buffer) return FW_ERROR;
    needed = fw_serialized_size(s);
    if (size < needed) {
        fw_log(m, FW_ERROR, "%s: buffer of %zu bytes, %zu needed", function, size, needed);
        return FW_ERROR;
    }
    fixed = *s;
    fw_forget_owned(&fixed.v); /* pointers mean nothing in another process: the bytes follow */
    memcpy(buffer, &fixed, sizeof fixed);
    for (k = 0; k < N_VARIABLES; k++) {
        if (fw_owned(&fw_variables[k])) {
            size_t n;
            const unsigned char *value = fw_owned_bytes(&s->v, &fw_variables[k], &n);
            unsigned int length = (unsigned int)n;
            memcpy(buffer + offset, &length, sizeof length);
            if (length) memcpy(buffer + offset + sizeof length, value, length);
            offset += sizeof length + length;
        }
    }
    return FW_OK;
}

FwStatus fw_deserialize_state(ModelInstance *m, const char *function, const unsigned char *buffer, size_t size,
                              ModelSnapshot **s) {
    ModelSnapshot *snapshot;
    size_t k, offset = sizeof *snapshot;
    if (!buffer || !s) return FW_ERROR;
    if (size < sizeof *snapshot) {
        fw_log(m, FW_ERROR, "%s: %zu bytes given, a %s state has at least %zu", function, size,
               MODEL_IDENTIFIER_STRING, sizeof *snapshot);
        return FW_ERROR;
    }
    snapshot = (ModelSnapshot *)malloc(sizeof *snapshot);
    if (!snapshot) {
        fw_out_of_memory(m, "FMU state");
        return FW_FATAL;
    }
    memcpy(snapshot, buffer, sizeof *snapshot);
    if (!valid_snapshot(snapshot)) {
        fw_log(m, FW_ERROR, "%s: not a %s state (wrong magic number or size)", function, MODEL_IDENTIFIER_STRING);
        free(snapshot);
        return FW_ERROR;
    }
    fw_forget_owned(&snapshot->v); /* none is the snapshot's own yet */
    for (k = 0; k < N_VARIABLES; k++) {
        if (fw_owned(&fw_variables[k])) {
            unsigned int length;
            if (size - offset < sizeof length) break;
            memcpy(&length, buffer + offset, sizeof length);
            offset += sizeof length;
            if (size - offset < length) break;
            if (!fw_owned_assign(&snapshot->v, &fw_variables[k], buffer + offset, length)) {
                fw_free_state(snapshot);
                fw_out_of_memory(m, "FMU state");
                return FW_FATAL;
            }
            offset += length;
        }
    }
    if (k < N_VARIABLES || offset != size) {
        fw_log(m, FW_ERROR, "%s: %zu bytes given, not a %s state (its String values do not fit)", function, size,
               MODEL_IDENTIFIER_STRING);
        fw_free_state(snapshot);
        return FW_ERROR;
    }
    *s = snapshot;
    return FW_OK;
}
