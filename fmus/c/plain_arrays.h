/* Reader of the plain weight format of controllers/narx/plain_format.py (docs/narx.md, "Plain weight format").
 *
 * A file is the magic "FLXNET1\n", a kind string and named int32 / float64 arrays with their shapes, all
 * little-endian. plain_read_file loads one into memory allocated through the FMU's callbacks; plain_parse
 * indexes it (no copies); plain_take_* look up an array, check its dtype and shape and convert it. Every
 * function reports a fault as a sentence in `error` (the caller prefixes the file name). */
#ifndef FLEXSAT_PLAIN_ARRAYS_H
#define FLEXSAT_PLAIN_ARRAYS_H

#include <stddef.h>
#include <stdint.h>

#define PLAIN_MAX_ARRAYS 32
#define PLAIN_MAX_DIMS 4
#define PLAIN_NAME_BYTES 64
#define PLAIN_ERROR_BYTES 256
#define PLAIN_MAX_FILE_BYTES (64u * 1024u * 1024u)

enum { PLAIN_INT32 = 1, PLAIN_FLOAT64 = 2 };

typedef struct {
    char name[PLAIN_NAME_BYTES];
    int dtype;
    int ndim;
    uint32_t dims[PLAIN_MAX_DIMS];
    size_t count;                       /* product of dims */
    const unsigned char *data;          /* little-endian values inside the file's bytes */
} PlainArray;

typedef struct {
    char kind[PLAIN_NAME_BYTES];
    int count;
    PlainArray arrays[PLAIN_MAX_ARRAYS];
} PlainFile;

typedef void *(*PlainAllocate)(size_t n, size_t size);

/* The bytes of `path` in *bytes (allocated with `allocate`, the caller frees them); 0 and `error` on failure. */
int plain_read_file(const char *path, PlainAllocate allocate, unsigned char **bytes, size_t *size, char *error);

int plain_parse(const unsigned char *bytes, size_t size, PlainFile *file, char *error);

/* The array `name` with `ndim` dimensions, dims[k] = expected[k] where expected[k] >= 0 (-1: any); NULL and
 * `error` if it is absent or has another dtype or shape. */
const PlainArray *plain_array(const PlainFile *file, const char *name, int dtype, int ndim, const long *expected,
                              char *error);

/* Element k of an array. */
double plain_float64(const PlainArray *a, size_t k);
int32_t plain_int32(const PlainArray *a, size_t k);

#endif
