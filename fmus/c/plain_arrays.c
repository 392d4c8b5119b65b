/* Reader of the plain weight format (plain_arrays.h). */
#include <stdio.h>
#include <string.h>

#include "plain_arrays.h"

static uint32_t le32(const unsigned char *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

int plain_read_file(const char *path, PlainAllocate allocate, unsigned char **bytes, size_t *size, char *error) {
    FILE *f = fopen(path, "rb");
    long length;
    *bytes = NULL;
    *size = 0;
    if (!f) {
        snprintf(error, PLAIN_ERROR_BYTES, "cannot open it (missing or unreadable)");
        return 0;
    }
    if (fseek(f, 0, SEEK_END) != 0 || (length = ftell(f)) < 0 || fseek(f, 0, SEEK_SET) != 0) {
        fclose(f);
        snprintf(error, PLAIN_ERROR_BYTES, "cannot read its size");
        return 0;
    }
    if ((unsigned long)length > PLAIN_MAX_FILE_BYTES) {
        fclose(f);
        snprintf(error, PLAIN_ERROR_BYTES, "%ld bytes, more than the limit of %u", length, PLAIN_MAX_FILE_BYTES);
        return 0;
    }
    *bytes = (unsigned char *)allocate((size_t)length + 1, 1);
    if (!*bytes) {
        fclose(f);
        snprintf(error, PLAIN_ERROR_BYTES, "out of memory reading %ld bytes", length);
        return 0;
    }
    if (fread(*bytes, 1, (size_t)length, f) != (size_t)length) {
        fclose(f);
        snprintf(error, PLAIN_ERROR_BYTES, "read error");
        return 0;                      /* the caller frees *bytes */
    }
    fclose(f);
    *size = (size_t)length;
    return 1;
}

/* Reads a length-prefixed ASCII string at *pos into out (at most PLAIN_NAME_BYTES - 1 characters). */
static int take_string(const unsigned char *b, size_t size, size_t *pos, char *out, const char *what, char *error) {
    uint32_t n;
    uint32_t k;
    if (size - *pos < 4) {
        snprintf(error, PLAIN_ERROR_BYTES, "truncated at byte %u (the length of %s)", (unsigned)*pos, what);
        return 0;
    }
    n = le32(b + *pos);
    *pos += 4;
    if (n == 0 || n >= PLAIN_NAME_BYTES || size - *pos < n) {
        snprintf(error, PLAIN_ERROR_BYTES, "bad %s at byte %u (length %u)", what, (unsigned)*pos, (unsigned)n);
        return 0;
    }
    for (k = 0; k < n; k++) {
        if (b[*pos + k] < 32 || b[*pos + k] > 126) {
            snprintf(error, PLAIN_ERROR_BYTES, "bad %s at byte %u (not printable ASCII)", what, (unsigned)*pos);
            return 0;
        }
        out[k] = (char)b[*pos + k];
    }
    out[n] = '\0';
    *pos += n;
    return 1;
}

int plain_parse(const unsigned char *b, size_t size, PlainFile *file, char *error) {
    size_t pos = 8;
    uint32_t count, k;
    memset(file, 0, sizeof *file);
    if (size < 8 || memcmp(b, "FLXNET1\n", 8) != 0) {
        snprintf(error, PLAIN_ERROR_BYTES, "not a flexsat plain weight file (bad magic; expected \"FLXNET1\\n\")");
        return 0;
    }
    if (!take_string(b, size, &pos, file->kind, "kind", error)) return 0;
    if (size - pos < 4) {
        snprintf(error, PLAIN_ERROR_BYTES, "truncated at byte %u (the array count)", (unsigned)pos);
        return 0;
    }
    count = le32(b + pos);
    pos += 4;
    if (count > PLAIN_MAX_ARRAYS) {
        snprintf(error, PLAIN_ERROR_BYTES, "%u arrays, more than the limit of %d", (unsigned)count, PLAIN_MAX_ARRAYS);
        return 0;
    }
    for (k = 0; k < count; k++) {
        PlainArray *a = &file->arrays[k];
        size_t item, d;
        if (!take_string(b, size, &pos, a->name, "array name", error)) return 0;
        if (size - pos < 8) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: truncated at byte %u", a->name, (unsigned)pos);
            return 0;
        }
        a->dtype = (int)le32(b + pos);
        a->ndim = (int)le32(b + pos + 4);
        pos += 8;
        if (a->dtype != PLAIN_INT32 && a->dtype != PLAIN_FLOAT64) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: unknown dtype code %d (1 = int32, 2 = float64)", a->name,
                     a->dtype);
            return 0;
        }
        if (a->ndim < 0 || a->ndim > PLAIN_MAX_DIMS || size - pos < 4u * (size_t)a->ndim) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: bad dimension count %d", a->name, a->ndim);
            return 0;
        }
        a->count = 1;
        for (d = 0; d < (size_t)a->ndim; d++) {
            a->dims[d] = le32(b + pos);
            pos += 4;
            if (a->dims[d] > PLAIN_MAX_FILE_BYTES) {
                snprintf(error, PLAIN_ERROR_BYTES, "array %s: dimension %u is %u", a->name, (unsigned)d,
                         (unsigned)a->dims[d]);
                return 0;
            }
            a->count *= a->dims[d];
            if (a->count > PLAIN_MAX_FILE_BYTES) {
                snprintf(error, PLAIN_ERROR_BYTES, "array %s: too many elements", a->name);
                return 0;
            }
        }
        item = a->dtype == PLAIN_INT32 ? 4 : 8;
        if ((size - pos) / item < a->count) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s: truncated (%u values announced, file ends at byte %u)",
                     a->name, (unsigned)a->count, (unsigned)size);
            return 0;
        }
        a->data = b + pos;
        pos += item * a->count;
        file->count++;
    }
    if (pos != size) {
        snprintf(error, PLAIN_ERROR_BYTES, "%u bytes after the last array", (unsigned)(size - pos));
        return 0;
    }
    return 1;
}

const PlainArray *plain_array(const PlainFile *file, const char *name, int dtype, int ndim, const long *expected,
                              char *error) {
    int k, d;
    for (k = 0; k < file->count; k++) {
        const PlainArray *a = &file->arrays[k];
        if (strcmp(a->name, name) != 0) continue;
        if (a->dtype != dtype) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s is %s, expected %s", name,
                     a->dtype == PLAIN_INT32 ? "int32" : "float64", dtype == PLAIN_INT32 ? "int32" : "float64");
            return NULL;
        }
        if (a->ndim != ndim) {
            snprintf(error, PLAIN_ERROR_BYTES, "array %s has %d dimensions, expected %d", name, a->ndim, ndim);
            return NULL;
        }
        for (d = 0; d < ndim; d++)
            if (expected[d] >= 0 && (long)a->dims[d] != expected[d]) {
                snprintf(error, PLAIN_ERROR_BYTES, "array %s: dimension %d is %u, expected %ld", name, d,
                         (unsigned)a->dims[d], expected[d]);
                return NULL;
            }
        return a;
    }
    snprintf(error, PLAIN_ERROR_BYTES, "no array %s", name);
    return NULL;
}

double plain_float64(const PlainArray *a, size_t k) {
    const unsigned char *p = a->data + 8 * k;
    uint64_t bits = (uint64_t)le32(p) | (uint64_t)le32(p + 4) << 32;
    double value;
    memcpy(&value, &bits, sizeof value);
    return value;
}

int32_t plain_int32(const PlainArray *a, size_t k) {
    uint32_t bits = le32(a->data + 4 * k);
    int32_t value;
    memcpy(&value, &bits, sizeof value);
    return value;
}
