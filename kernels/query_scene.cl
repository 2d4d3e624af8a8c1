/* Volume queries that trace the scene: leak "trace" (the segment from the point to each of its
 * 8 probes, where they stand: moved by the relocation layer when relocated, is tested against the
 * geometry and blocked probes are left out: exact visibility)
 * and exact direct light (lights, emitters and sky at the point itself with shadow rays,
 * kernels/direct.h, its emitters taken whole where the scene allows: EMITTERS_WHOLE, plus the
 * volume's indirect layer, which holds only light reflected by surfaces). Arguments as kernels/query.cl, then the scene (kernels/direct.h) and:
 * direct_exact: 1 = add direct light at the point (the records must then be the indirect layer);
 * seed: of the light samples, counter-based on (seed, point, sample); then the material buffers
 * (MAT_PARAMS, kernels/material.h): leak rays and shadow rays skip alpha holes. Points are
 * visited in kernels/query.cl's order when use_order: slot s is point order[s], read there, and
 * its result goes to out[s] as in kernels/query.cl (whose query_gather puts it back at the
 * point's own index); that index also seeds the point's samples.
 */
#include "direct.h"
#include "leak.h"

__kernel void query_scene(__global const volume_record_t *restrict records,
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
                          const int clamp_negative, const int n,
                          __global const float *restrict nodes, __global const float *restrict blocks,
                          __global const int *restrict block_tri,
                          __global const float *restrict tris, __global const float *restrict tri_info,
                          __global const int *restrict emissive, __global const float *restrict emissive_cdf,
                          const int n_emissive, __global const float *restrict lights, const int n_lights,
                          __global const float *restrict sky, const int sky_black MAT_PARAMS,
                          const float eps, const int direct_exact, const uint seed)
{
    const int slot = get_global_id(0);
    if (slot >= n)
        return;
    const int i = use_order ? order[slot] : slot;   /* the point's own index: its samples' seed */
    float u[3], pt[3];
    if (!query_point(positions, normals, i, normal_offset, u, pt))
        atomic_inc(outside + 1);
    const float ux = u[0], uy = u[1], uz = u[2], px = pt[0], py = pt[1], pz = pt[2];
    const float sx = positions[3 * i], sy = positions[3 * i + 1], sz = positions[3 * i + 2];
    const volume_grid g = {lx, ly, lz, hx, hy, hz, nx, ny, nz};
    volume_cell cell;
    if (volume_locate(g, px, py, pz, &cell))
        atomic_inc(outside);
    float extra[8];
    int use_extra = 0;
    if (leak_mode == LEAK_VISIBILITY) {
        visibility_weights(visibility, vis_size, probe_offsets, relocated, g, &cell, px, py, pz, ux, uy, uz, extra);
        use_extra = 1;
    } else if (leak_mode == LEAK_TRACE) {
        /* From just above the surface to the probe: a probe behind geometry is left out. */
        const float ox = sx + eps * ux, oy = sy + eps * uy, oz = sz + eps * uz;
        for (int corner = 0; corner < 8; ++corner) {
            const float3 q = volume_probe_moved(g, probe_offsets, relocated, cell.idx[corner]);
            const float dx = q.x - ox, dy = q.y - oy, dz = q.z - oz;
            const float len = SQRTF(dx * dx + dy * dy + dz * dz);
            extra[corner] = (len > 0.0f && bvh_occluded(nodes, blocks, ox, oy, oz, dx, dy, dz, 0.0f,
                                                        1.0f - eps / len BVH_ALPHA_ARGS)) ? 0.0f : 1.0f;
        }
        use_extra = 1;
    }
    float8 ar, ag, ab;
    float4 a8;
    const float wsum = volume_blend_cell(records, nearest, g, &cell, use_extra ? extra : 0,
                                         leak_mode != LEAK_NONE, &ar, &ag, &ab, &a8);
    if (leak_mode == LEAK_TRACE && wsum <= 0.0f)   /* every probe hidden: fall back to validity */
        volume_blend_cell(records, nearest, g, &cell, 0, 1, &ar, &ag, &ab, &a8);
    float3 e = volume_irradiance(ar, ag, ab, a8, ux, uy, uz, sigma1, sigma2);
    if (direct_exact) {
        /* Whole emitters (direct.h) take the hidden light off a closed form, so in deep shadow the
         * estimate can dip below 0 by its noise: a point's direct light is kept >= 0. */
        const float3 d = direct_irradiance(nodes, blocks, block_tri, tris, tri_info, emissive, emissive_cdf, n_emissive,
                                           lights, n_lights, sky, sky_black MAT_ARGS, (float3)(sx, sy, sz),
                                           (float3)(ux, uy, uz), eps, seed, (uint)i, 0u);
        e += (float3)(MAX_F(d.x, 0.0f), MAX_F(d.y, 0.0f), MAX_F(d.z, 0.0f));
    }
    query_store(out, slot, e, clamp_negative);
}
