/* The baker's bounces: light reflected twice more, gathered at the final-gather hits that
 * kernels/capture.cl recorded, from the previous bounce's indirect volume.
 *
 * Every ray of a probe whose hit x sent a final-gather ray (a cosine-distributed direction) to a
 * front face y has a gather record: y, y's unit normal n (facing the gather ray) and the throughput
 * albedo_x albedo_y / pi. The radiance it sends toward the probe is throughput * E_ind(y, n), where
 * E_ind is the irradiance of the previous indirect volume (light reflected by surfaces only;
 * kernels/volume_sample.h) at y moved normal_offset along n, blended from the probes that see y
 * (ray_mask, traced by the capture; all of the cell's valid probes when none does). The volume is
 * read only there, one reflection past the capture's exact first two: its interpolation error
 * reaches the probe attenuated by albedo_x albedo_y (a final gather, as in Jensen 1996, "Global
 * illumination using photon maps", with the volume in the photon map's place). Rays without a
 * gather hit add nothing. Texel results average the texel's K x K rays; the host projects them
 * onto SH (kernels/project.cl).
 *
 * records/nearest: the previous indirect volume (volume_sample.h); ray_gcode, ray_mask: (B, 6 S^2 K^2)
 * and ray_gather (B, 6 S^2 K^2, 9) from capture.cl; out: (B, 6 S^2, 3).
 */
#include "probe_rays.h"
#include "volume_sample.h"

#if !defined(CAPTURE_TEXELS) || !defined(FACE_SIZE) || !defined(RAYS_PER_SIDE)
#error "kernels/bounce.cl: CAPTURE_* settings missing: build through shgrid.core.cl (shgrid.bake.context)"
#endif


__kernel void bounce(__global const float *restrict records, __global const int *restrict nearest,
                     const float lx, const float ly, const float lz, const float hx, const float hy, const float hz,
                     const int gnx, const int gny, const int gnz, const float normal_offset,
                     const int n_probes, __global const int *restrict ray_gcode,
                     __global const uchar *restrict ray_mask, __global const float *restrict ray_gather,
                     __global float *restrict out)
{
    const volume_grid g = {lx, ly, lz, hx, hy, hz, gnx, gny, gnz};
    const long i0 = (long)get_global_id(0) * CAPTURE_TEXELS;
    const long i1 = min(i0 + CAPTURE_TEXELS, (long)n_probes * TEXELS);
    for (long i = i0; i < i1; ++i) {
        float lr = 0.0f, lg = 0.0f, lb = 0.0f;
        for (int sub = 0; sub < RAYS_PER_TEXEL; ++sub) {
            const long k = i * RAYS_PER_TEXEL + sub;
            if (ray_gcode[k] < 0)
                continue;
            __global const float *r = ray_gather + 9 * k;
            const float nx = r[3], ny = r[4], nz = r[5];
            const float x = r[0] + normal_offset * nx;
            const float y = r[1] + normal_offset * ny;
            const float z = r[2] + normal_offset * nz;
            float8 ar8, ag8, ab8;
            float4 a8;
            volume_cell cell;
            volume_locate(g, x, y, z, &cell);
            const uint mask = ray_mask[k];
            float extra[8];
            for (int corner = 0; corner < 8; ++corner)
                extra[corner] = (mask >> corner) & 1u ? 1.0f : 0.0f;
            if (volume_blend_cell(records, nearest, g, &cell, extra, 1, &ar8, &ag8, &ab8, &a8) <= 0.0f)
                volume_blend_cell(records, nearest, g, &cell, 0, 1, &ar8, &ag8, &ab8, &a8);  /* none visible */
            const float3 e = volume_irradiance(ar8, ag8, ab8, a8, nx, ny, nz, 1.0f, 1.0f);
            lr += r[6] * e.x;
            lg += r[7] * e.y;
            lb += r[8] * e.z;
        }
        const float s = 1.0f / RAYS_PER_TEXEL;
        out[3 * i] = lr * s;
        out[3 * i + 1] = lg * s;
        out[3 * i + 2] = lb * s;
    }
}
