/* Direct light at a surface point: lights, emissive triangles and the sky (used by the baker,
 * kernels/capture.cl, and by exact-direct queries, kernels/query_scene.cl).
 *
 * tris: (T, 9) vertices; tri_info: (T, 12) unit normal, albedo, emission, area, pdf_a (the
 * probability per m^2 of choosing a point there when sampling emitters; 0 off emitters), 0;
 * emissive: (E,) triangle indices; emissive_cdf: (E,) cumulative probability of choosing each;
 * lights: (L, 16) type (0 point, 1 spot, 2 directional), position, direction of travel, intensity
 * (W/sr) or irradiance (W/m^2), cos inner, cos outer, 0...; sky: (6, SKY_SIZE, SKY_SIZE, 3).
 * Needs bvh.h (traversal), cubemap.h, rng.h and LIGHT_SAMPLES, SKY_SIZE.
 *
 * With MATERIALS=1 (kernels/material.h) the emitted radiance of a sampled or hit emitter point
 * comes from its material (emission texture included), double-sided emitters shine from both
 * sides, and a sampled point's emission is weighed by its coverage (0 in a MASK hole, alpha on
 * BLEND); the sampling pdf stays per triangle (tri_info[TRI_PDF]). Shadow and light-sampling rays
 * skip alpha holes (MATERIAL_ALPHA=1).
 */
#ifndef SHGRID_DIRECT_H
#define SHGRID_DIRECT_H

#include "bvh.h"
#include "cubemap.h"
#include "rng.h"

#if !defined(LIGHT_SAMPLES) || !defined(SKY_SIZE) || !defined(EMITTERS_WHOLE)
#error "kernels/direct.h: LIGHT_SAMPLES/SKY_SIZE/EMITTERS_WHOLE missing: build through shgrid.core.cl (shgrid.trace.lighting)"
#endif
#if !defined(TRI_INFO_FLOATS) || !defined(TRI_NORMAL) || !defined(TRI_ALBEDO) || !defined(TRI_EMISSION) \
    || !defined(TRI_PDF) || !defined(LIGHT_FLOATS) || !defined(LIGHT_KIND) || !defined(LIGHT_POSITION) \
    || !defined(LIGHT_DIRECTION) || !defined(LIGHT_INTENSITY) || !defined(LIGHT_COS_INNER) \
    || !defined(LIGHT_COS_OUTER) || !defined(LIGHT_SPOT) || !defined(LIGHT_DIRECTIONAL)
#error "kernels/direct.h: tri_info/light layout missing: build through shgrid.core.cl (shgrid.trace.lighting.layout_defines)"
#endif

/* Random dimensions, so that no two uses of one counter coincide. */
#define DIM_JITTER 0
#define DIM_EMISSIVE 2
#define DIM_GATHER 5      /* which cosine sample of a capture hit is its final-gather ray */
#define DIM_SKY 6
#define DIM_SECOND 8      /* added to DIM_EMISSIVE and DIM_SKY for the direct light at a gather hit */

inline float3 sky_radiance(__global const float *restrict sky, float3 d)
{
    const int t = cube_texel(d.x, d.y, d.z, SKY_SIZE);
    return (float3)(sky[3 * t], sky[3 * t + 1], sky[3 * t + 2]);
}

inline float3 tri_vertex(__global const float *restrict tris, int t, int v)
{
    return (float3)(tris[9 * t + 3 * v], tris[9 * t + 3 * v + 1], tris[9 * t + 3 * v + 2]);
}

inline float3 info3(__global const float *restrict info, int t, int k)
{
    return (float3)(info[TRI_INFO_FLOATS * t + k], info[TRI_INFO_FLOATS * t + k + 1], info[TRI_INFO_FLOATS * t + k + 2]);
}


/* An orthonormal basis around unit n (Duff et al. 2017, "Building an Orthonormal Basis, Revisited"). */
inline void onb(float3 n, float3 *t, float3 *b)
{
    const float s = n.z >= 0.0f ? 1.0f : -1.0f;
    const float a = -1.0f / (s + n.z);
    const float c = n.x * n.y * a;
    *t = (float3)(1.0f + s * n.x * n.x * a, s * c, -s * n.x);
    *b = (float3)(c, s + n.y * n.y * a, -n.y);
}

/* Irradiance at x (unit normal n) from the whole triangle v0 v1 v2 (front normal nt) of radiance 1,
 * unoccluded: Lambert's polygon formula (Lambert 1760; Arvo 1995, "Applications of irradiance
 * tensors"), E = 1/2 |sum_i Theta_i (n . Gamma_i)| over the edges of the part of the triangle above
 * x's tangent plane (clipped there: up to 4 vertices), Theta_i the angle an edge subtends at x and
 * Gamma_i the unit normal of the plane through x and the edge. 0 when x is behind or in the
 * triangle's plane (emitters shine from their front). */
inline float triangle_irradiance(float3 x, float3 n, float3 nt, float3 v0, float3 v1, float3 v2)
{
    if (dot3(nt, x - v0) <= 0.0f)
        return 0.0f;
    const float3 v[3] = {v0 - x, v1 - x, v2 - x};
    const float h[3] = {dot3(n, v[0]), dot3(n, v[1]), dot3(n, v[2])};
    float3 p[4];
    int m = 0;
    for (int i = 0; i < 3; ++i) {
        const int j = i == 2 ? 0 : i + 1;
        if (h[i] > 0.0f)
            p[m++] = v[i];
        if ((h[i] > 0.0f) != (h[j] > 0.0f))   /* the edge crosses the plane: its point there */
            p[m++] = v[i] + (h[i] / (h[i] - h[j])) * (v[j] - v[i]);
    }
    if (m < 3)
        return 0.0f;
    float3 a = p[0] * (1.0f / SQRTF(dot3(p[0], p[0])));
    const float3 first = a;
    float sum = 0.0f;
    for (int i = 0; i < m; ++i) {
        const float3 b = i + 1 < m ? p[i + 1] * (1.0f / SQRTF(dot3(p[i + 1], p[i + 1]))) : first;
        const float3 c = cross(a, b);
        const float len = SQRTF(dot3(c, c));
        if (len > 0.0f)
            sum += atan2(len, dot3(a, b)) * (dot3(c, n) / len);
        a = b;
    }
    return 0.5f * ABS_F(sum);
}

/* Irradiance at x (on a front face with unit normal n) from lights, emitters and the sky.
 *
 * dim0 shifts the random dimensions of the emitter and cosine samples (0, or DIM_SECOND for a
 * second point on the same counters). gather >= 0: cosine sample `gather` is traced to its closest
 * hit even where only the sky is sampled (or nothing: a scene lit by lights alone), and its
 * direction and hit are returned in *gw, *gh (the capture's final-gather ray); -1: none. */
inline float3 direct_light(__global const float *restrict nodes, __global const float *restrict blocks,
                           __global const int *restrict block_tri, __global const float *restrict tris, __global const float *restrict tri_info,
                           __global const int *restrict emissive, __global const float *restrict emissive_cdf,
                           const int n_emissive, __global const float *restrict lights, const int n_lights,
                           __global const float *restrict sky, const int sky_black MAT_PARAMS,
                           float3 x, float3 n, float eps, uint seed, uint probe, uint ray, uint dim0, int gather,
                           float3 *gw, bvh_hit *gh)
{
    float3 e = (float3)(0.0f);
    const float3 o = x + eps * n;   /* shadow rays leave from just above the surface */

    for (int l = 0; l < n_lights; ++l) {
        __global const float *L = lights + LIGHT_FLOATS * l;
        const int type = (int)L[LIGHT_KIND];
        const float3 inten = (float3)(L[LIGHT_INTENSITY], L[LIGHT_INTENSITY + 1], L[LIGHT_INTENSITY + 2]);
        if (type == LIGHT_DIRECTIONAL) {                                 /* directional: irradiance, travels along dir */
            const float3 w = -(float3)(L[LIGHT_DIRECTION], L[LIGHT_DIRECTION + 1], L[LIGHT_DIRECTION + 2]);
            const float c = dot3(n, w);
            if (c > 0.0f && !bvh_occluded(nodes, blocks, o.x, o.y, o.z, w.x, w.y, w.z, 0.0f, INFINITY BVH_ALPHA_ARGS))
                e += c * inten;
            continue;
        }
        /* Geometry from the surface point itself, the shadow ray from just above it. */
        const float3 w = (float3)(L[LIGHT_POSITION], L[LIGHT_POSITION + 1], L[LIGHT_POSITION + 2]) - x;
        const float d2 = dot3(w, w);
        const float inv_d = 1.0f / SQRTF(d2);
        const float c = dot3(n, w) * inv_d;
        if (c <= 0.0f)
            continue;
        float att = 1.0f;
        if (type == LIGHT_SPOT) {                                 /* spot: KHR_lights_punctual falloff */
            const float cs = -dot3((float3)(L[LIGHT_DIRECTION], L[LIGHT_DIRECTION + 1], L[LIGHT_DIRECTION + 2]), w) * inv_d;
            float t = (cs - L[LIGHT_COS_OUTER]) / fmax(L[LIGHT_COS_INNER] - L[LIGHT_COS_OUTER], 1e-12f);
            t = t < 0.0f ? 0.0f : (t > 1.0f ? 1.0f : t);
            att = t * t;
            if (att <= 0.0f)
                continue;
        }
        const float3 ws = (float3)(L[LIGHT_POSITION], L[LIGHT_POSITION + 1], L[LIGHT_POSITION + 2]) - o;
        if (!bvh_occluded(nodes, blocks, o.x, o.y, o.z, ws.x, ws.y, ws.z, 0.0f, 1.0f - eps * inv_d BVH_ALPHA_ARGS))
            e += (att * c / d2) * inten;
    }

    /* Emissive triangles and the sky, by multiple importance sampling (Veach 1997, balance
     * heuristic): LIGHT_SAMPLES points on the emitters chosen by power, then uniformly by area,
     * each with a shadow ray; and LIGHT_SAMPLES cosine-weighted directions, each with a closest-hit
     * ray that sees the sky when it escapes and an emitter's front face when it hits one. Area
     * sampling wins for small bright emitters, cosine sampling for large ones (and near their
     * edges, where 1/d^2 makes area samples spiky). pdf_a: tri_info[TRI_PDF], probability per m^2.
     * The samples of one point form low-discrepancy sets (rng.h): the emitter chosen by jittered
     * strata of its cumulative power, the point on its triangle by the rotated Halton pair (bases 2
     * and 3) of s; with one sample per hit (the bake's default) they are independent uniforms. */
    float3 acc = (float3)(0.0f);
#if EMITTERS_WHOLE
    /* Emitters whole (few, uniform, front-only, no holes: shgrid.trace.lighting.whole_emitters;
     * exact-direct queries): each one's unoccluded irradiance in closed form, then the light the
     * geometry hides by the same area samples, E = sum_t Le_t E_t(x) - <(1 - V) Le cx cy / (pdf_a d^2)>.
     * Unbiased, and exact wherever the emitters are wholly in view; the cosine samples then look
     * only for the sky. */
    for (int k = 0; k < n_emissive; ++k) {
        const int t = emissive[k];
        e += info3(tri_info, t, TRI_EMISSION) * triangle_irradiance(x, n, info3(tri_info, t, TRI_NORMAL),
                                                                    tri_vertex(tris, t, 0), tri_vertex(tris, t, 1),
                                                                    tri_vertex(tris, t, 2));
    }
    const int mis_emitters = 0;
#else
    const int mis_emitters = n_emissive;
#endif
    if (n_emissive > 0) {
        for (int s = 0; s < LIGHT_SAMPLES; ++s) {
            const float u0 = (s + rng_uniform(seed, probe, ray, s, dim0 + DIM_EMISSIVE)) / LIGHT_SAMPLES;
            int lo = 0, hi = n_emissive - 1;
            while (lo < hi) {
                const int mid = (lo + hi) >> 1;
                if (emissive_cdf[mid] > u0) hi = mid; else lo = mid + 1;
            }
            const int t = emissive[lo];
            const float r1 = SQRTF(rng_rotated(seed, probe, ray, dim0 + DIM_EMISSIVE + 1, rng_radinv2_24(s)));
            const float r2 = rng_rotated(seed, probe, ray, dim0 + DIM_EMISSIVE + 2, rng_radinv3_24(s));
            const float3 y = (1.0f - r1) * tri_vertex(tris, t, 0) + r1 * (1.0f - r2) * tri_vertex(tris, t, 1)
                           + r1 * r2 * tri_vertex(tris, t, 2);
            const float3 w = y - x;
            const float d2 = dot3(w, w);
            if (d2 <= 0.0f)
                continue;
            const float inv_d = 1.0f / SQRTF(d2);
            const float cx = dot3(n, w) * inv_d;
#if MATERIALS
            float cy = -dot3(info3(tri_info, t, TRI_NORMAL), w) * inv_d;   /* emitters shine from their front */
            if (material_flags(mat_tri, mat_table, t) & FLAG_DOUBLE_SIDED)
                cy = ABS_F(cy);                                   /* ... or from both sides */
#else
            const float cy = -dot3(info3(tri_info, t, TRI_NORMAL), w) * inv_d;   /* emitters shine from their front */
#endif
            if (cx <= 0.0f || cy <= 0.0f)
                continue;
#if MATERIALS && !EMITTERS_WHOLE   /* (whole emitters are uniform: their factor) */
            const float b1 = r1 * (1.0f - r2), b2 = r1 * r2;   /* y's weights of v1 and v2 */
            float3 le = material_emission(mat_tri, mat_table, mat_texels, t, b1, b2);
#if MATERIAL_ALPHA
            const float cover = material_coverage(mat_tri, mat_table, mat_texels, t, b1, b2);
            if (cover <= 0.0f)
                continue;                                       /* a hole emits nothing */
            le *= cover;
#endif
#else
            const float3 le = info3(tri_info, t, TRI_EMISSION);
#endif
            const float3 ws = y - o;
            const int seen = !bvh_occluded(nodes, blocks, o.x, o.y, o.z, ws.x, ws.y, ws.z, 0.0f, 1.0f - eps * inv_d
                                           BVH_ALPHA_ARGS);
#if EMITTERS_WHOLE   /* ... less the light the geometry hides */
            if (!seen)
                acc -= le * (cx * cy / (tri_info[TRI_INFO_FLOATS * t + TRI_PDF] * d2));
#else
            if (seen) {
                const float p_light = tri_info[TRI_INFO_FLOATS * t + TRI_PDF] * d2 / cy;   /* per steradian */
                const float p_cos = cx * (1.0f / PI_F);
                acc += le * (cx / (p_light + p_cos));
            }
#endif
        }
    }
    if (mis_emitters > 0 || !sky_black || gather >= 0) {
        float3 tu, tv;
        onb(n, &tu, &tv);
        for (int s = 0; s < LIGHT_SAMPLES; ++s) {
            /* Cosine-weighted (Malley): jittered strata in the radial coordinate, the azimuth the
             * rotated base-2 radical inverse of s, so the set is stratified in both. */
            const float u1 = (s + rng_uniform(seed, probe, ray, s, dim0 + DIM_SKY)) / LIGHT_SAMPLES;
            const float u2 = rng_rotated(seed, probe, ray, dim0 + DIM_SKY + 1, rng_radinv2_24(s));
            const float r = SQRTF(u1), phi = 2.0f * PI_F * u2;
            const float cx = SQRTF(fmax(0.0f, 1.0f - u1));
            const float3 w = r * cos(phi) * tu + r * sin(phi) * tv + cx * n;
            if (mis_emitters == 0 && s != gather) {
                if (!sky_black && !bvh_occluded(nodes, blocks, o.x, o.y, o.z, w.x, w.y, w.z, 0.0f, INFINITY BVH_ALPHA_ARGS))
                    acc += PI_F * sky_radiance(sky, w);
                continue;
            }
            const bvh_hit h = bvh_closest(nodes, blocks, block_tri, o.x, o.y, o.z, w.x, w.y, w.z, 0.0f, INFINITY
                                          BVH_ALPHA_ARGS);
            if (s == gather) {
                *gw = w;
                *gh = h;
            }
            if (h.tri < 0) {
                if (!sky_black)
                    acc += PI_F * sky_radiance(sky, w);
#if MATERIALS
            } else if (mis_emitters > 0 && (h.front || (material_flags(mat_tri, mat_table, h.tri) & FLAG_DOUBLE_SIDED))
                       && tri_info[TRI_INFO_FLOATS * h.tri + TRI_PDF] > 0.0f) {
                const float cy = ABS_F(dot3(info3(tri_info, h.tri, TRI_NORMAL), w));
                const float p_light = tri_info[TRI_INFO_FLOATS * h.tri + TRI_PDF] * h.t * h.t / cy;   /* |w| = 1 */
                const float p_cos = cx * (1.0f / PI_F);
                acc += material_emission(mat_tri, mat_table, mat_texels, h.tri, h.u, h.v) * (cx / (p_light + p_cos));
#else
            } else if (mis_emitters > 0 && h.front && tri_info[TRI_INFO_FLOATS * h.tri + TRI_PDF] > 0.0f) {
                const float cy = -dot3(info3(tri_info, h.tri, TRI_NORMAL), w);
                const float p_light = tri_info[TRI_INFO_FLOATS * h.tri + TRI_PDF] * h.t * h.t / cy;   /* |w| = 1 */
                const float p_cos = cx * (1.0f / PI_F);
                acc += info3(tri_info, h.tri, TRI_EMISSION) * (cx / (p_light + p_cos));
#endif
            }
        }
    }
    e += acc * (1.0f / LIGHT_SAMPLES);
    return e;
}

/* direct_light without a gather ray, on the first random dimensions. */
inline float3 direct_irradiance(__global const float *restrict nodes, __global const float *restrict blocks,
                                __global const int *restrict block_tri, __global const float *restrict tris, __global const float *restrict tri_info,
                                __global const int *restrict emissive, __global const float *restrict emissive_cdf,
                                const int n_emissive, __global const float *restrict lights, const int n_lights,
                                __global const float *restrict sky, const int sky_black MAT_PARAMS,
                                float3 x, float3 n, float eps, uint seed, uint probe, uint ray)
{
    return direct_light(nodes, blocks, block_tri, tris, tri_info, emissive, emissive_cdf, n_emissive, lights, n_lights,
                        sky, sky_black MAT_ARGS, x, n, eps, seed, probe, ray, 0u, -1, 0, 0);
}

#endif
