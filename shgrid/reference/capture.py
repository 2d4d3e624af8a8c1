"""Float64 mirror of the baker's capture, ``kernels/capture.cl``, for tiny scenes.

Also mirrors what that kernel includes: the counter-based random numbers of ``kernels/rng.h``
(the same integer hash, so the same seeds give the same jitter and light samples), the probe rays
of ``kernels/probe_rays.h``, the direct light of ``kernels/direct.h`` (point, spot and directional
lights with shadow rays; emitters and sky by multiple importance sampling), the final-gather ray
of every lit hit (one of those cosine samples, traced on to its hit y, with the direct light
sampled again at y: the second reflection, :func:`gather`) and the cell location of
``kernels/volume_sample.h``; and the host's parts of the capture in ``shgrid.bake``: the
projection of the texel maps onto SH, the back-face fraction, the octahedral distance maps and
the delta lights seen at the probe. Rays are traced brute force (:mod:`shgrid.reference.tracer`).

Materials per hit (scenes with textures, vertex colours, alpha-tested or double-sided materials,
where the kernels build with ``MATERIALS=1``, :func:`shgrid.trace.materials.needs_per_hit`): albedo,
alpha and emission come from ``Material.evaluate`` at every hit's barycentrics
(:class:`shgrid.reference.trace.Surfaces`); every ray (primary, shadow, emitter and sky samples,
probe visibility, the delta lights' shadow rays) skips MASK holes and BLEND points its coverage draw
drops; a double-sided material's back is a front, shaded with the normal facing the ray and emitting
too; a sampled emitter point's emission is weighed by its coverage, and the emitters are picked by
area × the luminance of the emission factor × the emission texture's mean (``shgrid.trace.lighting``).
BLEND draws hash a ray's float32 bits: primary rays are traced with the kernel's float32 directions
(:func:`probe_rays_float32`), so their draws are the kernel's; secondary rays start at hit points
that float32 and float64 place apart, so their draws agree with the kernel's in distribution only
(``capture``'s ``blend_drawn`` marks the rays whose light depends on one).

Everything is float64 except the random numbers, which are exact (24-bit fractions). Written for
clarity on a few hundred triangles and a few thousand rays, not for speed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..core import cubemap, sh
from ..core.color import LUMINANCE
from ..trace.lighting import SKY_CUBE_SIZE, whole_emitters
from ..trace.materials import needs_per_hit
from ..trace.tracer import scene_epsilon
from ..core.octahedral import octahedral_texel
from ..volume.options import NORMAL_OFFSET_FRACTION
from .project import project
from .materials import Surfaces
from .tracer import capture_codes, closest, occluded

# Random dimensions of kernels/direct.h and kernels/probe_rays.h.
DIM_JITTER = 0
DIM_EMISSIVE = 2
DIM_GATHER = 5
DIM_SKY = 6
DIM_SECOND = 8

_U32 = np.uint64(0xFFFFFFFF)


# --- kernels/rng.h --------------------------------------------------------------------------


def rng_mix(x) -> np.ndarray:
    """Wellons' lowbias32 hash of 32-bit words, as ``rng_mix``: uint64 arrays holding uint32 values."""
    x = np.asarray(x, np.uint64) & _U32
    x = x ^ (x >> np.uint64(16))
    x = (x * np.uint64(0x7FEB352D)) & _U32
    x = x ^ (x >> np.uint64(15))
    x = (x * np.uint64(0x846CA68B)) & _U32
    return x ^ (x >> np.uint64(16))


def rng_bits24(seed, probe, ray, sample, dim) -> np.ndarray:
    """``rng_bits24``: 24 random bits from five counters (broadcast), uint64 arrays."""
    def word(v):
        return np.asarray(v, np.uint64) & _U32

    h = rng_mix(word(seed) ^ np.uint64(0x9E3779B9))
    h = rng_mix(h ^ word(probe))
    h = rng_mix(h ^ ((word(ray) * np.uint64(0x85EBCA6B)) & _U32))
    h = rng_mix(h ^ ((word(sample) * np.uint64(0xC2B2AE35)) & _U32) ^ ((word(dim) << np.uint64(24)) & _U32))
    return h >> np.uint64(8)


def rng_uniform(seed, probe, ray, sample, dim) -> np.ndarray:
    """``rng_uniform``: a number in [0, 1) from five counters (broadcast), float64, bit-exact."""
    return rng_bits24(seed, probe, ray, sample, dim).astype(np.float64) / 16777216.0


def radical_inverse24(s, base: int) -> np.ndarray:
    """``rng_radinv2_24`` / ``rng_radinv3_24``: floor(2^24 φ_base(s)), the radical inverse of s as 24
    bits (uint64 arrays), computed on integers as the kernels do."""
    s = np.asarray(s, np.uint64).copy()
    digits, scale = np.zeros_like(s), np.ones_like(s)
    b = np.uint64(base)
    while (s > 0).any():
        live = s > 0
        digits[live] = b * digits[live] + s[live] % b
        scale[live] *= b
        s[live] //= b
    return (digits << np.uint64(24)) // scale


def rng_rotated(seed, probe, ray, dim, point24) -> np.ndarray:
    """``rng_rotated``: point ``point24`` of a low-discrepancy set (24 bits) shifted modulo 1 by one
    random offset per (seed, probe, ray, dim), float64, bit-exact."""
    bits = rng_bits24(seed, probe, ray, 0, dim) + np.asarray(point24, np.uint64)
    return (bits & np.uint64(0xFFFFFF)).astype(np.float64) / 16777216.0


# --- kernels/probe_rays.h -------------------------------------------------------------------


def probe_rays(face_size: int, rays_per_side: int, seed: int, probes) -> np.ndarray:
    """Unnormalised directions of every ray of each probe, ``probe_ray``: (P, 6 S² K², 3) float64.

    Ray ``texel * K² + sub`` is sub-ray ``sub`` (row-major in the K × K grid) of ``texel`` (face,
    row, column); its counters are (seed, global probe index, ray). ``probes``: (P,) global indices.
    """
    s, k = face_size, rays_per_side
    ray = np.arange(6 * s * s * k * k)
    texel, sub = ray // (k * k), ray % (k * k)
    f, r, c = texel // (s * s), (texel // s) % s, texel % s
    sr, sc = sub // k, sub % k
    probes = np.asarray(probes, np.int64)[:, None]
    if k > 1:
        jr = rng_uniform(seed, probes, ray, 0, DIM_JITTER)
        jc = rng_uniform(seed, probes, ray, 0, DIM_JITTER + 1)
    else:
        jr = jc = np.full((len(probes), len(ray)), 0.5)
    ar = 2.0 * (r + (sr + jr) / k) / s - 1.0
    ac = 2.0 * (c + (sc + jc) / k) / s - 1.0
    axes = cubemap.FACE_AXES[f]                                  # (R, 3, 3)
    return axes[None, :, 0] + ar[..., None] * axes[None, :, 1] + ac[..., None] * axes[None, :, 2]


def probe_rays_float32(face_size: int, rays_per_side: int, seed: int, probes) -> np.ndarray:
    """:func:`probe_rays` in the kernel's float32 arithmetic, operation for operation: (P, R, 3)
    float64 holding float32 values, the kernel's directions bit for bit (the face axes are 0 and ±1,
    so the last step is exact whether or not the compiler fuses it)."""
    f32 = np.float32
    s, k = face_size, rays_per_side
    ray = np.arange(6 * s * s * k * k)
    texel, sub = ray // (k * k), ray % (k * k)
    f, r, c = texel // (s * s), (texel // s) % s, texel % s
    sr, sc = (sub // k).astype(f32), (sub % k).astype(f32)
    probes = np.asarray(probes, np.int64)[:, None]
    if k > 1:   # exact in float32: 24-bit fractions
        jr = rng_uniform(seed, probes, ray, 0, DIM_JITTER).astype(f32)
        jc = rng_uniform(seed, probes, ray, 0, DIM_JITTER + 1).astype(f32)
    else:
        jr = jc = np.full((len(probes), len(ray)), 0.5, f32)
    ar = f32(2) * (r.astype(f32) + (sr + jr) / f32(k)) / f32(s) - f32(1)   # as written in probe_ray
    ac = f32(2) * (c.astype(f32) + (sc + jc) / f32(k)) / f32(s) - f32(1)
    axes = cubemap.FACE_AXES[f].astype(f32)
    d = axes[None, :, 0] + ar[..., None] * axes[None, :, 1] + ac[..., None] * axes[None, :, 2]
    return d.astype(np.float64)


# --- the scene as kernels/direct.h reads it ---------------------------------------------------


@dataclass
class SceneArrays:
    """A scene in float64, as the capture's kernels read it (``shgrid.trace.lighting``).

    Attributes
    ----------
    triangles : (T, 3, 3); normal : (T, 3) unit front normals; albedo, emission : (T, 3);
    area : (T,) m²; pdf_a : (T,) probability per m² of the emitter sampling (0 off emitters);
    emissive : (E,) triangle indices; cdf : (E,) cumulative probability of choosing each (by
    power); lights : list of shgrid.scene.Light; sky : (6, s, s, 3) radiance cube;
    sky_black : bool; epsilon : the tracer's origin offset (``Tracer.epsilon``); surfaces :
    the materials evaluated per hit (:class:`shgrid.reference.trace.Surfaces`), None where the
    kernels read one albedo and emission per triangle (``albedo``, ``emission``); whole : whether
    the emitters can be taken whole (:func:`shgrid.trace.lighting.whole_emitters`).
    """

    triangles: np.ndarray
    normal: np.ndarray
    albedo: np.ndarray
    emission: np.ndarray
    area: np.ndarray
    pdf_a: np.ndarray
    emissive: np.ndarray
    cdf: np.ndarray
    lights: list
    sky: np.ndarray
    sky_black: bool
    epsilon: float
    surfaces: Surfaces | None = None
    whole: bool = False


def scene_arrays(scene) -> SceneArrays:
    """The :class:`SceneArrays` of a loaded scene."""
    tri = np.asarray(scene.triangles, np.float64).reshape(-1, 3, 3)
    t = len(tri)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(cross, axis=1)
    normal = cross / np.where(length > 0, length, 1.0)[:, None]
    area = 0.5 * length
    albedo = np.array([m.albedo for m in scene.materials], np.float64).reshape(-1, 3)[scene.tri_material]
    emission = np.array([m.emission for m in scene.materials], np.float64).reshape(-1, 3)[scene.tri_material]
    surfaces = Surfaces.of(scene) if t and needs_per_hit(scene) else None
    power = area * (emitted_power_factor(scene) @ LUMINANCE)
    emissive = np.flatnonzero(power > 0)
    pdf_a = np.zeros(t)
    cdf = np.zeros(0)
    if emissive.size:
        prob = power[emissive] / power[emissive].sum()
        cdf = np.cumsum(prob)
        cdf[-1] = 1.0
        pdf_a[emissive] = prob / area[emissive]
    sky = scene.sky
    if sky.kind == "constant":
        cube = np.broadcast_to(np.asarray(sky.radiance, np.float64) * sky.intensity, (6, 1, 1, 3))
    elif sky.kind == "cube":
        cube = np.asarray(sky.image, np.float64) * sky.intensity
    else:  # the host resamples lat-long skies onto a cube for the kernels; the same resampling here
        size = min(SKY_CUBE_SIZE, max(1, sky.image.shape[0] // 2))
        cube = cubemap.latlong_to_cube(sky.image, size).astype(np.float64) * sky.intensity
    eps = scene_epsilon(tri.reshape(-1, 3).min(axis=0), tri.reshape(-1, 3).max(axis=0)) if t else 0.0
    return SceneArrays(tri, normal, albedo, emission, area, pdf_a, emissive, cdf, list(scene.lights),
                       np.ascontiguousarray(cube), bool(scene.sky.is_black), eps, surfaces,
                       whole_emitters(scene, emissive))


def emitted_power_factor(scene) -> np.ndarray:
    """(T, 3) the emission emitter sampling weighs each triangle by (times its area): the
    material's emission factor, times its emission texture's mean RGB where it has one."""
    rows = []
    for m in scene.materials:
        e = np.asarray(m.emission, np.float64).reshape(3)
        tex = m.emission_texture
        rows.append(e if tex is None else e * tex.mean()[:3])
    return np.array(rows, np.float64).reshape(-1, 3)[scene.tri_material]


def sky_radiance(arrays: SceneArrays, directions) -> np.ndarray:
    """``sky_radiance``: the sky cube's texel in each direction, (..., 3) float64."""
    d = np.asarray(directions, np.float64)
    f, r, c = cubemap.direction_to_texel(d, arrays.sky.shape[1])
    return arrays.sky[f, r, c]


def onb(n):
    """``onb``: tangents t, b of unit normals n (N, 3) (Duff et al. 2017)."""
    s = np.where(n[:, 2] >= 0, 1.0, -1.0)
    a = -1.0 / (s + n[:, 2])
    c = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + s * n[:, 0] ** 2 * a, s * c, -s * n[:, 0]], axis=1)
    b = np.stack([c, s + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    return t, b


def _dot(a, b):
    return np.einsum("...k,...k->...", a, b)


def triangle_irradiance(x, n, nt, v) -> np.ndarray:
    """``triangle_irradiance``: the irradiance at points x (N, 3) with unit normals n (N, 3) from
    the whole triangle v (3, 3) of front normal nt (3,) and radiance 1, unoccluded: Lambert's polygon
    formula on the part above each point's tangent plane, (N,) float64 (0 behind the triangle)."""
    x, n = np.asarray(x, np.float64), np.asarray(n, np.float64)
    r = np.asarray(v, np.float64)[None] - x[:, None]                 # (N, 3, 3) vertices from x
    h = np.einsum("nvk,nk->nv", r, n)
    above = h > 0
    slots, keep = [], []                                             # the clipped polygon, in order
    for i in range(3):
        j = (i + 1) % 3
        slots.append(r[:, i])
        keep.append(above[:, i])
        crosses = above[:, i] != above[:, j]                         # the edge's point on the plane
        f = h[:, i] / np.where(crosses, h[:, i] - h[:, j], 1.0)
        slots.append(r[:, i] + np.where(crosses, f, 0.0)[:, None] * (r[:, j] - r[:, i]))
        keep.append(crosses)
    p, keep = np.stack(slots, 1), np.stack(keep, 1)                  # (N, 6, 3), (N, 6)
    order = np.argsort(~keep, axis=1, kind="stable")                 # kept slots first, in order
    p = np.take_along_axis(p, order[..., None], axis=1)
    m = keep.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = p / np.linalg.norm(p, axis=2, keepdims=True)
    k = np.arange(6)[None]
    nxt = np.take_along_axis(u, (np.where(k + 1 < m[:, None], k + 1, 0))[..., None], axis=1)
    c = np.cross(u, nxt)
    length = np.linalg.norm(c, axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        term = np.arctan2(length, _dot(u, nxt)) * np.einsum("nsk,nk->ns", c, n) / length
    term = np.where((k < m[:, None]) & (length > 0), term, 0.0)
    front = (x - np.asarray(v, np.float64)[0]) @ np.asarray(nt, np.float64) > 0
    return np.where(front & (m >= 3), 0.5 * np.abs(term.sum(axis=1)), 0.0)


def direct_irradiance(arrays: SceneArrays, x, n, seed: int, probe, ray, light_samples: int,
                      dim0: int = 0, whole: bool = False) -> np.ndarray:
    """``direct_light`` at front-face points x with unit normals n (N, 3): (N, 3) float64.

    probe, ray : (N,) the counters of each point's primary ray (global probe index, ray index).
    dim0 : shift of the emitter and cosine samples' random dimensions (``DIM_SECOND`` at a gather hit).
    whole : take the emitters whole where ``arrays.whole`` (``EMITTERS_WHOLE``, exact-direct queries):
    each one's unoccluded irradiance in closed form (:func:`triangle_irradiance`) less what the area
    samples find hidden; the cosine samples then look for the sky alone.
    With ``arrays.surfaces`` (``MATERIALS=1``): n faces the primary ray (the back of a double-sided
    surface is a front), rays skip alpha holes, emitters are evaluated where they are sampled or hit
    and shine from both sides when double-sided, and a sampled point's emission is weighed by its
    coverage (:func:`coverage`).
    """
    a, eps, ls = arrays, arrays.epsilon, light_samples
    surf = a.surfaces
    x, n = np.asarray(x, np.float64), np.asarray(n, np.float64)
    npts = len(x)
    e = np.zeros((npts, 3))
    o = x + eps * n                                  # shadow rays leave from just above the surface
    for light in a.lights:
        inten = np.asarray(light.intensity, np.float64)
        if light.type == "directional":
            w = np.broadcast_to(-np.asarray(light.direction, np.float64), x.shape)
            c = _dot(n, w)
            lit = c > 0
            lit[lit] = ~occluded(a.triangles, o[lit], w[lit], np.inf, surfaces=surf)
            e += np.where(lit, c, 0.0)[:, None] * inten
            continue
        pos = np.asarray(light.position, np.float64)
        w = pos - x                                  # geometry from the point, the shadow ray from above it
        d2 = _dot(w, w)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_d = 1.0 / np.sqrt(d2)
            c = _dot(n, w) * inv_d
            att = light.spot_attenuation(-_dot(w, np.asarray(light.direction, np.float64)) * inv_d) \
                if light.type == "spot" else np.ones(npts)
        lit = (c > 0) & (att > 0)
        lit[lit] = ~occluded(a.triangles, o[lit], (pos - o)[lit], 1.0 - eps * inv_d[lit], surfaces=surf)
        e += np.where(lit, att * c / np.where(lit, d2, 1.0), 0.0)[:, None] * inten

    s = np.arange(ls)
    pr, ry = np.asarray(probe)[:, None], np.asarray(ray)[:, None]
    acc = np.zeros((npts, ls, 3))
    n_emissive = len(a.emissive)
    whole = bool(whole and a.whole)
    if whole:                                        # each emitter's unoccluded irradiance, closed form
        for t in a.emissive:
            e += triangle_irradiance(x, n, a.normal[t], a.triangles[t])[:, None] * a.emission[t]
    if n_emissive:                                   # points on the emitters, chosen by power then area
        u0 = (s + rng_uniform(seed, pr, ry, s, dim0 + DIM_EMISSIVE)) / ls
        t = a.emissive[np.minimum(np.searchsorted(a.cdf, u0, side="right"), n_emissive - 1)]
        r1 = np.sqrt(rng_rotated(seed, pr, ry, dim0 + DIM_EMISSIVE + 1, radical_inverse24(s, 2)))[..., None]
        r2 = rng_rotated(seed, pr, ry, dim0 + DIM_EMISSIVE + 2, radical_inverse24(s, 3))[..., None]
        v = a.triangles[t]
        y = (1 - r1) * v[..., 0, :] + r1 * (1 - r2) * v[..., 1, :] + r1 * r2 * v[..., 2, :]
        w = y - x[:, None]
        d2 = _dot(w, w)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv_d = 1.0 / np.sqrt(d2)
            cx = _dot(n[:, None], w) * inv_d
            cy = -_dot(a.normal[t], w) * inv_d       # emitters shine from their front
        if surf is not None:
            cy = np.where(surf.double_sided(t), np.abs(cy), cy)    # ... or from both sides
        ok = (d2 > 0) & (cx > 0) & (cy > 0)
        if whole or surf is None:                    # (whole emitters are uniform: their factor)
            le = a.emission[t]
        else:                                        # the emission at y, weighed by its coverage
            b1, b2 = (r1 * (1 - r2))[..., 0], (r1 * r2)[..., 0]       # y's weights of v1 and v2
            le = np.zeros(t.shape + (3,))
            _, _, le[ok] = surf.evaluate(t[ok], b1[ok], b2[ok])
            cover = np.zeros(t.shape)
            cover[ok] = coverage(surf, t[ok], b1[ok], b2[ok])
            ok &= cover > 0                          # a hole emits nothing
            le *= cover[..., None]
        seen = ok.copy()
        seen[ok] = ~occluded(a.triangles, np.broadcast_to(o[:, None], y.shape)[ok], (y - o[:, None])[ok],
                             1.0 - eps * inv_d[ok], surfaces=surf)
        with np.errstate(divide="ignore", invalid="ignore"):
            if whole:                                # ... less the light the geometry hides
                acc -= np.where(ok & ~seen, cx * cy / (a.pdf_a[t] * d2), 0.0)[..., None] * le
            else:
                acc += np.where(seen, cx / (a.pdf_a[t] * d2 / cy + cx / math.pi), 0.0)[..., None] * le
    mis_emitters = n_emissive and not whole
    if mis_emitters or not a.sky_black:              # cosine-weighted directions (Malley), stratified
        tu, tv = onb(n)
        u1 = (s + rng_uniform(seed, pr, ry, s, dim0 + DIM_SKY)) / ls
        u2 = rng_rotated(seed, pr, ry, dim0 + DIM_SKY + 1, radical_inverse24(s, 2))
        r, phi = np.sqrt(u1), 2.0 * math.pi * u2
        cx = np.sqrt(np.maximum(0.0, 1.0 - u1))
        w = ((r * np.cos(phi))[..., None] * tu[:, None] + (r * np.sin(phi))[..., None] * tv[:, None]
             + cx[..., None] * n[:, None])
        ow = np.broadcast_to(o[:, None], w.shape).reshape(-1, 3)
        wf = w.reshape(-1, 3)
        if not mis_emitters:
            free = ~occluded(a.triangles, ow, wf, np.inf, surfaces=surf)
            acc += np.where(free[:, None], math.pi * sky_radiance(a, wf), 0.0).reshape(acc.shape)
        else:
            h = closest(a.triangles, ow, wf, np.inf, epsilon=0.0, surfaces=surf)
            tri = np.maximum(h.triangle, 0)
            if not a.sky_black:
                acc += np.where((h.triangle < 0)[:, None], math.pi * sky_radiance(a, wf), 0.0).reshape(acc.shape)
            if surf is None:
                on = h.front & (a.pdf_a[tri] > 0)
                with np.errstate(divide="ignore", invalid="ignore"):
                    cy = -_dot(a.normal[tri], wf)
                le = a.emission[tri]
            else:                                    # either side of a double-sided emitter, evaluated at the hit
                on = (h.front | surf.double_sided(h.triangle)) & (h.triangle >= 0) & (a.pdf_a[tri] > 0)
                cy = np.abs(_dot(a.normal[tri], wf))
                le = np.zeros((len(wf), 3))
                _, _, le[on] = surf.evaluate(h.triangle[on], h.u[on], h.v[on])
            with np.errstate(divide="ignore", invalid="ignore"):
                weight = cx.reshape(-1) / (a.pdf_a[tri] * h.t**2 / cy + cx.reshape(-1) / math.pi)
            acc += (np.where(on, weight, 0.0)[:, None] * le).reshape(acc.shape)
    return e + acc.sum(axis=1) / ls


def gather_ray(arrays: SceneArrays, x, n, seed: int, probe, ray, light_samples: int):
    """The final-gather ray of each lit hit (``capture.cl``): cosine sample number
    ``floor(u · light_samples)`` of :func:`direct_irradiance` (u on ``DIM_GATHER``; 0 for one
    sample), traced from x + ε n to its closest hit. Returns (w (N, 3) unit directions, the hits)."""
    a, ls = arrays, light_samples
    x, n = np.asarray(x, np.float64), np.asarray(n, np.float64)
    pr, ry = np.asarray(probe), np.asarray(ray)
    sg = np.zeros(len(x), np.int64) if ls == 1 else \
        np.minimum((rng_uniform(seed, pr, ry, 0, DIM_GATHER) * ls).astype(np.int64), ls - 1)
    tu, tv = onb(n)
    u1 = (sg + rng_uniform(seed, pr, ry, sg, DIM_SKY)) / ls
    u2 = rng_rotated(seed, pr, ry, DIM_SKY + 1, radical_inverse24(sg, 2))
    r, phi = np.sqrt(u1), 2.0 * math.pi * u2
    cx = np.sqrt(np.maximum(0.0, 1.0 - u1))
    w = (r * np.cos(phi))[:, None] * tu + (r * np.sin(phi))[:, None] * tv + cx[:, None] * n
    return w, closest(a.triangles, x + a.epsilon * n, w, np.inf, epsilon=0.0, surfaces=a.surfaces)


def gather(arrays: SceneArrays, grid, x, n, albedo, seed: int, probe, ray, light_samples: int,
           relocation=None) -> dict:
    """What the capture records of the final-gather rays of lit hits x (normals n facing the primary
    ray, albedos (N, 3), counters probe, ray): code (N,) of the gather hit y (as ``capture_codes``),
    and where it is lit (a front face): second (N, 3) = albedo albedo_y / π · E_direct(y) (the second
    reflection toward the probe), mask (N,) the 8 cell probes that see y, record (N, 9) = y, y's
    normal facing the gather ray, albedo albedo_y / π; zeros elsewhere."""
    a = arrays
    npts = len(x)
    w, h = gather_ray(a, x, n, seed, probe, ray, light_samples)
    code, side = capture_codes(h, a.surfaces)
    code = code.astype(np.int64)
    out = {"code": code, "second": np.zeros((npts, 3)), "mask": np.zeros(npts, np.uint8),
           "record": np.zeros((npts, 9))}
    lit = np.flatnonzero(code >= 0)
    if not lit.size:
        return out
    tri = code[lit]
    if a.surfaces is None:
        galbedo = a.albedo[tri]
    else:
        galbedo, _, _ = a.surfaces.evaluate(tri, h.u[lit], h.v[lit])
    y = x[lit] + a.epsilon * n[lit] + h.t[lit, None] * w[lit]
    gn = a.normal[tri] * side[lit, None]
    thr = np.asarray(albedo, np.float64)[lit] * galbedo / math.pi
    ey = direct_irradiance(a, y, gn, seed, np.asarray(probe)[lit], np.asarray(ray)[lit], light_samples, DIM_SECOND)
    out["second"][lit] = thr * ey
    out["mask"][lit] = probe_visibility_mask(a, grid, y, gn, relocation)
    out["record"][lit] = np.concatenate([y, gn, thr], axis=1)
    return out


def coverage(surfaces: Surfaces, tri, b1, b2) -> np.ndarray:
    """``material_coverage``: the expected coverage of points (b1, b2) of triangles ``tri`` (N,):
    1 where opaque, 0 in a MASK hole (1 elsewhere), alpha clamped to [0, 1] on BLEND."""
    tri = np.asarray(tri, np.int64).reshape(-1)
    mats = np.asarray(surfaces.tri_material)[tri]
    modes = np.array([m.alpha_mode for m in surfaces.materials])[mats]
    cutoff = np.array([m.alpha_cutoff for m in surfaces.materials])[mats]
    _, alpha, _ = surfaces.evaluate(tri, b1, b2)
    return np.select([modes == "MASK", modes == "BLEND"],
                     [np.where(alpha < cutoff, 0.0, 1.0), np.clip(alpha, 0.0, 1.0)], 1.0)


# --- kernels/volume_sample.h: the bake grid's cell around a point ------------------------------


def locate_cell(grid, points):
    """``volume_locate``: the 8 corner probes of each point's cell (clamped to the box).

    Returns idx (N, 8) flat probe indices (corner = dx + 2 dy + 4 dz), w (N, 8) trilinear weights,
    g (N, 3) continuous grid coordinates; float64.
    """
    p = np.asarray(points, np.float64)
    lo, hi, dims = np.array(grid.bounds_min), np.array(grid.bounds_max), np.array(grid.dims)
    frac = (p - lo) / np.where(hi > lo, hi - lo, 1.0)
    frac = np.where(frac >= 0, np.minimum(frac, 1.0), 0.0)          # NaN clamps to 0, as VS_CLAMPF
    g = np.where(dims > 1, frac * (dims - 1), 0.0)
    c = np.minimum(g.astype(np.int64), np.maximum(dims - 2, 0))
    f = g - c
    nx, ny, _ = grid.dims
    step = np.where(dims > 1, [1, nx, nx * ny], 0)
    base = c @ np.array([1, nx, nx * ny])
    corners = np.array([[k & 1, (k >> 1) & 1, k >> 2] for k in range(8)])   # (8, 3)
    idx = base[:, None] + corners @ step
    w = np.prod(np.where(corners[None], f[:, None], 1.0 - f[:, None]), axis=2)
    return idx, w, g


def normal_offset(grid) -> float:
    """The bake's offset of hit points along their normal: a fraction of the smallest spacing."""
    spacing = grid.spacing
    return float(NORMAL_OFFSET_FRACTION * spacing[spacing > 0].min()) if (spacing > 0).any() else 0.0


def probe_visibility_mask(arrays: SceneArrays, grid, x, n, relocation=None) -> np.ndarray:
    """Which of the 8 probes of the cell around x + offset·n see the point x (N,): (N,) uint8 bits.

    A probe sees it when the segment from x + ε n to the probe is free (``capture.cl``); the
    probes stand at their grid points moved by ``relocation`` ((N, 3) offsets of the whole grid).
    """
    eps = arrays.epsilon
    idx, _, _ = locate_cell(grid, x + normal_offset(grid) * n)
    so = x + eps * n
    at = grid.positions().reshape(-1, 3)
    if relocation is not None:
        at = at + np.asarray(relocation, np.float64).reshape(-1, 3)
    q = at[idx] - so[:, None]                                         # (N, 8, 3)
    length = np.linalg.norm(q, axis=2)
    safe = np.where(length > 0, length, 1.0)
    blocked = occluded(arrays.triangles, np.broadcast_to(so[:, None], q.shape).reshape(-1, 3),
                       q.reshape(-1, 3), (1.0 - eps / safe).reshape(-1),
                       surfaces=arrays.surfaces).reshape(length.shape)
    sees = (length <= 0) | ~blocked
    return (sees * (1 << np.arange(8))).sum(axis=1).astype(np.uint8)


# --- BLEND coverage draws of secondary rays -----------------------------------------------------


def _alpha_modes(surfaces: Surfaces, tri) -> np.ndarray:
    modes = np.array([m.alpha_mode for m in surfaces.materials])
    return modes[np.asarray(surfaces.tri_material)[np.asarray(tri, np.int64).reshape(-1)]]


def has_blend(surfaces: Surfaces) -> bool:
    """Some triangle's material is BLEND (its points are kept or skipped by coverage draws)."""
    return bool((_alpha_modes(surfaces, np.arange(len(surfaces.tri_material))) == "BLEND").any())


@dataclass
class FixedCoverage(Surfaces):
    """Surfaces whose BLEND points every ray keeps (``kept``) or skips wherever some draw could:
    the two outcomes between which every coverage draw falls. A draw u ∈ [0, 1) keeps a point when
    u < alpha: some draw keeps it where alpha > 0, some skips it where alpha < 1."""

    kept: bool = True

    @classmethod
    def around(cls, surfaces: Surfaces, kept: bool) -> "FixedCoverage":
        return cls(surfaces.tri_material, surfaces.materials, surfaces.tri_uv, surfaces.tri_color, kept)

    def holes(self, tri, b1, b2, keys) -> np.ndarray:
        out = super().holes(tri, b1, b2, keys)
        blend = np.flatnonzero(_alpha_modes(self, tri) == "BLEND")
        if len(blend):
            _, alpha, _ = self.evaluate(np.asarray(tri).reshape(-1)[blend], np.asarray(b1).reshape(-1)[blend],
                                        np.asarray(b2).reshape(-1)[blend])
            out[blend] = ~(alpha > 0) if self.kept else alpha < 1
        return out


def blend_dependent(arrays: SceneArrays, grid, x, n, albedo, seed: int, probe, ray, light_samples: int,
                    relocation=None) -> np.ndarray:
    """(N,) bool: the direct light at points x (normals n, albedos, counters probe, ray, as
    :func:`direct_irradiance`) or what their final-gather ray records (:func:`gather`) changes with
    the coverage draws of their secondary rays on BLEND surfaces: it differs between every such
    draw kept and every one skipped (:class:`FixedCoverage`; a ray whose draw matters changes them,
    bar exact coincidences)."""
    out = []
    for kept in (False, True):
        fixed = dataclasses.replace(arrays, surfaces=FixedCoverage.around(arrays.surfaces, kept))
        g = gather(fixed, grid, x, n, albedo, seed, probe, ray, light_samples, relocation)
        out.append((direct_irradiance(fixed, x, n, seed, probe, ray, light_samples), g))
    (e0, g0), (e1, g1) = out
    return ((e0 != e1).any(axis=1) | (g0["code"] != g1["code"]) | (g0["mask"] != g1["mask"])
            | (g0["second"] != g1["second"]).any(axis=1))


# --- the capture ------------------------------------------------------------------------------


def capture(scene, probes, face_size: int, texel_samples: int = 1, light_samples: int = 16, seed: int = 0,
            direct: bool = True, visibility_size: int = 0, visibility_reach: float = 1.5, relocation=None) -> dict:
    """Mirror of ``capture_brick``: the capture kernel, the projection and the host's summaries.

    Parameters
    ----------
    scene : shgrid.scene.Scene (a few hundred triangles at most: tracing is brute force)
    probes : (P,) flat indices into ``scene.grid`` (their global index seeds the random numbers)
    face_size, texel_samples, light_samples, seed : as ``BakeSettings``
    direct : bool
        Add albedo/π × the direct irradiance at front hits (the capture's ``DIRECT``).
    visibility_size : int
        O of the O × O octahedral distance maps (0: none).
    visibility_reach : float
        Distances are clamped to this many cell diagonals (the bake's ``VISIBILITY_REACH``).
    relocation : (N, 3), optional
        Offsets of every probe of the grid (the bake's ``relocate``): the probes capture there
        and the probe masks look at the moved probes (``probe_offsets`` of the kernel).

    Returns
    -------
    dict, float64 unless stated:
        total, indirect : (P, 9, 3) SH of the texel maps (emission, sky and the first reflection;
        that reflection alone); second : (P, 9, 3) the second reflection, through each lit hit's
        final-gather ray (:func:`gather`); maps_total, maps_indirect, maps_second :
        (P, 6 S², 3) texel maps (the mean of each texel's K² rays); backface : (P,) fraction of
        rays that hit a back face; visibility : (P, O², 2) mean and mean-square distance per
        octahedral texel, or None; t : (P, R) parametric hit distance (inf on a miss);
        code : (P, R) int64, the hit triangle on a front face, -1 a miss, -2 - triangle a back
        face; gcode : (P, R) the same of each lit hit's final-gather hit (-1 without); mask :
        (P, R) uint8, at lit gather hits the 8 cell probes that see the gather hit (bit
        dx + 2 dy + 4 dz); gather : (P, R, 9) the gather record (:func:`gather`).
        With per-hit materials (``SceneArrays.surfaces``; None otherwise): a double-sided
        material's back is a front hit (code = the triangle), and
        shade : (P, R, 4) each lit hit's albedo and the side of its normal (+1 front, −1 the back
        of a double-sided surface; zeros for misses and back faces), ``out_shade``;
        blend_drawn : (P, R) bool, the lit hits whose direct light or probe mask depends on the
        coverage draw of a secondary ray on a BLEND surface (module docstring).
    """
    a = scene_arrays(scene)
    probes = np.asarray(probes, np.int64)
    s, k = face_size, texel_samples
    texels, nrays = 6 * s * s, 6 * s * s * k * k
    pos = scene.grid.positions().reshape(-1, 3)[probes]
    if relocation is not None:
        pos = pos + np.asarray(relocation, np.float64).reshape(-1, 3)[probes]
    if a.surfaces is None:
        d = probe_rays(s, k, seed, probes).reshape(-1, 3)
    else:   # the kernel's float32 directions, whose bits key the BLEND coverage draws
        d = probe_rays_float32(s, k, seed, probes).reshape(-1, 3)
    o = np.repeat(pos, nrays, axis=0)
    h = closest(a.triangles, o, d, np.inf, epsilon=a.epsilon, surfaces=a.surfaces)
    code, side = capture_codes(h, a.surfaces)
    code = code.astype(np.int64)

    total = np.zeros((len(d), 3))
    indirect = np.zeros((len(d), 3))
    second = np.zeros((len(d), 3))
    mask = np.zeros(len(d), np.uint8)
    gcode = np.full(len(d), -1, np.int64)
    record = np.zeros((len(d), 9))
    shade = np.zeros((len(d), 4))
    drawn = np.zeros(len(d), bool)
    miss = code == -1
    total[miss] = sky_radiance(a, d[miss])
    front = np.flatnonzero(code >= 0)
    tri = code[front]
    if a.surfaces is None:
        albedo, emission = a.albedo[tri], a.emission[tri]
    else:
        albedo, _, emission = a.surfaces.evaluate(tri, h.u[front], h.v[front])
        shade[front, :3], shade[front, 3] = albedo, side[front]
    total[front] = emission
    if direct and front.size:
        x = o[front] + h.t[front, None] * d[front]
        nrm = a.normal[tri] * side[front, None]      # facing the ray (side is +1 but on double-sided backs)
        ed = direct_irradiance(a, x, nrm, seed, probes[front // nrays], front % nrays, light_samples)
        lr = albedo * ed / math.pi
        total[front] += lr
        indirect[front] = lr
        g = gather(a, scene.grid, x, nrm, albedo, seed, probes[front // nrays], front % nrays, light_samples,
                   relocation)
        gcode[front], second[front], mask[front], record[front] = g["code"], g["second"], g["mask"], g["record"]
        if a.surfaces is not None and has_blend(a.surfaces):
            drawn[front] = blend_dependent(a, scene.grid, x, nrm, albedo, seed, probes[front // nrays],
                                           front % nrays, light_samples, relocation)

    maps_total = total.reshape(len(probes), texels, k * k, 3).mean(axis=2)
    maps_ind = indirect.reshape(len(probes), texels, k * k, 3).mean(axis=2)
    maps_second = second.reshape(len(probes), texels, k * k, 3).mean(axis=2)
    code = code.reshape(len(probes), nrays)
    t = h.t.reshape(len(probes), nrays)
    dist = np.where(code == -1, np.inf, t * np.linalg.norm(d, axis=1).reshape(t.shape))
    return {
        "total": project(maps_total.reshape(-1, 6, s, s, 3)),
        "indirect": project(maps_ind.reshape(-1, 6, s, s, 3)),
        "second": project(maps_second.reshape(-1, 6, s, s, 3)),
        "maps_total": maps_total,
        "maps_indirect": maps_ind,
        "maps_second": maps_second,
        "backface": (code <= -2).mean(axis=1),
        "visibility": visibility_maps(dist, s, k, visibility_size, _reach(scene, visibility_reach))
        if visibility_size else None,
        "t": t,
        "code": code,
        "mask": mask.reshape(len(probes), nrays),
        "gcode": gcode.reshape(len(probes), nrays),
        "gather": record.reshape(len(probes), nrays, 9),
        "shade": None if a.surfaces is None else shade.reshape(len(probes), nrays, 4),
        "blend_drawn": None if a.surfaces is None else drawn.reshape(len(probes), nrays),
    }


def _reach(scene, cells: float) -> float:
    diag = (float(np.linalg.norm(scene.grid.spacing)) or float(np.linalg.norm(np.subtract(*scene.bounds[::-1])))
            or 1.0)
    return cells * diag


def visibility_maps(dist, face_size: int, texel_samples: int, size: int, reach: float) -> np.ndarray:
    """Octahedral maps of mean and mean-square hit distance (the bake's ``leak="visibility"`` layer).

    dist : (P, 6 S² K²) metres from the probe to each ray's hit (inf on a miss), clamped to
    ``reach``. Every ray of a texel counts in the octahedral texel of that texel's centre
    direction; octahedral texels no ray fell into take the probe's overall moments.
    Returns (P, O², 2) float64.
    """
    p = dist.shape[0]
    k2 = texel_samples**2
    dist = np.minimum(dist, reach).reshape(p, -1, k2)
    oct_bin = octahedral_texel(cubemap.texel_directions(face_size).reshape(-1, 3), size)
    out = np.empty((p, size * size, 2))
    for m, power in enumerate((1, 2)):
        sums = np.zeros((p, size * size))
        np.add.at(sums, (slice(None), oct_bin), (dist**power).sum(axis=2))
        count = np.bincount(oct_bin, minlength=size * size) * k2
        overall = sums.sum(axis=1, keepdims=True) / (count.sum())
        out[..., m] = np.where(count > 0, sums / np.maximum(count, 1), overall)
    return out


# --- the host: delta lights seen at the probes ------------------------------------------------


def delta_lights(scene, positions) -> np.ndarray:
    """SH (N, 9, 3) of what the point, spot and directional lights send to points (N, 3) directly.

    E · Y_lm(l) per light, l the unit direction to it, unless a shadow ray (with the tracer's
    offset ε at both ends, stopping 1e-6 short of the light) finds a triangle in between (that is
    no alpha hole for it, with per-hit materials).
    """
    a = scene_arrays(scene)
    p = np.asarray(positions, np.float64).reshape(-1, 3)
    out = np.zeros((len(p), sh.SH_COUNT, 3))
    for light in a.lights:
        inten = np.asarray(light.intensity, np.float64)
        if light.type == "directional":
            to_light = np.broadcast_to(-np.asarray(light.direction, np.float64), p.shape)
            e = np.broadcast_to(inten, p.shape)
            tmax = np.full(len(p), np.inf)
        else:
            w = np.asarray(light.position, np.float64) - p
            dist = np.linalg.norm(w, axis=1)
            ok = dist > 0
            to_light = np.where(ok[:, None], w / np.where(ok, dist, 1.0)[:, None], (0.0, 1.0, 0.0))
            att = light.spot_attenuation(-(to_light @ np.asarray(light.direction, np.float64))) * ok
            e = att[:, None] * inten / np.maximum(dist, 1e-12)[:, None] ** 2
            tmax = np.maximum(dist * (1.0 - 1e-6), 0.0)
        blocked = occluded(a.triangles, p, to_light, tmax, epsilon=a.epsilon, surfaces=a.surfaces)
        out += sh.basis(to_light)[:, :, None] * np.where(blocked[:, None], 0.0, e)[:, None, :]
    return out
