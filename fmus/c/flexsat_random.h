/* Seedable Gaussian noise for the C FMUs.
 *
 * Uniforms: xoshiro256** 1.0 (Blackman & Vigna, https://prng.di.unimi.it/), state seeded from a 64-bit seed by
 * splitmix64 (four successive outputs). Doubles in [0, 1): the top 53 bits times 2^-53. Normals: the
 * Box-Muller transform of two uniforms u1, u2, z0 = sqrt(-2 ln(1 - u1)) cos(2 pi u2), z1 = ... sin(2 pi u2),
 * the second one kept for the next draw. The whole generator state is a plain struct (FMU state get/set).
 * Not numpy's stream: the C and Python plants agree in distribution, not draw for draw.
 */
#ifndef FLEXSAT_RANDOM_H
#define FLEXSAT_RANDOM_H

#include <stdint.h>

typedef struct {
    uint64_t s[4];
    double spare;
    int has_spare;
} NormalGenerator;

void normal_seed(NormalGenerator *g, uint64_t seed);
double normal_draw(NormalGenerator *g);

#endif
