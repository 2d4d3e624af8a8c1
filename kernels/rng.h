/* Counter-based random numbers: every sample is a pure function of (seed, probe, ray, sample,
 * dimension), so a bake gives the same bits whatever the chunking and the device's schedule. */
#ifndef SHGRID_RNG_H
#define SHGRID_RNG_H

/* A 32-bit integer hash (Wellons' lowbias32, "Hash Prospector"). */
inline uint rng_mix(uint x)
{
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

/* 24 random bits from five counters. */
inline uint rng_bits24(uint seed, uint probe, uint ray, uint sample, uint dim)
{
    uint h = rng_mix(seed ^ 0x9e3779b9U);
    h = rng_mix(h ^ probe);
    h = rng_mix(h ^ (ray * 0x85ebca6bU));
    h = rng_mix(h ^ (sample * 0xc2b2ae35U) ^ (dim << 24));
    return h >> 8;
}

/* A float in [0, 1) from five counters. */
inline float rng_uniform(uint seed, uint probe, uint ray, uint sample, uint dim)
{
    return (float)rng_bits24(seed, probe, ray, sample, dim) * (1.0f / 16777216.0f);
}

/* Low-discrepancy sample sets (Halton 1964; Cranley & Patterson 1976): the radical inverse of s in
 * base 2 or 3, as 24 bits (floor(2^24 phi_b(s))), and rng_rotated, point s of such a set shifted
 * modulo 1 by one random offset per (seed, probe, ray, dim): the samples of one point stay
 * stratified, their mean unbiased. Sums are taken on the 24-bit integers, so the kernels and the
 * float64 mirror (shgrid/reference/capture.py) give the same numbers; for s = 0 the radical inverse
 * is 0 and rng_rotated is rng_uniform(seed, probe, ray, 0, dim) exactly. */
inline uint rng_radinv2_24(uint s)
{
    s = (s << 16) | (s >> 16);
    s = ((s & 0x00ff00ffU) << 8) | ((s & 0xff00ff00U) >> 8);
    s = ((s & 0x0f0f0f0fU) << 4) | ((s & 0xf0f0f0f0U) >> 4);
    s = ((s & 0x33333333U) << 2) | ((s & 0xccccccccU) >> 2);
    s = ((s & 0x55555555U) << 1) | ((s & 0xaaaaaaaaU) >> 1);
    return s >> 8;
}

inline uint rng_radinv3_24(uint s)
{
    ulong digits = 0, scale = 1;   /* phi_3(s) = digits / scale, s's base-3 digits mirrored */
    for (; s > 0; s /= 3) {   /* at most 21 digits: scale < 2^34, digits << 24 < 2^58 */
        digits = 3 * digits + s % 3;
        scale *= 3;
    }
    return (uint)((digits << 24) / scale);
}

inline float rng_rotated(uint seed, uint probe, uint ray, uint dim, uint point24)
{
    return (float)((rng_bits24(seed, probe, ray, 0u, dim) + point24) & 0xffffffU) * (1.0f / 16777216.0f);
}

#endif
