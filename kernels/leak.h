/* Leak control for volume queries: per-corner weights that drop probes the point cannot see.
 *
 * visibility (DDGI; Majercik et al. 2019, "Dynamic Diffuse Global Illumination with Ray-Traced
 * Irradiance Fields"): each probe stores an O x O octahedral map of the mean and mean-square
 * distance to the geometry it sees (shgrid/bake.py). For a point at distance d from the probe in
 * direction w, Chebyshev's inequality bounds the chance that the point is visible:
 * var / (var + (d - mean)^2) when d > mean, cubed to sharpen it. DDGI's smooth back-face term
 * ((dot(to_probe, n) + 1) / 2)^2 + 0.2 is left out: with the normal offset already applied it
 * only biased open-space points (Cornell box vs Mitsuba, median error 9.4 % with it, 7.3 %
 * without; validation/score.py), and the two_rooms leak came out lower without it as well.
 *
 * Relocated probes (the volume's relocation layer, shgrid/bake/relocate.py) keep their grid
 * point's trilinear weight; the leak tests measure from where they were captured.
 *
 * Octahedral map (shgrid.volume.octahedral_texel): (x, z) / (|x| + |y| + |z|), the lower
 * hemisphere folded over the diagonals; texel r * O + c, column from x, row from z.
 */
#ifndef SHGRID_LEAK_H
#define SHGRID_LEAK_H

#include "volume_sample.h"

#define LEAK_NONE 0
#define LEAK_VALIDITY 1
#define LEAK_VISIBILITY 2
#define LEAK_TRACE 3
#define LEAK_MIN_WEIGHT 1e-6f   /* as DDGI: a probe is never dropped entirely by the Chebyshev test */

inline int oct_texel(float x, float y, float z, int size)
{
    const float l1 = (x < 0 ? -x : x) + (y < 0 ? -y : y) + (z < 0 ? -z : z);
    float u = x / l1, w = z / l1;
    if (y < 0) {
        const float au = u < 0 ? -u : u, aw = w < 0 ? -w : w;
        const float u2 = (1.0f - aw) * (u >= 0 ? 1.0f : -1.0f);
        w = (1.0f - au) * (w >= 0 ? 1.0f : -1.0f);
        u = u2;
    }
    int c = (int)((u + 1.0f) * 0.5f * size), r = (int)((w + 1.0f) * 0.5f * size);
    c = c < 0 ? 0 : (c >= size ? size - 1 : c);
    r = r < 0 ? 0 : (r >= size ? size - 1 : r);
    return r * size + c;
}

/* Chebyshev weights of the cell's corners for the point p with unit normal n, measured from where
 * each probe stands (volume_probe_moved: its grid point plus its relocation offset when relocated):
 * the distance maps were captured there. */
inline void visibility_weights(__global const float *restrict visibility, const int vis_size,
                               __global const float *restrict offsets, const int relocated,
                               const volume_grid g, const volume_cell *cell,
                               float px, float py, float pz, float nx, float ny, float nz, float *extra)
{
    #pragma unroll
    for (int corner = 0; corner < 8; ++corner) {
        const int idx = cell->idx[corner];
        const float3 q = volume_probe_moved(g, offsets, relocated, idx);
        const float vx = px - q.x, vy = py - q.y, vz = pz - q.z;
        const float d = SQRTF(vx * vx + vy * vy + vz * vz);
        float w = 1.0f;
        if (d > 0.0f) {
            const float inv = 1.0f / d;
            __global const float *m = visibility + ((size_t)idx * vis_size * vis_size
                                                    + oct_texel(vx * inv, vy * inv, vz * inv, vis_size)) * 2;
            const float mean = m[0], var = ABS_F(m[1] - mean * mean);
            if (d > mean) {
                const float t = d - mean;
                float cheb = var / (var + t * t);
                w *= cheb * cheb * cheb;
            }
        }
        extra[corner] = w > LEAK_MIN_WEIGHT ? w : LEAK_MIN_WEIGHT;
    }
}

/* A query point: unit normal u and the sample point p = position + normal_offset * u. Returns 0
 * for a zero-length or non-finite normal or a non-finite position: the host then validates the
 * input itself (it names the first bad row) instead of checking every point up front. */
inline int query_point(__global const float *restrict positions, __global const float *restrict normals, int i,
                       float normal_offset, float *u, float *p)
{
    float ux = normals[3 * i], uy = normals[3 * i + 1], uz = normals[3 * i + 2];
    const float len2 = ux * ux + uy * uy + uz * uz;
    const float inv_len = 1.0f / SQRTF(len2);
    u[0] = ux * inv_len; u[1] = uy * inv_len; u[2] = uz * inv_len;
    int ok = len2 > 0.0f && len2 < INFINITY;   /* false for NaN too */
    for (int k = 0; k < 3; ++k) {
        const float x = positions[3 * i + k];
        ok &= (x - x) == 0.0f;                   /* false for NaN and +-Inf */
        p[k] = x + normal_offset * u[k];
    }
    if (!ok) {   /* keep bad points harmless until the host has named them */
        u[0] = 0.0f; u[1] = 1.0f; u[2] = 0.0f;
        p[0] = p[1] = p[2] = 0.0f;
    }
    return ok;
}

/* Store a query result, clamped at 0 when asked. */
inline void query_store(__global float *restrict out, int i, float3 e, int clamp_negative)
{
    if (clamp_negative) {
        e.x = e.x > 0.0f ? e.x : 0.0f;
        e.y = e.y > 0.0f ? e.y : 0.0f;
        e.z = e.z > 0.0f ? e.z : 0.0f;
    }
    out[3 * i] = e.x;
    out[3 * i + 1] = e.y;
    out[3 * i + 2] = e.z;
}

#endif
