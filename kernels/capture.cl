/* The baker's first pass: the radiance every probe sees along every texel of its cube map, split
 * into the part that stays fixed over bounces and the record of what each ray hit.
 *
 * Work-item g handles texels [g * CAPTURE_TEXELS, ...) of the flattened (probe, texel) range of
 * one brick of probes. Each texel sends K x K stratified rays (the texel centre when K = 1,
 * otherwise jittered within K x K sub-squares of the texel) from the probe:
 *
 *   miss         sky radiance                                          (total only)
 *   back face    black; counted toward the probe's back-face fraction
 *   front face   emission                                              (total only)
 *                + albedo/pi * E_direct(x)            when DIRECT      (total and indirect)
 *
 * E_direct is the irradiance at the hit point x from the point, spot and directional lights (one
 * shadow ray each), and from the emissive triangles and the sky by multiple importance sampling
 * (see direct_light). One of its cosine-weighted samples (chosen at random among the
 * LIGHT_SAMPLES strata) is the hit's final-gather ray: traced to its closest hit y whatever the
 * scene has to sample, and where y is a front face the direct light is sampled there again (on
 * the dimensions after DIM_SECOND): an unbiased estimate of the second reflection,
 *
 *   out_second   albedo_x albedo_y / pi * E_direct(y)                  (per texel)
 *
 * (a cosine-distributed gather ray: pi L(y) = albedo_y (E_direct(y) + E_ind(y))). Light reflected
 * three times or more is added by kernels/bounce.cl from the previous bounce's volume at y alone.
 *
 * E_direct: kernels/direct.h. Random numbers are counter-based (rng.h) on (seed, global probe index, ray, sample, dimension):
 * the result does not depend on how probes are split into bricks or work-items.
 *
 * tris: (T, 9) vertices; tri_info: (T, 12) unit normal, albedo, emission, area, pdf_a (the
 * probability per m^2 of choosing a point there when sampling emitters; 0 off emitters), 0;
 * emissive: (E,) triangle indices; emissive_cdf: (E,) cumulative probability of choosing each;
 * lights: (L, 16) type (0 point, 1 spot, 2 directional), position, direction of travel, intensity
 * (W/sr) or irradiance (W/m^2), cos inner, cos outer, 0...; sky: (6, SKY_SIZE, SKY_SIZE, 3)
 * radiance (a constant sky is a 1 x 1 cube); probes: (B, 3).
 * Outputs per texel (B, 6 S^2, 3): total, indirect, second; per ray (B, 6 S^2 K^2): hit t, hit code
 * (triangle >= 0 front face, -1 miss, -2 - triangle back face), the gather hit's code out_gcode
 * (the same; -1 also where no gather ray was sent), and for lit gather hits a mask of the 8 probes
 * of the bake grid's cell around y (moved normal_offset along its normal) that see y (bit =
 * corner dx + 2 dy + 4 dz) and the gather record out_gather (B, 6 S^2 K^2, 9): y, y's unit normal
 * facing the gather ray, albedo_x albedo_y / pi; traced once here and used by every bounce.
 * With relocated, the probes stand at their moved positions: probe_offsets (N, 3) of the whole
 * grid (shgrid/bake/relocate.py), as probes (B, 3) of the brick already do.
 *
 * Materials (MATERIALS=1, kernels/material.h): albedo and emission are evaluated at each hit
 * point, gather hits included (textures, vertex colours); alpha holes are skipped by every ray; a double-sided
 * material's back side is a front side, shaded with the flipped normal, and is no back face. Each
 * ray then also records out_shade (B, 6 S^2 K^2, 4): the hit's albedo and the side of its normal
 * (+1 front, -1 the back of a double-sided surface; zeros for misses and back faces), which is
 * what the bounces need of the material.
 *
 * RAY_LENGTHS=1 (visibility maps with K > 1, where a jittered ray's direction is not its texel
 * centre's): each ray also records out_len (B, 6 S^2 K^2), the length of its unnormalised direction
 * d, so the host measures the hit distance as t |d| of that very ray.
 */
#include "direct.h"
#include "probe_rays.h"

#define GATHER_FLOATS 9   /* a gather record: y, its normal (facing the ray), albedo_x albedo_y / pi */
#include "volume_sample.h"

#if !defined(CAPTURE_TEXELS) || !defined(FACE_SIZE) || !defined(RAYS_PER_SIDE) || !defined(DIRECT) || \
    !defined(RAY_LENGTHS)
#error "kernels/capture.cl: CAPTURE_* settings missing: build through shgrid.core.cl (shgrid.bake.context)"
#endif

__kernel void capture(__global const float *restrict nodes, __global const float *restrict blocks,
                      __global const int *restrict block_tri,
                      __global const float *restrict tris, __global const float *restrict tri_info,
                      __global const int *restrict emissive, __global const float *restrict emissive_cdf,
                      const int n_emissive, __global const float *restrict lights, const int n_lights,
                      __global const float *restrict sky, const int sky_black MAT_PARAMS,
                      __global const float *restrict probes, const int n_probes, const int probe_base,
                      const float eps, const uint seed,
                      const float lx, const float ly, const float lz, const float hx, const float hy, const float hz,
                      const int gnx, const int gny, const int gnz, const float normal_offset,
                      __global const float *restrict probe_offsets, const int relocated,
                      __global float *restrict out_total, __global float *restrict out_indirect,
                      __global float *restrict out_t, __global int *restrict out_code,
                      __global uchar *restrict out_mask, __global float *restrict out_second,
                      __global int *restrict out_gcode, __global float *restrict out_gather
#if MATERIALS
                      , __global float *restrict out_shade
#endif
#if RAY_LENGTHS
                      , __global float *restrict out_len
#endif
                      )
{
    const volume_grid grid = {lx, ly, lz, hx, hy, hz, gnx, gny, gnz};
    const long i0 = (long)get_global_id(0) * CAPTURE_TEXELS;
    const long i1 = min(i0 + CAPTURE_TEXELS, (long)n_probes * TEXELS);
    for (long i = i0; i < i1; ++i) {
        const int p = (int)(i / TEXELS);
        const int texel = (int)(i % TEXELS);
        const uint gp = (uint)(probe_base + p);
        const float3 o = (float3)(probes[3 * p], probes[3 * p + 1], probes[3 * p + 2]);
        float3 total = (float3)(0.0f), indirect = (float3)(0.0f), second = (float3)(0.0f);
        for (int sub = 0; sub < RAYS_PER_TEXEL; ++sub) {
            const uint ray = (uint)(texel * RAYS_PER_TEXEL + sub);
            const float3 d = probe_ray(texel, sub, seed, gp);
            const float tmin = eps / SQRTF(dot3(d, d));
            const bvh_hit h = bvh_closest(nodes, blocks, block_tri, o.x, o.y, o.z, d.x, d.y, d.z, tmin, INFINITY
                                          BVH_ALPHA_ARGS);
            const long out_ray = i * RAYS_PER_TEXEL + sub;
            out_t[out_ray] = h.t;
            out_mask[out_ray] = 0;
            out_gcode[out_ray] = -1;
            for (int k = 0; k < GATHER_FLOATS; ++k)
                out_gather[GATHER_FLOATS * out_ray + k] = 0.0f;
#if RAY_LENGTHS
            out_len[out_ray] = SQRTF(dot3(d, d));
#endif
#if MATERIALS
            vstore4((float4)(0.0f), out_ray, out_shade);
            /* a back face, unless its material is double-sided */
            const int back = !h.front && !(h.tri >= 0 && (material_flags(mat_tri, mat_table, h.tri) & FLAG_DOUBLE_SIDED));
#else
            const int back = !h.front;
#endif
            if (h.tri < 0) {
                out_code[out_ray] = -1;
                total += sky_radiance(sky, d);
            } else if (back) {
                out_code[out_ray] = -2 - h.tri;
            } else {
                out_code[out_ray] = h.tri;
#if MATERIALS
                const float side = h.front ? 1.0f : -1.0f;
                const float3 hn = side * info3(tri_info, h.tri, TRI_NORMAL);   /* faces the ray */
                const float3 albedo = material_base(mat_tri, mat_table, mat_texels, h.tri, h.u, h.v).xyz;
                vstore4((float4)(albedo, side), out_ray, out_shade);
                total += material_emission(mat_tri, mat_table, mat_texels, h.tri, h.u, h.v);
#else
                const float3 hn = info3(tri_info, h.tri, TRI_NORMAL);
                const float3 albedo = info3(tri_info, h.tri, TRI_ALBEDO);
                total += info3(tri_info, h.tri, TRI_EMISSION);
#endif
                if (DIRECT) {
                    const float3 x = o + h.t * d;
                    /* Direct light at x, and the final-gather ray: one of its cosine samples. */
                    const int gs = LIGHT_SAMPLES == 1 ? 0
                        : min((int)(rng_uniform(seed, gp, ray, 0, DIM_GATHER) * LIGHT_SAMPLES), LIGHT_SAMPLES - 1);
                    float3 gw = (float3)(0.0f);
                    bvh_hit gh;
                    gh.tri = -1;
                    const float3 ed = direct_light(nodes, blocks, block_tri, tris, tri_info, emissive, emissive_cdf,
                                                   n_emissive, lights, n_lights, sky, sky_black MAT_ARGS,
                                                   x, hn, eps, seed, gp, ray, 0u, gs, &gw, &gh);
                    const float3 lr = albedo * ed * (1.0f / PI_F);
                    total += lr;
                    indirect += lr;
#if MATERIALS
                    const int gback = gh.tri >= 0 && !gh.front
                                      && !(material_flags(mat_tri, mat_table, gh.tri) & FLAG_DOUBLE_SIDED);
#else
                    const int gback = gh.tri >= 0 && !gh.front;
#endif
                    if (gh.tri >= 0 && gback) {
                        out_gcode[out_ray] = -2 - gh.tri;
                    } else if (gh.tri >= 0) {
                        /* The gather hit y, seen along a cosine-distributed direction (pdf cos/pi):
                         * the irradiance it sends to x is pi L(y) = albedo_y (E_direct(y) + E_ind(y)). */
                        out_gcode[out_ray] = gh.tri;
#if MATERIALS
                        const float gside = gh.front ? 1.0f : -1.0f;
                        const float3 gn = gside * info3(tri_info, gh.tri, TRI_NORMAL);
                        const float3 galbedo = material_base(mat_tri, mat_table, mat_texels, gh.tri, gh.u, gh.v).xyz;
#else
                        const float3 gn = info3(tri_info, gh.tri, TRI_NORMAL);
                        const float3 galbedo = info3(tri_info, gh.tri, TRI_ALBEDO);
#endif
                        const float3 y = (x + eps * hn) + gh.t * gw;
                        const float3 thr = albedo * galbedo * (1.0f / PI_F);
                        const float3 ey = direct_light(nodes, blocks, block_tri, tris, tri_info, emissive, emissive_cdf,
                                                       n_emissive, lights, n_lights, sky, sky_black MAT_ARGS,
                                                       y, gn, eps, seed, gp, ray, DIM_SECOND, -1, 0, 0);
                        second += thr * ey;
                        /* Which of the 8 probes around y can see it: the bounces gather the
                         * volume's light there from those alone, so no light leaks through walls. */
                        const float3 sp = y + normal_offset * gn, so = y + eps * gn;
                        volume_cell cell;
                        volume_locate(grid, sp.x, sp.y, sp.z, &cell);
                        uint mask = 0;
                        for (int corner = 0; corner < 8; ++corner) {
                            const float3 q = volume_probe_moved(grid, probe_offsets, relocated, cell.idx[corner]) - so;
                            const float len = SQRTF(dot3(q, q));
                            if (len <= 0.0f || !bvh_occluded(nodes, blocks, so.x, so.y, so.z, q.x, q.y, q.z,
                                                             0.0f, 1.0f - eps / len BVH_ALPHA_ARGS))
                                mask |= 1u << corner;
                        }
                        out_mask[out_ray] = (uchar)mask;
                        __global float *gr = out_gather + GATHER_FLOATS * out_ray;
                        gr[0] = y.x; gr[1] = y.y; gr[2] = y.z;
                        gr[3] = gn.x; gr[4] = gn.y; gr[5] = gn.z;
                        gr[6] = thr.x; gr[7] = thr.y; gr[8] = thr.z;
                    }
                }
            }
        }
        const float inv = 1.0f / RAYS_PER_TEXEL;
        total *= inv;
        indirect *= inv;
        second *= inv;
        out_second[3 * i] = second.x; out_second[3 * i + 1] = second.y; out_second[3 * i + 2] = second.z;
        out_total[3 * i] = total.x; out_total[3 * i + 1] = total.y; out_total[3 * i + 2] = total.z;
        out_indirect[3 * i] = indirect.x; out_indirect[3 * i + 1] = indirect.y; out_indirect[3 * i + 2] = indirect.z;
    }
}
