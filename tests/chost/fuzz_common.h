/* What the random call-sequence programs fuzz.c (FMI 2) and fuzz3.c (FMI 3) share: the generator, the values
 * they set and how they damage a serialized state. */
#ifndef FLEXSAT_FUZZ_COMMON_H
#define FLEXSAT_FUZZ_COMMON_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static uint64_t rng_state;

static void seed_random(const char *text) { rng_state = strtoull(text, NULL, 10) * 2654435761ULL + 1; }

static uint64_t next_random(void) {
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return rng_state;
}

static int pick(int n) { return (int)(next_random() % (uint64_t)n); }

static double any_value(void) {
    static const double special[] = {0.0, -1.0, 1.0, 1e300, -1e300, 1e-300, 0.01, -0.01, 100.0};
    switch (pick(6)) {
    case 0: return NAN;
    case 1: return pick(2) ? INFINITY : -INFINITY;
    case 2: return special[pick(9)];
    default: return ((double)pick(20001) - 10000.0) * 1e-3;
    }
}

/* A copy of blob[0..size) (malloc'd), maybe truncated or with a header byte flipped; *used: its length. */
static unsigned char *damaged_copy(const void *blob, size_t size, size_t *used) {
    unsigned char *copy = (unsigned char *)malloc(size);
    memcpy(copy, blob, size);
    *used = size;
    switch (pick(4)) {
    case 0: *used = size - 1 - (size_t)pick((int)size - 1); break;                  /* truncated */
    case 1: copy[pick((int)(size < 64 ? size : 64))] ^= 0x5a; break;                /* header corrupted */
    default: break;
    }
    return copy;
}

#endif
