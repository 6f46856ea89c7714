/* The memory of the String and Binary variables of the shared framework (see fmu_core.h): every one
 * holds a copy of its own, owned by the instance. C99. */
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

void fw_out_of_memory(ModelInstance *m, const char *what) {
    fw_log(m, FW_FATAL, "out of memory (%s)", what);
    m->state = MODEL_FATAL;
}

int fw_owned(const VariableInfo *info) { return info->type == TYPE_STRING || info->type == TYPE_BINARY; }

const unsigned char *fw_owned_bytes(const ModelVariables *v, const VariableInfo *info, size_t *size) {
    const void *field = (const char *)v + info->offset;
    if (info->type == TYPE_BINARY) {
        *size = ((const FwBinary *)field)->size;
        return ((const FwBinary *)field)->data;
    } else {
        const char *s = *(const char *const *)field;
        *size = s ? strlen(s) : 0;
        return (const unsigned char *)s;
    }
}

int fw_owned_assign(ModelVariables *v, const VariableInfo *info, const unsigned char *data, size_t size) {
    void *field = fw_field(v, info);
    unsigned char *copy = (unsigned char *)malloc(size + 1);
    if (copy) {
        if (size) memcpy(copy, data, size);
        copy[size] = '\0'; /* a String's end; a Binary's too, unseen */
    }
    if (info->type == TYPE_BINARY) {
        ((FwBinary *)field)->data = copy;
        ((FwBinary *)field)->size = copy ? size : 0;
    } else *(const char **)field = (const char *)copy;
    return copy != NULL;
}

void fw_free_owned(ModelVariables *v) {
    size_t k, size;
    for (k = 0; k < N_VARIABLES; k++) {
        if (fw_owned(&fw_variables[k])) {
            free((void *)fw_owned_bytes(v, &fw_variables[k], &size));
            memset(fw_field(v, &fw_variables[k]), 0, fw_member_size(fw_variables[k].type));
        }
    }
}

void fw_forget_owned(ModelVariables *v) {
    size_t k;
    for (k = 0; k < N_VARIABLES; k++)
        if (fw_owned(&fw_variables[k])) memset(fw_field(v, &fw_variables[k]), 0, fw_member_size(fw_variables[k].type));
}

int fw_copy_owned(ModelVariables *to, const ModelVariables *from) {
    size_t k, size;
    int ok = 1;
    for (k = 0; k < N_VARIABLES; k++) {
        const VariableInfo *info = &fw_variables[k];
        if (fw_owned(info)) {
            const unsigned char *data = fw_owned_bytes(from, info, &size);
            if (ok) ok = fw_owned_assign(to, info, data, size);
            else memset(fw_field(to, info), 0, fw_member_size(info->type));
        }
    }
    return ok;
}

void fw_set_string_concat(ModelInstance *m, const char **field, const char *a, const char *b) {
    size_t na, nb;
    char *copy;
    if (!a) a = "";
    if (!b) b = "";
    na = strlen(a);
    nb = strlen(b);
    /* unchanged: keep the copy, and with it the pointer an importer may still hold */
    if (*field && strlen(*field) == na + nb && memcmp(*field, a, na) == 0 && memcmp(*field + na, b, nb) == 0) return;
    copy = (char *)malloc(na + nb + 1);
    if (!copy) {
        fw_out_of_memory(m, "a String variable");
        return;
    }
    memcpy(copy, a, na);
    memcpy(copy + na, b, nb);
    copy[na + nb] = '\0';
    free((char *)*field); /* after the copy: a or b may be the old value itself */
    *field = copy;
}

void fw_set_string(ModelInstance *m, const char **field, const char *value) {
    fw_set_string_concat(m, field, value, "");
}

void fw_set_binary(ModelInstance *m, FwBinary *field, const unsigned char *data, size_t size) {
    unsigned char *copy;
    if (field->data && field->size == size && (size == 0 || memcmp(field->data, data, size) == 0)) return;
    copy = (unsigned char *)malloc(size + 1);
    if (!copy) {
        fw_out_of_memory(m, "a Binary variable");
        return;
    }
    if (size) memcpy(copy, data, size);
    copy[size] = '\0';
    free((void *)field->data); /* after the copy: data may be the old value itself */
    field->data = copy;
    field->size = size;
}
