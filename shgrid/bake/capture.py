"""The capture, once per brick of probes (``kernels/capture.cl``), and the delta lights at the probes.

Every probe traces K x K rays per texel of an S x S cube map: a miss sees the sky, a back face
black (and counts toward the probe's back-face fraction), a front face its emission plus
albedo/π × the direct irradiance at the hit. The texel maps are projected onto SH at once
(``kernels/project.cl``); each ray's hit (t, triangle, probe-visibility mask) is kept for the
bounces (``bounce.py``).

Point, spot and directional lights cannot be hit by rays: what each sends to the probe itself is
added analytically (:func:`delta_lights_at_probes`), L_lm += E·Y_lm(l), with a shadow ray.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import cl, sh
from ..projection.project import project_weighted
from .context import BakeContext, KernelGrid, bake_context
from ..scene.bake_settings import BakeSettings

# A ray's record, 49 bytes: its hit (t, code) and its final-gather ray's (kernels/capture.cl):
# gcode the gather hit's code (as code), mask the 8 probes around the gather hit y that see it, and
# gather = y, y's normal (facing the gather ray), albedo_x albedo_y / π: all the bounces need.
RAY_DTYPE = np.dtype([("t", "<f4"), ("code", "<i4"), ("mask", "u1"), ("gcode", "<i4"), ("gather", "<f4", (9,))])
# With per-hit materials (shgrid.trace.materials) a ray also keeps its hit's albedo and normal side
# (kernels/capture.cl out_shade): 65 bytes.
RAY_SHADE_DTYPE = np.dtype(RAY_DTYPE.descr + [("shade", "<f4", (4,))])


@dataclass(frozen=True)
class CaptureLaunch:
    """The arguments of ``capture`` in kernels/capture.cl, by name, in the kernel's order.

    Device buffers are ``cl.to_device`` buffers; shapes are those of the kernel's comment
    (B probes of the brick, T triangles, E emissive triangles, L lights).
    """

    # __kernel void capture(
    nodes: object           # __global const float *nodes        BVH (trace.bvh)
    blocks: object          # __global const float *blocks
    block_tri: object       # __global const int *block_tri
    tris: object            # __global const float *tris          (T, 9)
    tri_info: object        # __global const float *tri_info      (T, 12)
    emissive: object        # __global const int *emissive        (E,)
    emissive_cdf: object    # __global const float *emissive_cdf  (E,)
    n_emissive: int         # const int n_emissive
    lights: object          # __global const float *lights        (L, 16)
    n_lights: int           # const int n_lights
    sky: object             # __global const float *sky           (6, SKY_SIZE, SKY_SIZE, 3)
    sky_black: int          # const int sky_black
    materials: tuple        # MAT_PARAMS (kernels/material.h): the material buffers, none when MATERIALS=0
    probes: object          # __global const float *probes        (B, 3)
    n_probes: int           # const int n_probes
    probe_base: int         # const int probe_base                global index of the brick's first probe
    eps: float              # const float eps                     the tracer's epsilon
    seed: int               # const uint seed
    grid: KernelGrid        # lx, ly, lz, hx, hy, hz, gnx, gny, gnz, normal_offset
    probe_offsets: object   # __global const float *probe_offsets (N, 3) relocation of every probe (a dummy without)
    relocated: int          # const int relocated
    out_total: object       # __global float *out_total           (B, 6 S², 3)
    out_indirect: object    # __global float *out_indirect        (B, 6 S², 3)
    out_t: object           # __global float *out_t               (B, 6 S² K²)
    out_code: object        # __global int *out_code              (B, 6 S² K²)
    out_mask: object        # __global uchar *out_mask            (B, 6 S² K²)
    out_second: object      # __global float *out_second          (B, 6 S², 3)
    out_gcode: object       # __global int *out_gcode             (B, 6 S² K²)
    out_gather: object      # __global float *out_gather          (B, 6 S² K², 9)
    out_shade: object = None  # __global float *out_shade         (B, 6 S² K², 4), only when MATERIALS
    out_len: object = None  # __global float *out_len               (B, 6 S² K²), only when RAY_LENGTHS

    def set_args(self, kernel) -> None:
        """``kernel.set_args`` with every argument in the order and type of the signature above."""
        kernel.set_args(self.nodes, self.blocks, self.block_tri,
                        self.tris, self.tri_info, self.emissive, self.emissive_cdf, np.int32(self.n_emissive),
                        self.lights, np.int32(self.n_lights), self.sky, np.int32(self.sky_black),
                        *self.materials, self.probes, np.int32(self.n_probes), np.int32(self.probe_base),
                        np.float32(self.eps), np.uint32(self.seed),
                        *self.grid.kernel_args(), self.probe_offsets, np.int32(self.relocated),
                        self.out_total, self.out_indirect, self.out_t, self.out_code, self.out_mask,
                        self.out_second, self.out_gcode, self.out_gather,
                        *(() if self.out_shade is None else (self.out_shade,)),
                        *(() if self.out_len is None else (self.out_len,)))


    def run(self, kernel, queue, items: int) -> None:
        """Set the arguments and run ``items`` work-items to completion: the buffers this launch
        holds (some made only for it) stay alive until the kernel is done with them."""
        self.set_args(kernel)
        cl.run(kernel, queue, (items,), (1,) if cl.is_cpu() else None).wait()

def capture_brick(scene, s: BakeSettings, b0: int, b1: int, direct: bool, wanted=frozenset()) -> dict:
    """The capture of probes [b0, b1) (flat grid indices).

    Parameters
    ----------
    scene : shgrid.scene.Scene
    s : BakeSettings
    b0, b1 : int
    direct : bool
        Add albedo/π × the direct irradiance at front hits (``bounces`` ≥ 1 or ``"auto"``).
    wanted : set of int
        Probes whose texel maps to return (saved cube maps).

    Returns
    -------
    dict
        ``total``, ``indirect``: projected fixed radiance (n, 9, 3) float64 (emission and sky plus
        one reflection; that reflection alone); ``second``: the second reflection, through the
        final-gather rays (n, 9, 3); ``halves``, ``halves_second``: the half-sample projections of
        indirect and of second (:func:`project_halves`), (n, 2, 9, 3); ``backface``: (n,)
        fractions; ``visibility``: (n, O², 2) float32 or None; ``front_hits``, ``gather_hits``: int
        (primary and final-gather rays that hit a front face); ``maps``, ``maps_second``:
        {probe: (6 S², 3) float32} of total and of second; ``rays``: (n 6 S² K²,) :data:`RAY_DTYPE` (:data:`RAY_SHADE_DTYPE` with per-hit materials).
    """
    ctx = bake_context(scene, s)
    kern = cl.kernel("capture.cl", "capture", {**ctx.defines, "DIRECT": int(direct),
                                               "RAY_LENGTHS": int(ctx.ray_lengths)})
    queue = cl.get_queue()
    n = b1 - b0
    tex_total = np.empty((n, ctx.texels, 3), np.float32)
    tex_ind = np.empty((n, ctx.texels, 3), np.float32)
    ray_t = np.empty(n * ctx.rays_per_probe, np.float32)
    ray_code = np.empty(n * ctx.rays_per_probe, np.int32)
    ray_mask = np.empty(n * ctx.rays_per_probe, np.uint8)
    tex_second = np.empty((n, ctx.texels, 3), np.float32)
    ray_gcode = np.empty(n * ctx.rays_per_probe, np.int32)
    ray_gather = np.empty((n * ctx.rays_per_probe, 9), np.float32)
    outputs = (tex_total, tex_ind, ray_t, ray_code, ray_mask, tex_second, ray_gcode, ray_gather)
    shaded = ctx.lighting.materials.enabled
    if shaded:
        ray_shade = np.empty((n * ctx.rays_per_probe, 4), np.float32)
        outputs += (ray_shade,)
    ray_len = np.empty(n * ctx.rays_per_probe, np.float32) if ctx.ray_lengths else None
    if ray_len is not None:
        outputs += (ray_len,)
    out_bufs = [cl.to_device(a, write=True) for a in outputs]
    lighting = ctx.lighting
    nodes, blocks, block_tri = lighting.bvh_args()
    tris, tri_info, emissive, emissive_cdf, lights, sky = lighting.bufs
    CaptureLaunch(
        nodes=nodes, blocks=blocks, block_tri=block_tri,
        tris=tris, tri_info=tri_info, emissive=emissive, emissive_cdf=emissive_cdf, n_emissive=lighting.n_emissive,
        lights=lights, n_lights=lighting.n_lights, sky=sky, sky_black=lighting.sky_black,
        materials=tuple(lighting.tracer.material_args()),
        probes=cl.to_device(np.ascontiguousarray(ctx.positions[b0:b1], np.float32)), n_probes=n, probe_base=b0,
        eps=lighting.tracer.epsilon, seed=s.seed, grid=ctx.kernel_grid,
        probe_offsets=cl.to_device(np.zeros(3, np.float32) if ctx.offsets is None
                                   else np.ascontiguousarray(ctx.offsets, np.float32)),
        relocated=int(ctx.offsets is not None),
        out_total=out_bufs[0], out_indirect=out_bufs[1], out_t=out_bufs[2], out_code=out_bufs[3],
        out_mask=out_bufs[4], out_second=out_bufs[5], out_gcode=out_bufs[6], out_gather=out_bufs[7],
        out_shade=out_bufs[8] if shaded else None,
        out_len=out_bufs[-1] if ray_len is not None else None,
    ).run(kern, queue, ctx.items(n))
    for buf, a in zip(out_bufs, outputs):
        cl.read_back(queue, buf, a)
    rays = np.empty(len(ray_t), RAY_SHADE_DTYPE if shaded else RAY_DTYPE)
    rays["t"], rays["code"], rays["mask"] = ray_t, ray_code, ray_mask
    rays["gcode"], rays["gather"] = ray_gcode, ray_gather
    if shaded:
        rays["shade"] = ray_shade
    return {
        "total": project_weighted(tex_total, ctx.weights).astype(np.float64),
        "indirect": project_weighted(tex_ind, ctx.weights).astype(np.float64),
        "second": project_weighted(tex_second, ctx.weights).astype(np.float64),
        "halves": project_halves(tex_ind, ctx.weights, s.face_size),
        "halves_second": project_halves(tex_second, ctx.weights, s.face_size),
        "backface": (ray_code.reshape(n, -1) <= -2).mean(axis=1),
        "visibility": visibility_maps(ctx, s, n, rays, ray_len) if s.visibility_size else None,
        "front_hits": int((ray_code >= 0).sum()),
        "maps": {p: tex_total[p - b0].copy() for p in sorted(wanted) if b0 <= p < b1},
        "maps_second": {p: tex_second[p - b0].copy() for p in sorted(wanted) if b0 <= p < b1},
        "gather_hits": int((ray_gcode >= 0).sum()),
        "rays": rays,
    }


def project_halves(tex, weights, face_size: int) -> np.ndarray:
    """The SH projections of the two halves of each probe's texel map, (n, 2, 9, 3) float64:
    texels with an even, then an odd, row + column, each half weighted twice. Their spread
    estimates the noise of the whole map's projection (two independent half-sample estimates)."""
    r, c = np.divmod(np.arange(6 * face_size * face_size) % (face_size * face_size), face_size)
    odd = ((r + c) % 2).astype(bool)
    w = np.asarray(weights)
    return np.stack([project_weighted(tex, np.where(odd, 0.0, 2.0 * w).astype(w.dtype)),
                     project_weighted(tex, np.where(odd, 2.0 * w, 0.0).astype(w.dtype))], axis=1).astype(np.float64)


def visibility_maps(ctx: BakeContext, s: BakeSettings, n: int, rays, ray_len=None) -> np.ndarray:
    """Per probe of a brick, the O x O octahedral map of mean and mean-square hit distance.

    A ray's distance is t × the length of its own unnormalised direction: ``ray_len``
    (n 6 S² K²,), what the capture wrote with ``RAY_LENGTHS`` (K > 1: jittered rays), else its
    texel centre's, ``ctx.dir_len`` (K = 1: every ray is its texel's centre).

    Returns
    -------
    ndarray, shape (n, O², 2), float32
        Distances clamped to ``ctx.reach``; misses count as ``ctx.reach``.
    """
    o2 = s.visibility_size ** 2
    k2 = s.texel_samples ** 2
    t = rays["t"].reshape(n, ctx.texels, k2).astype(np.float64)
    if ray_len is None:
        if k2 != 1:
            raise ValueError("visibility_maps: rays jittered within their texel (K > 1) need their own lengths")
        length = ctx.dir_len[None, :, None]
    else:
        length = np.asarray(ray_len, np.float64).reshape(n, ctx.texels, k2)
    dist = np.where(rays["code"].reshape(n, ctx.texels, k2) == -1, np.inf, t * length)
    dist = np.minimum(dist, ctx.reach)
    bins = (np.arange(n)[:, None] * o2 + ctx.oct[None, :]).reshape(-1)
    count = np.bincount(bins, minlength=n * o2).reshape(n, o2) * k2
    m1 = np.bincount(bins, weights=dist.sum(axis=2).reshape(-1), minlength=n * o2).reshape(n, o2)
    m2 = np.bincount(bins, weights=(dist**2).sum(axis=2).reshape(-1), minlength=n * o2).reshape(n, o2)
    # Texels no ray fell into (small face sizes) take the probe's overall moments.
    empty = count == 0
    total = np.maximum(count.sum(axis=1, keepdims=True), 1)
    out = np.empty((n, o2, 2), np.float32)
    out[..., 0] = np.where(empty, m1.sum(axis=1, keepdims=True) / total, m1 / np.maximum(count, 1))
    out[..., 1] = np.where(empty, m2.sum(axis=1, keepdims=True) / total, m2 / np.maximum(count, 1))
    return out


def delta_lights_at_probes(scene, tracer, positions) -> np.ndarray:
    """SH coefficients of the point, spot and directional lights seen from each probe.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    tracer : shgrid.trace.tracer.Tracer
        For the shadow rays.
    positions : ndarray, shape (N, 3)

    Returns
    -------
    ndarray, shape (N, 9, 3), float64
        Σ over unblocked lights of E·Y_lm(l): E the irradiance (W/m²) the light gives at the probe
        facing it, l the unit direction toward it.
    """
    out = np.zeros((len(positions), 9, 3))
    for light in scene.lights:
        if light.type == "directional":
            to_light = np.broadcast_to(-np.asarray(light.direction, float), positions.shape)
            e = np.broadcast_to(light.intensity, positions.shape).astype(np.float64)
            tmax = np.full(len(positions), np.inf)
        else:
            w = np.asarray(light.position, float) - positions
            d = np.linalg.norm(w, axis=1)
            ok = d > 0
            to_light = np.where(ok[:, None], w / np.where(ok, d, 1.0)[:, None], (0.0, 1.0, 0.0))
            cos_spot = -(to_light @ np.asarray(light.direction, float)) if light.type == "spot" else np.ones(len(d))
            att = light.spot_attenuation(cos_spot) * ok
            e = att[:, None] * light.intensity[None, :] / np.maximum(d, 1e-12)[:, None] ** 2
            tmax = np.maximum(d * (1.0 - 1e-6), 0.0)
        blocked = tracer.occluded(positions, to_light, tmax) if len(positions) else np.zeros(0, bool)
        e = np.where(blocked[:, None], 0.0, e)
        out += sh.basis(to_light)[:, :, None] * e[:, None, :]
    return out
