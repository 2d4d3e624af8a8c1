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
 * then finds and names them); with use_order, positions and normals come in visiting order
 * (query_scatter below), out takes the results in that same order and query_gather puts them
 * back at the points' own indices (order, the input index of each slot, is read by
 * kernels/query_scene.cl only, for its seeds). Each point's result is computed alone, so the
 * visiting order changes no bit of it. With VOLUME_RECORD_HALF the records are half floats. Host side: shgrid/volume/query.py (QueryArgs names these arguments);
 * float64 mirror: shgrid/reference/query.py.
 */
/* PoCL's clang kept volume_locate and volume_blend_cell out of line here (a call each, the cell
 * passed through the stack); forced inline, with the two points' cells in a pair of slots that
 * swap roles instead of a struct copy a point, the kernel takes 13-15 % less time a point
 * (median of 12 interleaved runs, 2^20 points sorted by cell, 64^3 volume, leak validity), with
 * results unchanged to the bit. bounce.cl keeps the header's plain inline. */
#ifdef __clang__
#define VS_INLINE static inline __attribute__((always_inline))
#endif
#include "leak.h"

#ifndef QUERY_POINTS_PER_ITEM
#error "kernels/query.cl: QUERY_POINTS_PER_ITEM missing: build through shgrid.core.cl (shgrid.volume.query.query_defines)"
#endif

__kernel void query(__global const volume_record_t *restrict records,
                    __global const int *restrict nearest,
                    __global const float *restrict visibility, const int vis_size, const int leak_mode,
                    __global const float *restrict probe_offsets, const int relocated,
                    __global const float *restrict positions,
                    __global const float *restrict normals,
                    __global float *restrict out,
                    __global int *restrict outside,
                    __global const int *restrict order, const int use_order,
                    const float lx, const float ly, const float lz,
                    const float hx, const float hy, const float hz,
                    const int nx, const int ny, const int nz,
                    const float normal_offset, const float sigma1, const float sigma2,
                    const int clamp_negative, const int n)
{
    /* Several points per work-item, and point i + 1 located before point i is blended: PoCL's
     * per-work-item overhead was half a query's time, and locating ahead lets the core start on
     * the next point's (mostly uncached) probes sooner: 13 -> 16 Mpoints/s on random points in a
     * 64^3 volume, 34 -> 46 with the probes in cache (benchmarks/bench_query.py). Point i's
     * direction, moved position and cell are in slot c = (i - i0) & 1, point i + 1's in the other. */
    const int i0 = get_global_id(0) * QUERY_POINTS_PER_ITEM;
    const int i1 = VS_MINI(i0 + QUERY_POINTS_PER_ITEM, n);
    if (i0 >= i1)
        return;
    const volume_grid g = {lx, ly, lz, hx, hy, hz, nx, ny, nz};
    float u[2][3], pt[2][3];
    volume_cell cells[2];
    int outs[2];
    int bad = !query_point(positions, normals, i0, normal_offset, u[0], pt[0]);
    outs[0] = volume_locate(g, pt[0][0], pt[0][1], pt[0][2], &cells[0]);
    for (int i = i0; i < i1; ++i) {
        const int c = (i - i0) & 1, nc = c ^ 1;
        if (i + 1 < i1) {
            bad += !query_point(positions, normals, i + 1, normal_offset, u[nc], pt[nc]);
            outs[nc] = volume_locate(g, pt[nc][0], pt[nc][1], pt[nc][2], &cells[nc]);
        }
        if (outs[c])
            atomic_inc(outside);
        float extra[8];
        const int use_extra = leak_mode == LEAK_VISIBILITY;
        if (use_extra)
            visibility_weights(visibility, vis_size, probe_offsets, relocated, g, &cells[c], pt[c][0], pt[c][1], pt[c][2], u[c][0], u[c][1], u[c][2], extra);
        float8 ar, ag, ab;
        float4 a8;
        volume_blend_cell(records, nearest, g, &cells[c], use_extra ? extra : 0, leak_mode != LEAK_NONE,
                          &ar, &ag, &ab, &a8);
        query_store(out, i, volume_irradiance(ar, ag, ab, a8, u[c][0], u[c][1], u[c][2], sigma1, sigma2), clamp_negative);
    }
    if (bad)
        atomic_add(outside + 1, bad);
}

/* Reordering, so that points that share probes are blended one after the other and find them in
 * cache (random points in a 64^3 volume otherwise miss it on every probe): a counting sort of the
 * points by bucket, a block of 2^bucket_shift cells a side, stable within a bucket. query_buckets
 * gives each point its bucket (from its position, clamped to the box) and counts the buckets of
 * each of the ranges of `range` consecutive points; query_offsets turns the counts into the first
 * slot of each (bucket, range) pair, buckets in flat order i + bnx (j + bny k), ranges in order;
 * query_scatter puts each point's index, position and normal in its slot and overwrites the
 * point's key with its slot. order is then the stable sort of the points by bucket (mirror:
 * shgrid.reference.query.visiting_order), keys its inverse, which query_gather reads to put the
 * results, written by the query in visiting order, back in the input's order: random reads there
 * cost less than the query's random writes did (15 against 50 ns a point, random points in a 64^3
 * volume). keys, order: (N,) int; counts: (ranges, bnx bny bnz) int. The host skips all of it
 * where a sample of the points shows them already in long runs per bucket (as a mesh's vertices come). */
__kernel void query_buckets(__global const float *restrict positions,
                            const float lx, const float ly, const float lz,
                            const float hx, const float hy, const float hz,
                            const int nx, const int ny, const int nz,
                            const int bucket_shift, const int bnx, const int bny, const int bnz,
                            const int n, const int range,
                            __global int *restrict keys, __global int *restrict counts)
{
    const int r = get_global_id(0);
    const int nb = bnx * bny * bnz;
    __global int *restrict c = counts + (size_t)r * nb;
    for (int b = 0; b < nb; ++b)
        c[b] = 0;
    const int i0 = r * range, i1 = VS_MINI(i0 + range, n);
    const float sx = nx > 1 ? (nx - 1) / (hx - lx) : 0.0f, sy = ny > 1 ? (ny - 1) / (hy - ly) : 0.0f;
    const float sz = nz > 1 ? (nz - 1) / (hz - lz) : 0.0f;
    for (int i = i0; i < i1; ++i) {
        const int bx = (int)(VS_CLAMPF((positions[3 * i] - lx) * sx, 0.0f, (float)(nx - 1))) >> bucket_shift;
        const int by = (int)(VS_CLAMPF((positions[3 * i + 1] - ly) * sy, 0.0f, (float)(ny - 1))) >> bucket_shift;
        const int bz = (int)(VS_CLAMPF((positions[3 * i + 2] - lz) * sz, 0.0f, (float)(nz - 1))) >> bucket_shift;
        const int key = VS_MINI(bx, bnx - 1) + bnx * (VS_MINI(by, bny - 1) + bny * VS_MINI(bz, bnz - 1));
        keys[i] = key;
        ++c[key];
    }
}

__kernel void query_offsets(__global int *restrict counts, const int buckets, const int ranges)
{
    if (get_global_id(0) != 0)
        return;
    int next = 0;
    for (int b = 0; b < buckets; ++b)
        for (int r = 0; r < ranges; ++r) {
            const int count = counts[(size_t)r * buckets + b];
            counts[(size_t)r * buckets + b] = next;
            next += count;
        }
}

__kernel void query_scatter(__global int *restrict keys, __global int *restrict counts,
                            const int buckets, const int n, const int range,
                            __global const float *restrict positions, __global const float *restrict normals,
                            __global int *restrict order, __global float *restrict sorted_positions,
                            __global float *restrict sorted_normals)
{
    const int r = get_global_id(0);
    __global int *restrict slot = counts + (size_t)r * buckets;
    const int i1 = VS_MINI(r * range + range, n);
    for (int i = r * range; i < i1; ++i) {
        const int s = slot[keys[i]]++;
        order[s] = i;
        keys[i] = s;
        for (int k = 0; k < 3; ++k) {
            sorted_positions[3 * s + k] = positions[3 * i + k];
            sorted_normals[3 * s + k] = normals[3 * i + k];
        }
    }
}

/* out[i] = sorted[slot[i]]: the results, computed in visiting order, back at the points' own
 * indices (slot: query_scatter's keys), QUERY_POINTS_PER_ITEM points a work-item. */
__kernel void query_gather(__global const int *restrict slot, __global const float *restrict sorted,
                           __global float *restrict out, const int n)
{
    const int i0 = get_global_id(0) * QUERY_POINTS_PER_ITEM;
    const int i1 = VS_MINI(i0 + QUERY_POINTS_PER_ITEM, n);
    for (int i = i0; i < i1; ++i) {
        const int s = slot[i];
        for (int k = 0; k < 3; ++k)
            out[3 * i + k] = sorted[3 * s + k];
    }
}
