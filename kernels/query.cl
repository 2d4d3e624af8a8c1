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
 * test measures from the moved probes); positions, normals: (N, 3) (normals normalised here), or
 * with use_order positions holds the points in visiting order, QUERY_POINT_RECORD floats a slot
 * (x y z nx ny nz, the point's index as int bits, 0: query_scatter below; normals then unused);
 * out: (N, 3); outside: 2 counters, points outside the box and points with a bad position or
 * normal (the host then finds and names them), each work-item adding its counts once; order:
 * unused here (query_scene.cl reads it). With use_order out takes the results in visiting order
 * and query_gather puts them back at the points' own indices. Each point's result is computed
 * alone, so the visiting order changes no bit of it. With VOLUME_RECORD_HALF the records are half
 * floats. Host side: shgrid/volume/query.py (QueryArgs names these arguments); float64 mirror:
 * shgrid/reference/query.py.
 */
/* Each work-item takes QUERY_POINTS_PER_ITEM consecutive slots in blocks of 16, in three steps.
 * First across the block's points, 16 lanes at a time (float16 vectors): the normals normalised,
 * the moved positions, the bad and outside points counted, the cells found (one multiply an axis,
 * the scale (n - 1) / (h - l) computed once), the 8 trilinear weights times validity (a gather of
 * 16 probes' validity a corner) and their sum, the weights renormalised, into private arrays; in
 * visiting order the points come from their sorted records (6 gathers, the records 4 blocks ahead
 * prefetched: gathers do not start the hardware's stream prefetch); with leak visibility the
 * Chebyshev weights too, a corner at a time across the lanes: the probes' grid positions from the
 * cell (the two a side, volume_probe_position's arithmetic) plus their gathered relocation
 * offsets, the direction and distance, query_oct_texel (oct_texel's operations lane by lane) and
 * the two moments gathered; the same bits as leak.h's visibility_weights point by point, which
 * took 6-10 times as long as the rest of the query (two_rooms, 1 M random points, interleaved
 * A/B in one process on the shared 2-core VM: 1.3 -> 6.0 Mpoints/s; none 11-14, validity 14).
 * Then point by point the blend: a record is two float16 halves (coefficients 0..7 of R and G; of
 * B, then R8 G8 B8 and the validity), so a corner is two FMAs of 16 lanes, and the two sums are
 * kept as the block's rows. Last, across the lanes again, the polynomial: the 16 x 16 rows
 * transposed (4 steps of one two-source shuffle a row), so that each coefficient of the 16 points
 * is one vector and E = sum_k y_k L_k is 9 FMAs a channel with the basis values y_k computed 16 at
 * a time; the results are stored interleaved 16 at a time (or one by one in visiting order). The
 * transposed polynomial replaced a reduction of shuffles per point and the basis values gathered
 * per point from private arrays, the slowest part: in cache 31.0 -> 26.9 ns a point, 8^3 random
 * 37.8 -> 35.3 (2^20 points, leak validity, interleaved A/B in one process on the 2-core VM,
 * quiet). The first form of this kernel (a point at a time, scalar: about 650 instructions a point)
 * took 129-164 ns a point sorted by cell where the 16-lane one took 76 (benchmarks/bench_query.py
 * has the end-to-end rates). volume_sample.h's scalar code stays bounce.cl's. */
#include "leak.h"

#ifndef QUERY_POINTS_PER_ITEM
#error "kernels/query.cl: QUERY_POINTS_PER_ITEM missing: build through shgrid.core.cl (shgrid.volume.query.query_defines)"
#endif
#define QUERY_LANES 16
#ifndef QUERY_SCATTER_AHEAD
#define QUERY_SCATTER_AHEAD 16   /* points: how far query_scatter fetches ahead the lines it will write */
#endif
#define QUERY_POINT_RECORD 8   /* a point in visiting order: x y z nx ny nz, its index (int bits), 0 */
#if QUERY_POINTS_PER_ITEM % QUERY_LANES
#error "kernels/query.cl: QUERY_POINTS_PER_ITEM must be a multiple of 16"
#endif

#ifndef QUERY_PORTABLE
#error "kernels/query.cl: QUERY_PORTABLE missing: build through shgrid.core.cl (shgrid.volume.query.query_defines)"
#endif
/* x86 AVX-512 builtins where the compiler offers them, else portable OpenCL C (what other devices
 * compile; QUERY_PORTABLE=1 forces it, so that the tests run it on this one too). */
#if defined(__clang__) && defined(__AVX512F__) && !QUERY_PORTABLE
#define QUERY_AVX512 1
#else
#define QUERY_AVX512 0
#endif

#if defined(VOLUME_RECORD_HALF) && QUERY_AVX512
/* 16 halves converted in one instruction (vload_half16 takes two of 8 and a shuffle) */
#define QUERY_HALF16(h) __builtin_ia32_vcvtph2ps512_mask((h), (float16)0.0f, (ushort)0xffff, 4)
#define QUERY_LOAD16(rec) QUERY_HALF16(*(__global const short16 *)(rec))
#elif defined(VOLUME_RECORD_HALF)
#define QUERY_LOAD16(rec) vload_half16(0, (rec))
#else
#define QUERY_LOAD16(rec) (*(__global const float16 *)(rec))
#endif

/* Vector conversions and sqrt inline (PoCL's library keeps convert_* and sqrt out of line), and
 * the validity of 16 probes in one gather where AVX-512 has it. */
#ifdef __clang__
#define QUERY_TO_INT(v) __builtin_convertvector((v), int16)
#define QUERY_TO_FLOAT(v) __builtin_convertvector((v), float16)
#else
#define QUERY_TO_INT(v) convert_int16_rtz(v)
#define QUERY_TO_FLOAT(v) convert_float16(v)
#endif
#if QUERY_AVX512
#define QUERY_SQRT(v) __builtin_ia32_sqrtps512((v), 4)
#else
#define QUERY_SQRT(v) sqrt(v)
#endif

/* QUERY_GATHER: 16 floats p[idx[j]] (idx: offsets in floats). QUERY_GATHER_AT: 16 floats
 * p[idx[j] * stride + add[j]], per-probe data of any volume. The AVX-512 gathers take 32-bit
 * offsets, so a volume whose per-probe arrays pass 2^31 floats (16.7 M probes with 8 x 8
 * visibility maps, 67 M with float records: shgrid.volume.query.wide_offsets) is built with the
 * portable path (QUERY_PORTABLE=1), whose offsets are size_t. */
#if QUERY_AVX512
#define QUERY_GATHER(p, idx) __builtin_ia32_gathersiv16sf((float16)0.0f, (p), (idx), (ushort)0xffff, 4)
#define QUERY_GATHER_AT(p, idx, stride, add) QUERY_GATHER((p), (idx) * (stride) + (add))
#else
inline float16 query_gather_at(__global const float *restrict p, int16 idx, int stride, int16 add)
{
    int ii[QUERY_LANES], aa[QUERY_LANES];
    float v[QUERY_LANES];
    *(int16 *)ii = idx;
    *(int16 *)aa = add;
    for (int j = 0; j < QUERY_LANES; ++j)
        v[j] = p[(size_t)ii[j] * stride + aa[j]];
    return *(float16 *)v;
}
#define QUERY_GATHER_AT(p, idx, stride, add) query_gather_at((p), (idx), (stride), (add))
#define QUERY_GATHER(p, idx) query_gather_at((p), (idx), 1, (int16)0)
#endif
/* prefetches for reading and for writing */
#ifdef __clang__
#define QUERY_PREFETCHW(p) __builtin_prefetch((p), 1)
#define QUERY_PREFETCH(p) __builtin_prefetch((p))
#else
#define QUERY_PREFETCH(p) prefetch((p), 1)
#define QUERY_PREFETCHW(p) prefetch((p), 1)
#endif

/* The validity of probes idx (16 lanes; live: the lanes in use, the others read probe 0). */
inline float16 query_validity(__global const volume_record_t *restrict records, int16 idx)
{
#ifndef VOLUME_RECORD_HALF
    return QUERY_GATHER_AT(records + VOLUME_RECORD_TAIL + 3, idx, VOLUME_RECORD, (int16)0);
#elif QUERY_AVX512
    /* the pair of halves (R8 or B8 and the validity) as one int, the validity its upper half */
    const int16 pair = __builtin_ia32_gathersiv16si((int16)0, (__global const int *)(records + VOLUME_RECORD_TAIL + 2),
                                                    idx * VOLUME_RECORD, (ushort)0xffff, 2);
    return QUERY_HALF16(__builtin_convertvector(pair >> 16, short16));
#else
    int ii[QUERY_LANES];
    float v[QUERY_LANES];
    *(int16 *)ii = idx;
    for (int j = 0; j < QUERY_LANES; ++j)
        v[j] = vload_half(0, records + (size_t)ii[j] * VOLUME_RECORD + VOLUME_RECORD_TAIL + 3);
    return *(float16 *)v;
#endif
}

/* 16 x 16 transpose in place (m[k] lane j <- m[j] lane k): four steps, each swapping one bit of
 * the row with the same bit of the lane, one two-source shuffle a row. */
#ifdef __clang__
#define QUERY_SHUFFLE2(a, b, ...) __builtin_shufflevector((a), (b), __VA_ARGS__)
#else
#define QUERY_SHUFFLE2(a, b, ...) shuffle2((a), (b), (uint16)(__VA_ARGS__))
#endif
#define QUERY_T8_LO(a, b) QUERY_SHUFFLE2(a, b, 0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23)
#define QUERY_T8_HI(a, b) QUERY_SHUFFLE2(a, b, 8, 9, 10, 11, 12, 13, 14, 15, 24, 25, 26, 27, 28, 29, 30, 31)
#define QUERY_T4_LO(a, b) QUERY_SHUFFLE2(a, b, 0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27)
#define QUERY_T4_HI(a, b) QUERY_SHUFFLE2(a, b, 4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31)
#define QUERY_T2_LO(a, b) QUERY_SHUFFLE2(a, b, 0, 1, 16, 17, 4, 5, 20, 21, 8, 9, 24, 25, 12, 13, 28, 29)
#define QUERY_T2_HI(a, b) QUERY_SHUFFLE2(a, b, 2, 3, 18, 19, 6, 7, 22, 23, 10, 11, 26, 27, 14, 15, 30, 31)
#define QUERY_T1_LO(a, b) QUERY_SHUFFLE2(a, b, 0, 16, 2, 18, 4, 20, 6, 22, 8, 24, 10, 26, 12, 28, 14, 30)
#define QUERY_T1_HI(a, b) QUERY_SHUFFLE2(a, b, 1, 17, 3, 19, 5, 21, 7, 23, 9, 25, 11, 27, 13, 29, 15, 31)
#define QUERY_TSTEP(m, bit, LO, HI)                                                    \
    _Pragma("unroll") for (int j = 0; j < QUERY_LANES; ++j) if (!(j & (bit))) {         \
        const float16 a_ = m[j], b_ = m[j | (bit)];                                     \
        m[j] = LO(a_, b_);                                                              \
        m[j | (bit)] = HI(a_, b_);                                                      \
    }
inline void query_transpose16(float16 *m)
{
    QUERY_TSTEP(m, 8, QUERY_T8_LO, QUERY_T8_HI)
    QUERY_TSTEP(m, 4, QUERY_T4_LO, QUERY_T4_HI)
    QUERY_TSTEP(m, 2, QUERY_T2_LO, QUERY_T2_HI)
    QUERY_TSTEP(m, 1, QUERY_T1_LO, QUERY_T1_HI)
}

#define QUERY_ABS(x) as_float16(as_int16(x) & 0x7fffffff)

/* oct_texel (kernels/leak.h) for 16 unit directions: the same operations lane by lane, so the
 * same texels (a zero |x| there keeps its sign, which changes no texel). */
inline int16 query_oct_texel(float16 x, float16 y, float16 z, int size)
{
    const float16 l1 = QUERY_ABS(x) + QUERY_ABS(y) + QUERY_ABS(z);
    float16 u = x / l1, w = z / l1;
    const float16 u2 = (1.0f - QUERY_ABS(w)) * (u >= 0.0f ? 1.0f : -1.0f);
    const float16 w2 = (1.0f - QUERY_ABS(u)) * (w >= 0.0f ? 1.0f : -1.0f);
    const int16 lower = y < 0.0f;
    u = lower ? u2 : u;
    w = lower ? w2 : w;
    int16 c = QUERY_TO_INT((u + 1.0f) * 0.5f * (float)size), r = QUERY_TO_INT((w + 1.0f) * 0.5f * (float)size);
    c = c < 0 ? 0 : (c >= size ? size - 1 : c);
    r = r < 0 ? 0 : (r >= size ? size - 1 : r);
    return r * size + c;
}

#define QUERY_CLAMP(x, a, b) (!((x) >= (a)) ? (float16)(a) : ((x) > (b) ? (float16)(b) : (x)))
#define QUERY_MIN(a, b) ((a) < (b) ? (a) : (b))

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
    const int i0 = get_global_id(0) * QUERY_POINTS_PER_ITEM;
    const int i1 = VS_MINI(i0 + QUERY_POINTS_PER_ITEM, n);
    if (i0 >= i1)
        return;
    /* grid coordinate = (p - lo) * scale, clamped to [0, n - 1]; cells [0, n - 2] */
    const float scx = nx > 1 ? (nx - 1) / (hx - lx) : 0.0f, scy = ny > 1 ? (ny - 1) / (hy - ly) : 0.0f;
    const float scz = nz > 1 ? (nz - 1) / (hz - lz) : 0.0f;
    const float mx = (float)(nx - 1), my = (float)(ny - 1), mz = (float)(nz - 1);
    const int cmx = VS_MAXI(nx - 2, 0), cmy = VS_MAXI(ny - 2, 0), cmz = VS_MAXI(nz - 2, 0);
    const int sx = nx > 1 ? 1 : 0, sy = ny > 1 ? nx : 0, sz = nz > 1 ? nx * ny : 0;
    const int corner_offset[8] = {0, sx, sy, sx + sy, sz, sx + sz, sy + sz, sx + sy + sz};
    const int use_validity = leak_mode != LEAK_NONE, use_extra = leak_mode == LEAK_VISIBILITY;
    /* y_k = kk_k m_k + kd_k on the monomials m = (1, y, z, x, xy, yz, zz, xz), y8 = k8 (xx - yy):
     * sh_basis9_weighted times A_l sigma_l (as volume_irradiance) */
    const float a1 = SH_AHAT1 * sigma1, a2 = SH_AHAT2 * sigma2;
    const float k0 = SH_AHAT0 * SH_C00, k1 = a1 * SH_C1, k2 = a2 * SH_C2_MIXED, k6 = a2 * (3.0f * SH_C20);
    const float d6 = -a2 * SH_C20, k8 = a2 * SH_C22;
    const int16 lane = (int16)(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    int16 outs = 0, bad = 0;
    for (int b0 = i0; b0 < i1; b0 += QUERY_LANES) {
        const int count = VS_MINI(QUERY_LANES, i1 - b0);
        float16 px, py, pz, ux, uy, uz;
        if (use_order) {   /* the sorted records (query_scatter); a partial block repeats its last */
            /* the records 4 blocks ahead (gathers do not wake the hardware's stream prefetch) */
            #pragma unroll
            for (int l = 0; l < QUERY_LANES * QUERY_POINT_RECORD; l += 16)
                QUERY_PREFETCH(positions + (size_t)QUERY_POINT_RECORD * (b0 + 4 * QUERY_LANES) + l);
            const int16 idx = QUERY_POINT_RECORD * (b0 + QUERY_MIN(lane, count - 1));
            px = QUERY_GATHER(positions, idx); py = QUERY_GATHER(positions + 1, idx); pz = QUERY_GATHER(positions + 2, idx);
            ux = QUERY_GATHER(positions + 3, idx); uy = QUERY_GATHER(positions + 4, idx); uz = QUERY_GATHER(positions + 5, idx);
        } else if (count == QUERY_LANES) {
            float16 ch[3];
            deinterleave16(positions + 3 * b0, ch);
            px = ch[0]; py = ch[1]; pz = ch[2];
            deinterleave16(normals + 3 * b0, ch);
            ux = ch[0]; uy = ch[1]; uz = ch[2];
        } else {   /* the last, partial block: its free lanes repeat its last point */
            float t[6][QUERY_LANES];
            for (int j = 0; j < QUERY_LANES; ++j) {
                const int i = b0 + VS_MINI(j, count - 1);
                for (int k = 0; k < 3; ++k) {
                    t[k][j] = positions[3 * i + k];
                    t[3 + k][j] = normals[3 * i + k];
                }
            }
            px = *(float16 *)t[0]; py = *(float16 *)t[1]; pz = *(float16 *)t[2];
            ux = *(float16 *)t[3]; uy = *(float16 *)t[4]; uz = *(float16 *)t[5];
        }
        const int16 live = lane < count;
        /* query_point, 16 at a time: unit normal and moved position; a zero-length or non-finite
         * normal or a non-finite position is counted (the host then names it) and made harmless */
        const float16 len2 = ux * ux + uy * uy + uz * uz;
        const int16 ok = len2 > 0.0f & len2 < INFINITY & ((px - px) + (py - py) + (pz - pz)) == 0.0f;
        bad -= ~ok & live;
        const float16 inv_len = 1.0f / QUERY_SQRT(len2);
        ux = ok ? ux * inv_len : 0.0f; uy = ok ? uy * inv_len : 1.0f; uz = ok ? uz * inv_len : 0.0f;
        px = ok ? px + normal_offset * ux : 0.0f;
        py = ok ? py + normal_offset * uy : 0.0f;
        pz = ok ? pz + normal_offset * uz : 0.0f;
        outs -= (px < lx | py < ly | pz < lz | px > hx | py > hy | pz > hz) & live;
        /* volume_locate */
        const float16 gx = QUERY_CLAMP((px - lx) * scx, 0.0f, mx), gy = QUERY_CLAMP((py - ly) * scy, 0.0f, my);
        const float16 gz = QUERY_CLAMP((pz - lz) * scz, 0.0f, mz);
        const int16 cx = QUERY_MIN(QUERY_TO_INT(gx), cmx), cy = QUERY_MIN(QUERY_TO_INT(gy), cmy);
        const int16 cz = QUERY_MIN(QUERY_TO_INT(gz), cmz);
        const float16 fx = gx - QUERY_TO_FLOAT(cx), fy = gy - QUERY_TO_FLOAT(cy), fz = gz - QUERY_TO_FLOAT(cz);
        const float16 ex = 1.0f - fx, ey = 1.0f - fy, ez = 1.0f - fz;
        const int16 base = cx + nx * (cy + ny * cz);
        const float16 wxy[4] = {ex * ey, fx * ey, ex * fy, fx * fy};
        /* per point, lane j of each: the base probe, the 8 weights, the probe for no weight, y_k */
        int bases[QUERY_LANES], fallback[QUERY_LANES];
        float w[8][QUERY_LANES];
        float16 rows_lo[QUERY_LANES], rows_hi[QUERY_LANES];
        *(int16 *)bases = base;
        #pragma unroll
        for (int c = 0; c < 8; ++c) {
            float16 wc = wxy[c & 3] * (c < 4 ? ez : fz);
            if (use_validity)
                wc *= query_validity(records, base + corner_offset[c]);
            *(float16 *)w[c] = wc;
        }
        if (use_extra) {   /* visibility: the Chebyshev weights, 16 points a corner */
            const int16 cxyz[3] = {cx, cy, cz};
            const int16 step[3] = {(int16)sx, (int16)(sy ? 1 : 0), (int16)(sz ? 1 : 0)};
            const float lo3[3] = {lx, ly, lz}, hi3[3] = {hx, hy, hz};
            const int n3[3] = {nx, ny, nz};
            float16 q[3][2];   /* the probes' grid positions (volume_probe_position), the cell's two a side */
            #pragma unroll
            for (int a = 0; a < 3; ++a)
                #pragma unroll
                for (int s = 0; s < 2; ++s)
                    q[a][s] = n3[a] > 1 ? lo3[a] + (hi3[a] - lo3[a]) * QUERY_TO_FLOAT(cxyz[a] + s * step[a]) / (float)(n3[a] - 1)
                                        : (float16)(0.5f * (lo3[a] + hi3[a]));
            #pragma unroll
            for (int c = 0; c < 8; ++c) {
                const int16 idx = base + corner_offset[c];
                float16 qx = q[0][c & 1], qy = q[1][(c >> 1) & 1], qz = q[2][c >> 2];
                if (relocated) {   /* measured from the moved probe, as volume_probe_moved */
                    qx += QUERY_GATHER_AT(probe_offsets, idx, 3, (int16)0);
                    qy += QUERY_GATHER_AT(probe_offsets + 1, idx, 3, (int16)0);
                    qz += QUERY_GATHER_AT(probe_offsets + 2, idx, 3, (int16)0);
                }
                const float16 vx = px - qx, vy = py - qy, vz = pz - qz;
                const float16 d = QUERY_SQRT(vx * vx + vy * vy + vz * vz);
                const int16 seen = d > 0.0f;
                const float16 inv = 1.0f / d;
                const int16 texel = query_oct_texel(vx * inv, vy * inv, vz * inv, vis_size);
                const int16 at = (seen ? texel : 0) * 2;
                const int map = vis_size * vis_size * 2;
                const float16 mean = QUERY_GATHER_AT(visibility, idx, map, at);
                const float16 m2 = QUERY_GATHER_AT(visibility + 1, idx, map, at);
                const float16 var = QUERY_ABS(m2 - mean * mean);
                const float16 t = d - mean;
                const float16 cheb = var / (var + t * t);
                float16 wv = (seen & (d > mean)) ? cheb * cheb * cheb : 1.0f;
                wv = wv > LEAK_MIN_WEIGHT ? wv : LEAK_MIN_WEIGHT;
                *(float16 *)w[c] *= wv;
            }
        }
        float16 wsum = 0.0f;
        #pragma unroll
        for (int c = 0; c < 8; ++c)
            wsum += *(float16 *)w[c];
        const int16 any = wsum > 0.0f;
        const float16 inv = any ? 1.0f / wsum : 0.0f;
        #pragma unroll
        for (int c = 0; c < 8; ++c)
            *(float16 *)w[c] *= inv;
        /* no weight: the corner nearest to the point (ties toward the upper corner, as the reference) */
        const int16 rx = QUERY_MIN(QUERY_TO_INT(gx + 0.5f), nx - 1), ry = QUERY_MIN(QUERY_TO_INT(gy + 0.5f), ny - 1);
        const int16 rz = QUERY_MIN(QUERY_TO_INT(gz + 0.5f), nz - 1);
        *(int16 *)fallback = any ? -1 : rx + nx * (ry + ny * rz);
        /* point by point: the blend of the 8 records, kept as the block's rows */
        for (int j = 0; j < QUERY_LANES; ++j) {
            float16 lo, hi;   /* lo: R0..7 G0..7; hi: B0..7, R8 G8 B8, validity, padding */
            if (fallback[j] < 0) {
                __global const volume_record_t *r = records + (size_t)bases[j] * VOLUME_RECORD;
                float16 lo2, hi2;
                lo = w[0][j] * QUERY_LOAD16(r);
                hi = w[0][j] * QUERY_LOAD16(r + 16);
                lo2 = w[1][j] * QUERY_LOAD16(r + corner_offset[1] * VOLUME_RECORD);
                hi2 = w[1][j] * QUERY_LOAD16(r + corner_offset[1] * VOLUME_RECORD + 16);
                #pragma unroll
                for (int c = 2; c < 8; c += 2) {
                    __global const volume_record_t *r0 = r + corner_offset[c] * VOLUME_RECORD;
                    __global const volume_record_t *r1 = r + corner_offset[c + 1] * VOLUME_RECORD;
                    lo += w[c][j] * QUERY_LOAD16(r0);
                    hi += w[c][j] * QUERY_LOAD16(r0 + 16);
                    lo2 += w[c + 1][j] * QUERY_LOAD16(r1);
                    hi2 += w[c + 1][j] * QUERY_LOAD16(r1 + 16);
                }
                lo += lo2; hi += hi2;
            } else {
                __global const volume_record_t *r = records + (size_t)nearest[fallback[j]] * VOLUME_RECORD;
                lo = QUERY_LOAD16(r);
                hi = QUERY_LOAD16(r + 16);
            }
            rows_lo[j] = lo;
            rows_hi[j] = hi;
        }
        /* the polynomial, 16 points across the lanes: the rows transposed into coefficients */
        const float16 y[9] = {k0, k1 * uy, k1 * uz, k1 * ux, k2 * (ux * uy), k2 * (uy * uz),
                              k6 * (uz * uz) + d6, k2 * (ux * uz), k8 * (ux * ux - uy * uy)};
        query_transpose16(rows_lo);
        float16 er = y[0] * rows_lo[0], eg = y[0] * rows_lo[8];
        #pragma unroll
        for (int k = 1; k < 8; ++k) {
            er += y[k] * rows_lo[k];
            eg += y[k] * rows_lo[8 + k];
        }
        query_transpose16(rows_hi);
        float16 eb = y[0] * rows_hi[0];
        #pragma unroll
        for (int k = 1; k < 8; ++k)
            eb += y[k] * rows_hi[k];
        er += y[8] * rows_hi[8];
        eg += y[8] * rows_hi[9];
        eb += y[8] * rows_hi[10];
        if (clamp_negative) {
            er = er > 0.0f ? er : 0.0f;
            eg = eg > 0.0f ? eg : 0.0f;
            eb = eb > 0.0f ? eb : 0.0f;
        }
        if (count == QUERY_LANES) {
            interleave16(out + 3 * b0, er, eg, eb);
        } else {
            float e[3][QUERY_LANES];
            *(float16 *)e[0] = er; *(float16 *)e[1] = eg; *(float16 *)e[2] = eb;
            for (int j = 0; j < count; ++j)
                for (int c = 0; c < 3; ++c)
                    out[3 * (b0 + j) + c] = e[c][j];
        }
    }
    int o[QUERY_LANES], b[QUERY_LANES], so = 0, sb = 0;
    *(int16 *)o = outs;
    *(int16 *)b = bad;
    for (int j = 0; j < QUERY_LANES; ++j) {
        so += o[j];
        sb += b[j];
    }
    if (so)
        atomic_add(outside, so);
    if (sb)
        atomic_add(outside + 1, sb);
}

/* Reordering, so that points that share probes are blended one after the other and find them in
 * cache (random points in a 64^3 volume otherwise miss it on every probe): a counting sort of the
 * points by bucket, a block of 2^bucket_shift cells a side, stable within a bucket. query_buckets
 * gives each point its bucket (from its position, clamped to the box; 16 points at a time) and
 * counts the buckets of each of the ranges of `range` consecutive points; query_offsets turns the
 * counts into the first slot of each (bucket, range) pair, buckets in flat order i + bnx (j + bny
 * k), ranges in order; query_scatter writes each point's record (QUERY_POINT_RECORD floats: its
 * position, normal and index) into its slot of points, with with_order its index into order too
 * (query_scene.cl reads the points through it), and overwrites the point's key with its slot.
 * The slots are the stable sort of the points by bucket (mirror:
 * shgrid.reference.query.visiting_order), keys its inverse, which query_gather reads to put the
 * results, written by the query in visiting order, back in the input's order (random reads there
 * cost less than random writes from the query: 57 against 47 + 6 ns a point). The query then reads
 * the records in sequence where it read the points through order with gathers (57.7 against 69
 * ns a point for the scatter and the query together, 2^20 random points in a 64^3 volume,
 * interleaved in one process); the scatter fetches for writing the line of the point 16 ahead
 * (QUERY_SCATTER_AHEAD: its slot as the counts stand, nearly always the one it gets), since random
 * stores otherwise wait for their lines one at a time (12.3 -> 8.0 ns a point). keys, order: (N,)
 * int; points: (N, QUERY_POINT_RECORD) float; counts: (ranges, bnx bny bnz) int. The host skips
 * all of it where a sample of the points shows them already in long runs per bucket (as a mesh's
 * vertices come). */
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
    const float mx = (float)(nx - 1), my = (float)(ny - 1), mz = (float)(nz - 1);
    int i = i0;
    /* 16 keys at a time, then their counts */
    for (; i + QUERY_LANES <= i1; i += QUERY_LANES) {
        float16 p[3];
        deinterleave16(positions + 3 * i, p);
        const int16 bx = QUERY_MIN(QUERY_TO_INT(QUERY_CLAMP((p[0] - lx) * sx, 0.0f, mx)) >> bucket_shift, bnx - 1);
        const int16 by = QUERY_MIN(QUERY_TO_INT(QUERY_CLAMP((p[1] - ly) * sy, 0.0f, my)) >> bucket_shift, bny - 1);
        const int16 bz = QUERY_MIN(QUERY_TO_INT(QUERY_CLAMP((p[2] - lz) * sz, 0.0f, mz)) >> bucket_shift, bnz - 1);
        int k[QUERY_LANES];
        *(int16 *)k = bx + bnx * (by + bny * bz);
        for (int j = 0; j < QUERY_LANES; ++j) {
            keys[i + j] = k[j];
            ++c[k[j]];
        }
    }
    for (; i < i1; ++i) {
        const int bx = (int)(VS_CLAMPF((positions[3 * i] - lx) * sx, 0.0f, mx)) >> bucket_shift;
        const int by = (int)(VS_CLAMPF((positions[3 * i + 1] - ly) * sy, 0.0f, my)) >> bucket_shift;
        const int bz = (int)(VS_CLAMPF((positions[3 * i + 2] - lz) * sz, 0.0f, mz)) >> bucket_shift;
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
                            __global float *restrict points, __global int *restrict order, const int with_order)
{
    const int r = get_global_id(0);
    __global int *restrict slot = counts + (size_t)r * buckets;
    const int i1 = VS_MINI(r * range + range, n);
    for (int i = r * range; i < i1; ++i) {
        /* the line that point i + QUERY_SCATTER_AHEAD will most likely write, fetched for writing:
         * random stores otherwise wait in the store buffer for their line, one at a time */
        if (i + QUERY_SCATTER_AHEAD < i1)
            QUERY_PREFETCHW(points + (size_t)QUERY_POINT_RECORD * slot[keys[i + QUERY_SCATTER_AHEAD]]);
        const int s = slot[keys[i]]++;
        const float8 rec = (float8)(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2],
                                    normals[3 * i], normals[3 * i + 1], normals[3 * i + 2], as_float(i), 0.0f);
        vstore8(rec, s, points);
        if (with_order)
            order[s] = i;
        keys[i] = s;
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
