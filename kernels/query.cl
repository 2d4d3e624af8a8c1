/* Irradiance queries from a probe volume (sampling: kernels/volume_sample.h; leak control:
 * kernels/leak.h): the point is moved normal_offset along its normal, the 8 probes of its cell are
 * blended (leak_mode none: trilinear; validity: invalid probes left out; visibility: also the
 * Chebyshev test of the probes' distance maps), and E(n) = sum_lm A_l sigma_l L_lm Y_lm(n); points
 * outside the box are clamped and counted. Tracing the scene (leak "trace", exact direct light)
 * is kernels/query_scene.cl.
 *
 * records: (nprobes, VOLUME_RECORD) (shgrid/volume/record.py); nearest: (nprobes,); visibility:
 * (nprobes, O*O, 2) (unused unless leak_mode is visibility); probe_offsets: (nprobes, 3), the
 * relocation layer (read only when relocated; trilinear weights stay the grid's, the visibility
 * test measures from the moved probes); positions, normals: (N, 3) (normals
 * normalised here); out: (N, 3);
 * outside: 2 counters, points outside the box and points with a bad position or normal (the host
 * then finds and names them). Host side: shgrid/volume/query.py (QueryArgs names these arguments);
 * float64 mirror: shgrid/reference/query.py.
 */
#include "leak.h"

#ifndef QUERY_POINTS_PER_ITEM
#error "kernels/query.cl: QUERY_POINTS_PER_ITEM missing: build through shgrid.core.cl (shgrid.volume.query.query_defines)"
#endif

__kernel void query(__global const float *restrict records,
                    __global const int *restrict nearest,
                    __global const float *restrict visibility, const int vis_size, const int leak_mode,
                    __global const float *restrict probe_offsets, const int relocated,
                    __global const float *restrict positions,
                    __global const float *restrict normals,
                    __global float *restrict out,
                    __global int *restrict outside,
                    const float lx, const float ly, const float lz,
                    const float hx, const float hy, const float hz,
                    const int nx, const int ny, const int nz,
                    const float normal_offset, const float sigma1, const float sigma2,
                    const int clamp_negative, const int n)
{
    /* Several points per work-item, and point i + 1 located before point i is blended: PoCL's
     * per-work-item overhead was half a query's time, and locating ahead lets the core start on
     * the next point's (mostly uncached) probes sooner: 13 -> 16 Mpoints/s on random points in a
     * 64^3 volume, 34 -> 46 with the probes in cache (benchmarks/bench_query.py). */
    const int i0 = get_global_id(0) * QUERY_POINTS_PER_ITEM;
    const int i1 = VS_MINI(i0 + QUERY_POINTS_PER_ITEM, n);
    if (i0 >= i1)
        return;
    const volume_grid g = {lx, ly, lz, hx, hy, hz, nx, ny, nz};
    float u[3], pt[3], un[3] = {0.0f, 1.0f, 0.0f}, ptn[3] = {0.0f, 0.0f, 0.0f};
    volume_cell cell, next;
    int bad = !query_point(positions, normals, i0, normal_offset, u, pt);
    int out_now = volume_locate(g, pt[0], pt[1], pt[2], &cell), out_next = 0;
    for (int i = i0; i < i1; ++i) {
        if (i + 1 < i1) {
            bad += !query_point(positions, normals, i + 1, normal_offset, un, ptn);
            out_next = volume_locate(g, ptn[0], ptn[1], ptn[2], &next);
        }
        if (out_now)
            atomic_inc(outside);
        float extra[8];
        const int use_extra = leak_mode == LEAK_VISIBILITY;
        if (use_extra)
            visibility_weights(visibility, vis_size, probe_offsets, relocated, g, &cell, pt[0], pt[1], pt[2], u[0], u[1], u[2], extra);
        float8 ar, ag, ab;
        float4 a8;
        volume_blend_cell(records, nearest, g, &cell, use_extra ? extra : 0, leak_mode != LEAK_NONE,
                          &ar, &ag, &ab, &a8);
        query_store(out, i, volume_irradiance(ar, ag, ab, a8, u[0], u[1], u[2], sigma1, sigma2), clamp_negative);
        cell = next;
        out_now = out_next;
        for (int k = 0; k < 3; ++k) {
            u[k] = un[k];
            pt[k] = ptn[k];
        }
    }
    if (bad)
        atomic_add(outside + 1, bad);
}
