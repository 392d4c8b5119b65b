/* Seedable Gaussian noise: xoshiro256** + Box-Muller (see flexsat_random.h). */
#include <math.h>

#include "flexsat_random.h"

static uint64_t splitmix64(uint64_t *x) {
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t next(NormalGenerator *g) {
    uint64_t *s = g->s;
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

static double uniform(NormalGenerator *g) { return (double)(next(g) >> 11) * 0x1.0p-53; }

void normal_seed(NormalGenerator *g, uint64_t seed) {
    int k;
    for (k = 0; k < 4; k++) g->s[k] = splitmix64(&seed);
    g->spare = 0.0;
    g->has_spare = 0;
}

double normal_draw(NormalGenerator *g) {
    const double two_pi = 6.283185307179586476925;
    double radius, angle;
    if (g->has_spare) {
        g->has_spare = 0;
        return g->spare;
    }
    radius = sqrt(-2.0 * log(1.0 - uniform(g)));
    angle = two_pi * uniform(g);
    g->spare = radius * sin(angle);
    g->has_spare = 1;
    return radius * cos(angle);
}
