"""Materials on the device: per-triangle attributes, material records and textures in three buffers.

The host half of ``kernels/material.h``, which evaluates albedo, alpha and emission at every ray
hit exactly as :meth:`shgrid.scene.material.Material.evaluate` and
:meth:`shgrid.scene.material.Texture.sample` define them (float64 reference there, float32 with
half-precision texels here). Every layout below is defined once, here, and handed to the kernels as
``-D`` constants by :meth:`MaterialTable.kernel_defines`.

When the path is off
--------------------
A scene without textures, vertex colours, alpha-tested or double-sided materials builds its
kernels with ``MATERIALS=0``: they read one albedo and one emission per triangle (``tri_info``,
:mod:`shgrid.trace.lighting`) and give bit-identical results to a build without this module.
``MATERIAL_ALPHA=1`` (only when some triangle can be a hole) adds the alpha test to the
traversals of ``kernels/bvh.h``.

Buffers (float32 words unless said; ``int`` words hold int32 bits)
-----------------------------------------------------------------
``tri_attr`` (T, TRI_FLOATS), one record per triangle::

    TRI_MATERIAL            int    index of the triangle's material record
    TRI_UV + 6 s + 2 k      u, v   UV set slot s (see ``uv_sets``) at vertex k (0, 1, 2)
    TRI_COLOR + 4 k         RGBA   linear vertex colour at vertex k (only when ``colors``)

``table`` (W,): the material records (MAT_FLOATS words each, material i at word i·MAT_FLOATS), then
the texture records (TEX_FLOATS words each); a material names its textures by the word offset of
their record in this same buffer (-1: none)::

    material: MAT_ALBEDO rgb, MAT_ALPHA a, MAT_EMISSION rgb, MAT_CUTOFF,
              MAT_FLAGS int (FLAG_DOUBLE_SIDED | FLAG_ALPHA_TEST | FLAG_BLEND),
              MAT_ALBEDO_TEX int, MAT_EMISSION_TEX int, 1 word padding
    texture:  TEX_TRANSFORM a00 a01 a02 a10 a11 a12 (KHR_texture_transform: s = a00 u + a01 v + a02),
              TEX_TEXELS int (first texel), TEX_WIDTH int, TEX_HEIGHT int, TEX_UV int (UV slot),
              TEX_SAMPLER int (wrap_s | wrap_t << 2 | nearest << 4; wraps WRAP_REPEAT/CLAMP/MIRROR),
              1 word padding

``texels`` (N, 4) float16: every distinct image once, row-major from its top row, **half4: 8 bytes
per texel** (a 1024² texture is 8 MiB). 8-bit sRGB textures decode to values a half holds within
2⁻¹¹ relative (:data:`TEXEL_RTOL`).

``block_alpha`` (B, 8) int32, per lane of the BVH's triangle blocks: the triangle index where it
needs the alpha test, else -1 (:meth:`MaterialTable.block_alpha`).

Alpha
-----
- MASK: a point with alpha < alpha_cutoff is a hole for every ray (capture, bounces' hit records,
  shadow, probe-visibility and leak rays): the closest-hit and any-hit traversals skip it.
- BLEND: **stochastic coverage**. A candidate hit on a BLEND triangle is kept when
  u < alpha, u ∈ [0, 1) a hash of the ray (the float32 bits of its origin and direction) and the
  triangle (:func:`blend_keep`). Each ray decides once per triangle, so its closest-hit and
  any-hit answers agree; over the many rays of a texel, a probe and the light samples the surface
  covers a fraction alpha of them, unbiased in expectation. The draw depends on the ray, not on
  the bake's seed (texel-centre rays keep their coverage pattern under another seed). Emitter
  sampling weighs a sampled point's emission by its alpha (the expected coverage) instead of drawing.
- A material is alpha-tested (FLAG_ALPHA_TEST) only when its alpha can make a hole: MASK or BLEND
  with an alpha texture or vertex-colour alpha below 1, or a constant alpha below the cutoff (MASK)
  or below 1 (BLEND). Otherwise it is opaque, exactly.

Double-sided materials: both sides are front sides, shaded with the normal facing the ray, emitting
from both sides, never back faces for validity.

Texture budget
--------------
Each texture is at most :data:`shgrid.scene.textures.MAX_TEXTURE_SIZE` texels a side; all of a
scene's distinct images together at most :data:`shgrid.scene.textures.TEXTURE_BUDGET_MIB` MiB of
half4 texels (:data:`~shgrid.scene.textures.TEXEL_BYTES` bytes each; 1 GiB: 128 textures of 1024²). The environment variable ``SHGRID_TEXTURE_BUDGET_MIB`` raises or lowers the
budget, ``SHGRID_TEXTURE_SIZE`` downscales every texture to at most that many texels a side when it
is packed (2×2 box filter, :func:`shgrid.scene.textures.fit_to_budget`). A scene over budget is
refused before anything is traced, with its estimate and both options.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core import cl
from ..core.errors import ShgridError
# The texel size, budget and its environment variables live with the textures (the scene stage
# reports them too); they stay importable from here.
from ..scene.textures import (BUDGET_ENV, MAX_TEXTURE_SIZE, SIZE_ENV, TEXEL_BYTES, TEXTURE_BUDGET_MIB,  # noqa: F401
                               fit_to_budget, texture_limits)

TEXEL_RTOL = 2.0 ** -11         # half rounding: 10 explicit mantissa bits, round to nearest
HALF_MAX = 65504.0              # the largest finite half

TRI_MATERIAL, TRI_UV = 0, 1     # words of a triangle record; colours follow the UV sets
MAT_FLOATS = 12
MAT_ALBEDO, MAT_ALPHA, MAT_EMISSION, MAT_CUTOFF, MAT_FLAGS, MAT_ALBEDO_TEX, MAT_EMISSION_TEX = 0, 3, 4, 7, 8, 9, 10
TEX_FLOATS = 12
TEX_TRANSFORM, TEX_TEXELS, TEX_WIDTH, TEX_HEIGHT, TEX_UV, TEX_SAMPLER = 0, 6, 7, 8, 9, 10
FLAG_DOUBLE_SIDED, FLAG_ALPHA_TEST, FLAG_BLEND = 1, 2, 4
WRAP_CODES = {"repeat": 0, "clamp": 1, "mirror": 2}
SAMPLER_NEAREST = 16

# BLEND coverage hash: seeds of the two mixing rounds (kernels/material.h, material_ray_key).
BLEND_KEY_SEED = 0x2545F491
BLEND_TRI_SEED = 0x9E3779B9


def _get(m, name, default):
    """A Material attribute, with the value plain (pre-texture) materials imply."""
    return getattr(m, name, default)


def _texture_of(m, name):
    return _get(m, name, None)


def _alpha_test_needed(m, color_alpha_below_one: bool) -> bool:
    """Whether material ``m`` can make a hole anywhere (see the module docstring)."""
    mode = _get(m, "alpha_mode", "OPAQUE")
    if mode == "OPAQUE":
        return False
    tex = _texture_of(m, "albedo_texture")
    if color_alpha_below_one or (tex is not None and float(np.min(tex.image[..., 3])) < 1.0):
        return True
    # The smallest alpha anywhere, compared in float32 as the kernel compares it.
    a = np.float32(_get(m, "alpha", 1.0)) * (np.float32(np.min(tex.image[..., 3])) if tex is not None else np.float32(1))
    return bool(a < np.float32(_get(m, "alpha_cutoff", 0.5))) if mode == "MASK" else bool(a < 1)


@dataclasses.dataclass
class MaterialTable:
    """A scene's materials packed for the kernels (layouts in the module docstring).

    Attributes
    ----------
    tri_attr : ndarray, shape (T, TRI_FLOATS), float32
    table : ndarray, shape (W,), float32
    texels : ndarray, shape (N, 4), float16
    tri_alpha : ndarray, shape (T,), bool
        Triangles whose material is alpha-tested.
    uv_sets : tuple of int
        The TEXCOORD sets packed, in slot order.
    colors : bool
        Vertex colours are packed (TRI_COLOR).
    enabled : bool
        The kernels need the per-hit path (``MATERIALS=1``).
    texture_count : int
        Distinct images packed.
    """

    tri_attr: np.ndarray
    table: np.ndarray
    texels: np.ndarray
    tri_alpha: np.ndarray
    uv_sets: tuple
    colors: bool
    enabled: bool
    texture_count: int
    _bufs: list | None = dataclasses.field(default=None, repr=False)

    @property
    def alpha(self) -> bool:
        """Some triangle can be a hole (``MATERIAL_ALPHA=1``)."""
        return bool(self.enabled and self.tri_alpha.any())

    @property
    def tri_floats(self) -> int:
        return int(self.tri_attr.shape[1])

    @property
    def texture_bytes(self) -> int:
        return int(len(self.texels) * TEXEL_BYTES)

    def kernel_defines(self, enabled: bool | None = None) -> dict:
        """The ``-D`` constants of ``kernels/material.h``; ``enabled`` overrides :attr:`enabled`."""
        return kernel_defines(self, enabled)

    def block_alpha(self, block_tri: np.ndarray) -> np.ndarray:
        """(B, 8) int32: each BVH lane's triangle where it is alpha-tested, else -1."""
        bt = np.asarray(block_tri, np.int32)
        if bt.size == 0:
            return np.full((1, 8), -1, np.int32)
        tested = (bt >= 0) & self.tri_alpha[np.maximum(bt, 0)] if len(self.tri_alpha) else np.zeros(bt.shape, bool)
        return np.ascontiguousarray(np.where(tested, bt, -1), np.int32)

    def device_buffers(self) -> list:
        """[tri_attr, table, texels] on the device (kept for the table's lifetime)."""
        if self._bufs is None:
            self._bufs = [cl.to_device(self.tri_attr), cl.to_device(self.table),
                          cl.to_device(self.texels.reshape(-1))]
        return self._bufs


def uniform_emitter(m, color_alpha_below_one: bool = False) -> bool:
    """Whether material ``m`` emits the same radiance everywhere, from its front alone, and has no
    holes (``color_alpha_below_one``: its triangles' vertex colours have alpha below 1 somewhere):
    no emission texture, single-sided, no alpha test (``kernels/direct.h``'s whole-emitter term
    needs that)."""
    return (_texture_of(m, "emission_texture") is None and not _get(m, "double_sided", False)
            and not _alpha_test_needed(m, color_alpha_below_one))


def needs_per_hit(scene) -> bool:
    """Whether :func:`pack` would switch the per-hit path on for ``scene`` (``MaterialTable.enabled``),
    without packing its textures (for estimates made before the bake)."""
    if not int(scene.triangle_count):
        return False
    color = scene.tri_color
    if color is not None and (np.asarray(color) != 1.0).any():
        return True
    return any(_texture_of(m, "albedo_texture") is not None or _texture_of(m, "emission_texture") is not None
               or _get(m, "double_sided", False) or _alpha_test_needed(m, False) for m in scene.materials)


def kernel_defines(table: MaterialTable | None = None, enabled: bool | None = None) -> dict:
    """``-D`` constants for a kernel that includes ``material.h`` (or ``bvh.h``).

    ``table`` None, or a table whose path is off: ``MATERIALS=0``, ``MATERIAL_ALPHA=0``.
    """
    on = bool(table is not None and (table.enabled if enabled is None else enabled))
    if not on:
        return {"MATERIALS": 0, "MATERIAL_ALPHA": 0}
    d = {"MATERIALS": 1, "MATERIAL_ALPHA": int(bool(table.tri_alpha.any())),
         "MAT_TRI_FLOATS": table.tri_floats, "MAT_TRI_MATERIAL": TRI_MATERIAL, "MAT_TRI_UV": TRI_UV,
         "MAT_UV_SETS": len(table.uv_sets), "MAT_COLORS": int(table.colors),
         "MAT_TRI_COLOR": TRI_UV + 6 * len(table.uv_sets),
         "MAT_FLOATS": MAT_FLOATS, "MAT_ALBEDO": MAT_ALBEDO, "MAT_ALPHA": MAT_ALPHA, "MAT_EMISSION": MAT_EMISSION,
         "MAT_CUTOFF": MAT_CUTOFF, "MAT_FLAGS": MAT_FLAGS, "MAT_ALBEDO_TEX": MAT_ALBEDO_TEX,
         "MAT_EMISSION_TEX": MAT_EMISSION_TEX,
         "TEX_TRANSFORM": TEX_TRANSFORM, "TEX_TEXELS": TEX_TEXELS, "TEX_WIDTH": TEX_WIDTH,
         "TEX_HEIGHT": TEX_HEIGHT, "TEX_UV": TEX_UV, "TEX_SAMPLER": TEX_SAMPLER,
         "FLAG_DOUBLE_SIDED": FLAG_DOUBLE_SIDED, "FLAG_ALPHA_TEST": FLAG_ALPHA_TEST, "FLAG_BLEND": FLAG_BLEND,
         "WRAP_REPEAT": WRAP_CODES["repeat"], "WRAP_CLAMP": WRAP_CODES["clamp"], "WRAP_MIRROR": WRAP_CODES["mirror"],
         "SAMPLER_NEAREST": SAMPLER_NEAREST, "BLEND_KEY_SEED": BLEND_KEY_SEED, "BLEND_TRI_SEED": BLEND_TRI_SEED}
    return d


def _texture_images(materials, where: str, max_size: int) -> tuple:
    """Distinct images (by identity) of the materials' textures, checked and resampled: (list of
    (H, W, 4) float32, {id(image): index})."""
    images, index = [], {}
    for m in materials:
        for name in ("albedo_texture", "emission_texture"):
            tex = _texture_of(m, name)
            if tex is None or id(tex.image) in index:
                continue
            img = np.asarray(tex.image)
            label = tex.name or f"{m.name}.{name}"
            if img.ndim != 3 or img.shape[2] != 4 or img.shape[0] < 1 or img.shape[1] < 1:
                raise ShgridError(f"{where}: texture {label} has shape {img.shape}, expected (H, W, 4) RGBA")
            if max(img.shape[:2]) > MAX_TEXTURE_SIZE:
                raise ShgridError(f"{where}: texture {label} is {img.shape[1]}x{img.shape[0]} texels, more than the "
                                  f"{MAX_TEXTURE_SIZE} a side the device takes; resample it with "
                                  "shgrid.scene.textures.fit_to_budget")
            if not np.isfinite(img).all() or np.abs(img).max() > HALF_MAX:
                raise ShgridError(f"{where}: texture {label} has texels that are not finite or beyond {HALF_MAX:g}, "
                                  "which half-precision texels cannot hold; clamp the image")
            index[id(tex.image)] = len(images)
            images.append(fit_to_budget(img, max_size))
    return images, index


def pack(scene, budget_mib: int | None = None, max_size: int | None = None) -> MaterialTable:
    """Pack ``scene``'s triangles' materials, UVs, vertex colours and textures (module docstring).

    Parameters
    ----------
    scene : shgrid.Scene
        ``tri_material``, ``materials`` (:class:`shgrid.scene.material.Material`; plain materials
        without texture fields work as before) and the optional ``tri_uv`` (T, 3, U, 2) and
        ``tri_color`` (T, 3, 4) (absent or None: no UVs, white).
    budget_mib, max_size : int, optional
        Texture budget and largest texture side (default: :func:`texture_limits`).

    Raises
    ------
    ShgridError
        A texture of the wrong shape, too large, not finite; all textures over the budget (with
        the estimate and the options that change it).
    """
    where = scene.path or scene.name
    budget, size = texture_limits(budget_mib, max_size)
    materials = list(scene.materials)
    t = int(scene.triangle_count)
    tri_mat = np.asarray(scene.tri_material, np.int64).reshape(-1)
    tri_uv = scene.tri_uv
    tri_color = scene.tri_color
    if tri_uv is not None:
        tri_uv = np.asarray(tri_uv, np.float32)
        if tri_uv.ndim != 4 or tri_uv.shape[0] != t or tri_uv.shape[1] != 3 or tri_uv.shape[3] != 2:
            raise ShgridError(f"{where}: tri_uv has shape {tri_uv.shape}, expected ({t}, 3, U, 2)")
    if tri_color is not None:
        tri_color = np.asarray(tri_color, np.float32)
        if tri_color.shape != (t, 3, 4):
            raise ShgridError(f"{where}: tri_color has shape {tri_color.shape}, expected ({t}, 3, 4)")
    colors = bool(tri_color is not None and t and (tri_color != 1.0).any())

    images, image_index = _texture_images(materials, where, size)
    texel_count = sum(im.shape[0] * im.shape[1] for im in images)
    if texel_count * TEXEL_BYTES > budget or texel_count >= 2**31:
        largest = max(max(im.shape[:2]) for im in images)
        raise ShgridError(
            f"{where}: its {len(images)} textures need {texel_count * TEXEL_BYTES / 2**20:,.0f} MiB on the device "
            f"({texel_count:,} texels x {TEXEL_BYTES} bytes, half4; largest {largest} a side), more than the "
            f"texture budget of {budget >> 20:,} MiB; raise it with {BUDGET_ENV}=N (MiB) if the device has the "
            f"memory, or downscale the textures with {SIZE_ENV}={max(1, largest // 2)}")

    # UV slots: the sets any texture reads.
    sets = sorted({tex.texcoord for m in materials for tex in
                   (_texture_of(m, "albedo_texture"), _texture_of(m, "emission_texture")) if tex is not None})
    tri_floats = TRI_UV + 6 * len(sets) + (12 if colors else 0)
    attr = np.zeros((max(t, 1), tri_floats), np.float32)
    attr.view(np.int32)[:t, TRI_MATERIAL] = tri_mat
    for slot, s in enumerate(sets):
        if tri_uv is not None and s < tri_uv.shape[2]:
            attr[:t, TRI_UV + 6 * slot:TRI_UV + 6 * slot + 6] = tri_uv[:, :, s, :].reshape(t, 6)
    if colors:
        c0 = TRI_UV + 6 * len(sets)
        attr[:t, c0:c0 + 12] = tri_color.reshape(t, 12)

    # Per material: does a triangle of it carry vertex alpha below 1?
    color_alpha = np.zeros(len(materials), bool)
    if colors:
        low = (tri_color[:, :, 3] < 1.0).any(axis=1)
        color_alpha[np.unique(tri_mat[low])] = True

    n_tex = 2 * len(materials)
    table = np.zeros(len(materials) * MAT_FLOATS + n_tex * TEX_FLOATS, np.float32)
    words = table.view(np.int32)
    offsets = np.concatenate([[0], np.cumsum([im.shape[0] * im.shape[1] for im in images])]).astype(np.int64)
    tex_word = len(materials) * MAT_FLOATS
    alpha_mat = np.zeros(len(materials), bool)
    any_feature = colors
    for i, m in enumerate(materials):
        r = i * MAT_FLOATS
        table[r + MAT_ALBEDO:r + MAT_ALBEDO + 3] = np.asarray(m.albedo, np.float64)
        table[r + MAT_ALPHA] = float(_get(m, "alpha", 1.0))
        table[r + MAT_EMISSION:r + MAT_EMISSION + 3] = np.asarray(m.emission, np.float64)
        table[r + MAT_CUTOFF] = float(_get(m, "alpha_cutoff", 0.5))
        alpha_mat[i] = _alpha_test_needed(m, bool(color_alpha[i]))
        flags = (FLAG_DOUBLE_SIDED if _get(m, "double_sided", False) else 0) | \
                (FLAG_ALPHA_TEST if alpha_mat[i] else 0) | \
                (FLAG_BLEND if _get(m, "alpha_mode", "OPAQUE") == "BLEND" else 0)
        words[r + MAT_FLAGS] = flags
        any_feature |= bool(flags & (FLAG_DOUBLE_SIDED | FLAG_ALPHA_TEST))
        for word, name in ((MAT_ALBEDO_TEX, "albedo_texture"), (MAT_EMISSION_TEX, "emission_texture")):
            tex = _texture_of(m, name)
            if tex is None:
                words[r + word] = -1
                continue
            any_feature = True
            k = image_index[id(tex.image)]
            h, w = images[k].shape[:2]
            words[r + word] = tex_word
            table[tex_word + TEX_TRANSFORM:tex_word + TEX_TRANSFORM + 6] = np.asarray(tex.transform, np.float64).reshape(6)
            words[tex_word + TEX_TEXELS] = offsets[k]
            words[tex_word + TEX_WIDTH] = w
            words[tex_word + TEX_HEIGHT] = h
            words[tex_word + TEX_UV] = sets.index(tex.texcoord)
            words[tex_word + TEX_SAMPLER] = (WRAP_CODES[tex.wrap[0]] | WRAP_CODES[tex.wrap[1]] << 2
                                             | (SAMPLER_NEAREST if tex.nearest else 0))
            tex_word += TEX_FLOATS
    table = table[:max(tex_word, 1)].copy()
    texels = (np.concatenate([im.reshape(-1, 4) for im in images]).astype(np.float16) if images
              else np.zeros((1, 4), np.float16))
    tri_alpha = alpha_mat[tri_mat] if t else np.zeros(0, bool)
    return MaterialTable(attr, table, np.ascontiguousarray(texels), tri_alpha, tuple(sets), colors,
                         bool(any_feature and t), len(images))


# --- BLEND coverage, the host mirror of material_ray_key / material_blend_keep -------------------

def _mix(x):
    """Wellons' lowbias32 on uint32 arrays (kernels/rng.h rng_mix)."""
    x = np.asarray(x, np.uint32).copy()
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def ray_key(origins, directions) -> np.ndarray:
    """(N,) uint32: the hash of each ray's float32 origin and direction bits (material_ray_key)."""
    o = np.ascontiguousarray(origins, np.float32).reshape(-1, 3).view(np.uint32)
    d = np.ascontiguousarray(directions, np.float32).reshape(-1, 3).view(np.uint32)
    with np.errstate(over="ignore"):
        h = _mix(np.full(len(o), BLEND_KEY_SEED, np.uint32) ^ o[:, 0])
        for w in (o[:, 1], o[:, 2], d[:, 0], d[:, 1], d[:, 2]):
            h = _mix(h ^ w)
    return h


def blend_uniform(keys, triangles) -> np.ndarray:
    """u ∈ [0, 1) per (ray key, triangle), broadcast (material_blend_uniform); kept when u < alpha."""
    with np.errstate(over="ignore"):
        tri = np.asarray(triangles).astype(np.int64).astype(np.uint32)
        h = _mix(np.asarray(keys, np.uint32) ^ _mix(tri * np.uint32(BLEND_TRI_SEED)))
    return (h >> np.uint32(8)).astype(np.float64) * (1.0 / 16777216.0)


def evaluate_on_device(table: MaterialTable, triangles, bary) -> tuple:
    """The device's material evaluation at N points (``kernels/materials.cl``), for tests.

    Parameters
    ----------
    table : MaterialTable
    triangles : array_like, shape (N,), int
    bary : array_like, shape (N, 2)
        Weights b1, b2 of vertices 1 and 2.

    Returns
    -------
    albedo (N, 3), alpha (N,), emission (N, 3), float32; flags (N,) int (FLAG_*).
    """
    tri = np.ascontiguousarray(triangles, np.int32).reshape(-1)
    b = np.ascontiguousarray(bary, np.float32).reshape(-1, 2)
    if len(b) != len(tri):
        raise ShgridError(f"{len(tri)} triangles but {len(b)} barycentric pairs; give one pair per point")
    n = len(tri)
    out = np.zeros((max(n, 1), 8), np.float32)
    if n:
        kern = cl.kernel("materials.cl", "material_eval", kernel_defines(table, enabled=True))
        queue = cl.get_queue()
        bufs = [cl.to_device(tri), cl.to_device(b)]
        dst = cl.to_device(out, write=True)
        extra = [cl.to_device(table.block_alpha(np.zeros((0, 8), np.int32)))] if table.tri_alpha.any() else []
        kern.set_args(bufs[0], bufs[1], np.int32(n), dst, *table.device_buffers(), *extra)
        cl.run(kern, queue, (n,))
        cl.read_back(queue, dst, out)
    out = out[:n]
    return out[:, :3], out[:, 3], out[:, 4:7], out[:, 7].astype(np.int32)
