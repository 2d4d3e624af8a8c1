/* Vector helpers shared by the kernels. */
#ifndef SHGRID_VEC_H
#define SHGRID_VEC_H

/* An 8-float load from any 4-byte-aligned address, compiled inline. PoCL's kernel library keeps
 * vload8 out of line (a call per load, 3x slower here); clang-based compilers honour the reduced
 * alignment of this typedef, others get vload8. */
#ifdef __clang__
typedef float float8u __attribute__((ext_vector_type(8), aligned(4)));
typedef float float16u __attribute__((ext_vector_type(16), aligned(4)));
#define LOAD8(p) (*(__global const float8u *)(p))
#define LOAD16(p) (*(__global const float16u *)(p))
#else
#define LOAD8(p) vload8(0, (p))
#define LOAD16(p) vload16(0, (p))
#endif

/* sqrt as an instruction: PoCL's library sqrt is an out-of-line call. */
#ifdef __clang__
#define SQRTF(x) __builtin_sqrtf(x)
#else
#define SQRTF(x) sqrt(x)
#endif

inline float hsum8(float8 v)
{
    const float4 h = v.lo + v.hi;
    return (h.x + h.y) + (h.z + h.w);
}

inline float hsum16(float16 v) { return hsum8(v.lo + v.hi); }

/* 8 interleaved RGB texels (24 floats) -> R, G, B vectors. */
inline void deinterleave8(__global const float *p, float8 *ch)
{
    const float8 v0 = LOAD8(p), v1 = LOAD8(p + 8), v2 = LOAD8(p + 16);
    ch[0] = (float8)(v0.s0, v0.s3, v0.s6, v1.s1, v1.s4, v1.s7, v2.s2, v2.s5);
    ch[1] = (float8)(v0.s1, v0.s4, v0.s7, v1.s2, v1.s5, v2.s0, v2.s3, v2.s6);
    ch[2] = (float8)(v0.s2, v0.s5, v1.s0, v1.s3, v1.s6, v2.s1, v2.s4, v2.s7);
}

/* 16 interleaved RGB texels (48 floats) -> R, G, B vectors. */
inline void deinterleave16(__global const float *p, float16 *ch)
{
    const float16 a = LOAD16(p), b = LOAD16(p + 16), c = LOAD16(p + 32);
    ch[0] = (float16)(a.s0, a.s3, a.s6, a.s9, a.sc, a.sf, b.s2, b.s5,
                      b.s8, b.sb, b.se, c.s1, c.s4, c.s7, c.sa, c.sd);
    ch[1] = (float16)(a.s1, a.s4, a.s7, a.sa, a.sd, b.s0, b.s3, b.s6,
                      b.s9, b.sc, b.sf, c.s2, c.s5, c.s8, c.sb, c.se);
    ch[2] = (float16)(a.s2, a.s5, a.s8, a.sb, a.se, b.s1, b.s4, b.s7,
                      b.sa, b.sd, c.s0, c.s3, c.s6, c.s9, c.sc, c.sf);
}

/* R, G, B vectors -> 16 interleaved RGB texels (48 floats), the inverse of deinterleave16. */
inline void interleave16(__global float *p, float16 r, float16 g, float16 b)
{
    const float16 o0 = (float16)(r.s0, g.s0, b.s0, r.s1, g.s1, b.s1, r.s2, g.s2,
                                 b.s2, r.s3, g.s3, b.s3, r.s4, g.s4, b.s4, r.s5);
    const float16 o1 = (float16)(g.s5, b.s5, r.s6, g.s6, b.s6, r.s7, g.s7, b.s7,
                                 r.s8, g.s8, b.s8, r.s9, g.s9, b.s9, r.sa, g.sa);
    const float16 o2 = (float16)(b.sa, r.sb, g.sb, b.sb, r.sc, g.sc, b.sc, r.sd,
                                 g.sd, b.sd, r.se, g.se, b.se, r.sf, g.sf, b.sf);
#ifdef __clang__
    *(__global float16u *)p = o0;
    *(__global float16u *)(p + 16) = o1;
    *(__global float16u *)(p + 32) = o2;
#else
    vstore16(o0, 0, p);
    vstore16(o1, 1, p);
    vstore16(o2, 2, p);
#endif
}

#define PI_F 3.14159265358979f

/* min, max and |x| as operators: PoCL's library keeps fmin/fmax/fabs out of line (a call each). */
#define MIN_F(a, b) ((a) < (b) ? (a) : (b))
#define MAX_F(a, b) ((a) > (b) ? (a) : (b))
#define ABS8_F(x) as_float8(as_int8(x) & (int8)0x7fffffff)
#define ABS_F(x) as_float(as_int(x) & 0x7fffffff)

/* Each product rounded on its own (no fused multiply-add), whatever the including file allows:
 * the tracer's geometry relies on it (kernels/bvh.h turns contraction off for the same reason). */
inline float dot3(float3 a, float3 b)
{
#pragma OPENCL FP_CONTRACT OFF
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

#endif
