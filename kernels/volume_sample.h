/* Sampling a probe volume at a point: trilinear interpolation of the 8 probes of its cell, then
 * the irradiance polynomial. Shared by kernels/query.cl (queries) and kernels/bounce.cl (the
 * baker's indirect light at hit points). Scalar code throughout: this PoCL build calls its
 * vector builtins (clamp, select, any, sqrt) out of line, which cost more than the whole blend.
 *
 * Grid (CONVENTIONS §5): the box [lo, hi], dims (nx, ny, nz), flat index i + nx (j + ny k); an
 * axis with one probe has g = 0 there (its probe stands at the box centre). Invalid probes
 * (validity 0) are left out and the remaining weights renormalised, fractional validity scales a
 * probe's weight; when none of the 8 is usable the point takes the probe that `nearest` names for
 * the corner closest to it (the nearest valid probe, precomputed on the host).
 *
 * Probe record: VOLUME_RECORD floats per probe, laid out by shgrid/volume/record.py (PROBE_RECORD)
 * and handed over as -D options: float8 runs of coefficients 0..7 at VOLUME_RECORD_RED, _GREEN and
 * _BLUE, and the float4 (R8, G8, B8, validity) at VOLUME_RECORD_TAIL; so the blend of 8 probes is 4
 * aligned vector loads and 4 FMAs per probe. With VOLUME_RECORD_HALF defined the records are half
 * floats, the same layout (64 bytes a probe: half the memory traffic), read with vload_half*.
 */
#ifndef SHGRID_VOLUME_SAMPLE_H
#define SHGRID_VOLUME_SAMPLE_H

#include "sh.h"
#include "vec.h"

#if !defined(VOLUME_RECORD) || !defined(VOLUME_RECORD_RED) || !defined(VOLUME_RECORD_GREEN) || \
    !defined(VOLUME_RECORD_BLUE) || !defined(VOLUME_RECORD_TAIL)
#error "kernels/volume_sample.h: VOLUME_RECORD* missing: build through shgrid.core.cl (shgrid.volume.record.kernel_defines)"
#endif
#ifdef VOLUME_RECORD_HALF
typedef half volume_record_t;
#define VS_LOAD8(rec, off) vload_half8(0, (rec) + (off))
#define VS_LOAD4(rec, off) vload_half4(0, (rec) + (off))
#else
typedef float volume_record_t;
#define VS_LOAD8(rec, off) (*(__global const float8 *)((rec) + (off)))
#define VS_LOAD4(rec, off) (*(__global const float4 *)((rec) + (off)))
#endif
#define VS_MINI(a, b) ((a) < (b) ? (a) : (b))
#define VS_MAXI(a, b) ((a) > (b) ? (a) : (b))
/* NaN clamps to a: a bad point must still index inside the grid. */
#define VS_CLAMPF(x, a, b) (!((x) >= (a)) ? (a) : ((x) > (b) ? (b) : (x)))

typedef struct {
    float lx, ly, lz, hx, hy, hz;
    int nx, ny, nz;
} volume_grid;

/* The cell around p: the flat indices of its 8 corner probes and their trilinear weights
 * (corner = dx + 2 dy + 4 dz), and the continuous grid coordinates. */
typedef struct {
    int idx[8];
    float w[8];
    float gx, gy, gz;
} volume_cell;

/* Locate p in the grid (clamped to the box). Returns 1 when p lies outside the box. */
inline int volume_locate(const volume_grid g, float px, float py, float pz, volume_cell *cell)
{
    const int nx = g.nx, ny = g.ny, nz = g.nz;
    const int outside = px < g.lx || py < g.ly || pz < g.lz || px > g.hx || py > g.hy || pz > g.hz;
    const float gx = nx > 1 ? VS_CLAMPF((px - g.lx) / (g.hx - g.lx), 0.0f, 1.0f) * (nx - 1) : 0.0f;
    const float gy = ny > 1 ? VS_CLAMPF((py - g.ly) / (g.hy - g.ly), 0.0f, 1.0f) * (ny - 1) : 0.0f;
    const float gz = nz > 1 ? VS_CLAMPF((pz - g.lz) / (g.hz - g.lz), 0.0f, 1.0f) * (nz - 1) : 0.0f;
    /* g >= 0, so truncation is floor; the last cell is [n-2, n-1]. */
    const int cx = VS_MINI((int)gx, VS_MAXI(nx - 2, 0));
    const int cy = VS_MINI((int)gy, VS_MAXI(ny - 2, 0));
    const int cz = VS_MINI((int)gz, VS_MAXI(nz - 2, 0));
    const float fx = gx - cx, fy = gy - cy, fz = gz - cz;
    const int sx = nx > 1 ? 1 : 0, sy = ny > 1 ? nx : 0, sz = nz > 1 ? nx * ny : 0;
    const int base = cx + nx * (cy + ny * cz);
    #pragma unroll
    for (int corner = 0; corner < 8; ++corner) {
        const int dx = corner & 1, dy = (corner >> 1) & 1, dz = corner >> 2;
        cell->idx[corner] = base + dx * sx + dy * sy + dz * sz;
        cell->w[corner] = (dx ? fx : 1.0f - fx) * (dy ? fy : 1.0f - fy) * (dz ? fz : 1.0f - fz);
    }
    cell->gx = gx; cell->gy = gy; cell->gz = gz;
    return outside;
}

/* World position of probe `idx` (an axis with one probe: the box centre). */
inline float3 volume_probe_position(const volume_grid g, int idx)
{
    const int i = idx % g.nx, j = (idx / g.nx) % g.ny, k = idx / (g.nx * g.ny);
    return (float3)(g.nx > 1 ? g.lx + (g.hx - g.lx) * i / (g.nx - 1) : 0.5f * (g.lx + g.hx),
                    g.ny > 1 ? g.ly + (g.hy - g.ly) * j / (g.ny - 1) : 0.5f * (g.ly + g.hy),
                    g.nz > 1 ? g.lz + (g.hz - g.lz) * k / (g.nz - 1) : 0.5f * (g.lz + g.hz));
}

/* Where probe `idx` stands: its grid position, moved by its relocation offset when `relocated`
 * (offsets: (nprobes, 3) metres, the volume's relocation layer; not read otherwise). */
inline float3 volume_probe_moved(const volume_grid g, __global const float *restrict offsets, int relocated, int idx)
{
    float3 q = volume_probe_position(g, idx);
    if (relocated)
        q += (float3)(offsets[3 * idx], offsets[3 * idx + 1], offsets[3 * idx + 2]);
    return q;
}

/* Blend the cell's probes with weights trilinear x validity (when use_validity) x extra[corner]
 * (leak control; NULL for none), renormalised. When no weight is left, the probe that `nearest`
 * names for the corner closest to p. Coefficients 0..7 of R, G, B in ar, ag, ab; (R8, G8, B8)
 * in a8. Returns the sum of weights before renormalisation. */
inline float volume_blend_cell(__global const volume_record_t *restrict records, __global const int *restrict nearest,
                               const volume_grid g, const volume_cell *cell, const float *extra,
                               const int use_validity,
                               float8 *ar_out, float8 *ag_out, float8 *ab_out, float4 *a8_out)
{
    float8 ar = 0.0f, ag = 0.0f, ab = 0.0f;
    float4 a8 = 0.0f;   /* R8, G8, B8, sum of weights */
    #pragma unroll
    for (int corner = 0; corner < 8; ++corner) {
        __global const volume_record_t *rec = records + (size_t)cell->idx[corner] * VOLUME_RECORD;
        const float4 tail = VS_LOAD4(rec, VOLUME_RECORD_TAIL);   /* R8 G8 B8 validity */
        float w = cell->w[corner] * (use_validity ? tail.w : 1.0f);
        if (extra)
            w *= extra[corner];
        ar += w * VS_LOAD8(rec, VOLUME_RECORD_RED);
        ag += w * VS_LOAD8(rec, VOLUME_RECORD_GREEN);
        ab += w * VS_LOAD8(rec, VOLUME_RECORD_BLUE);
        a8 += w * (float4)(tail.xyz, 1.0f);
    }
    const float wsum = a8.w;
    if (wsum > 0.0f) {
        const float inv = 1.0f / wsum;
        ar *= inv; ag *= inv; ab *= inv; a8 *= inv;
    } else {
        /* The corner nearest to the point (ties toward the upper corner, as in the reference). */
        const int rx = VS_MINI((int)(cell->gx + 0.5f), g.nx - 1), ry = VS_MINI((int)(cell->gy + 0.5f), g.ny - 1);
        const int rz = VS_MINI((int)(cell->gz + 0.5f), g.nz - 1);
        __global const volume_record_t *rec = records + (size_t)nearest[rx + g.nx * (ry + g.ny * rz)] * VOLUME_RECORD;
        ar = VS_LOAD8(rec, VOLUME_RECORD_RED);
        ag = VS_LOAD8(rec, VOLUME_RECORD_GREEN);
        ab = VS_LOAD8(rec, VOLUME_RECORD_BLUE);
        a8 = VS_LOAD4(rec, VOLUME_RECORD_TAIL);
    }
    *ar_out = ar; *ag_out = ag; *ab_out = ab; *a8_out = a8;
    return wsum;
}

/* Interpolated coefficients at p with validity (no further leak control); see volume_blend_cell.
 * Returns 1 when p lies outside the box (it is clamped). */
inline int volume_blend(__global const volume_record_t *restrict records, __global const int *restrict nearest,
                        const volume_grid g, float px, float py, float pz,
                        float8 *ar_out, float8 *ag_out, float8 *ab_out, float4 *a8_out)
{
    volume_cell cell;
    const int outside = volume_locate(g, px, py, pz, &cell);
    volume_blend_cell(records, nearest, g, &cell, 0, 1, ar_out, ag_out, ab_out, a8_out);
    return outside;
}

/* E(n) = sum_lm A_l sigma_l L_lm Y_lm(n) for blended coefficients; n is a unit vector. */
inline float3 volume_irradiance(float8 ar, float8 ag, float8 ab, float4 a8,
                                float nx, float ny, float nz, float sigma1, float sigma2)
{
    float b[SH_COUNT];
    sh_basis9_weighted(nx, ny, nz, 1.0f, b);
    const float a1 = SH_AHAT1 * sigma1, a2 = SH_AHAT2 * sigma2;
    const float8 y = (float8)(SH_AHAT0 * b[0], a1 * b[1], a1 * b[2], a1 * b[3],
                              a2 * b[4], a2 * b[5], a2 * b[6], a2 * b[7]);
    const float y8 = a2 * b[8];
    return (float3)(hsum8(y * ar) + y8 * a8.x, hsum8(y * ag) + y8 * a8.y, hsum8(y * ab) + y8 * a8.z);
}

#endif
