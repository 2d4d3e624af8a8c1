"""What a process needs to bake bricks of one scene with one set of settings, built once and cached.

The capture (``capture.py``) and the bounces (``bounce.py``) of a brick share it: the scene's
lighting on the device, the probe positions, the cube-map projection weights, the kernels' build
defines and the bake grid as the kernels take it (:class:`KernelGrid`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core import cubemap
from ..projection.project import cube_weights
from ..core.octahedral import octahedral_texel
from ..volume import record
from ..volume.options import NORMAL_OFFSET_FRACTION
from ..scene.bake_settings import BakeSettings
from .relocate import relocate_probes

CAPTURE_TEXELS = 16     # texels per work-item: neighbouring rays share BVH nodes in cache
VISIBILITY_REACH = 1.5  # distances are clamped to this many cell diagonals (all a query looks at)


@dataclass(frozen=True)
class KernelGrid:
    """The bake grid as capture.cl and bounce.cl take it: ``lx, ly, lz, hx, hy, hz, gnx, gny, gnz,
    normal_offset`` (a ``volume_grid`` of kernels/volume_sample.h, then the offset in metres)."""

    lo: tuple
    hi: tuple
    dims: tuple
    normal_offset: float

    def kernel_args(self) -> list:
        """The ten scalar arguments, in the kernels' order and types (float, int)."""
        return [*(np.float32(v) for v in self.lo), *(np.float32(v) for v in self.hi),
                *(np.int32(d) for d in self.dims), np.float32(self.normal_offset)]


class BakeContext:
    """Per process and per (scene, settings that shape the kernels): built once (see :func:`bake_context`).

    Attributes
    ----------
    lighting : shgrid.trace.lighting.SceneLighting
    bvh_seconds : float
        Time spent building the BVH and uploading the scene.
    grid : shgrid.core.grid.Grid
    positions : ndarray, shape (N, 3), float64
        Probe positions in the grid's flat order: the grid's, moved by ``offsets``.
    offsets : ndarray, shape (N, 3), float64, or None
        Each probe's relocation offset (:mod:`shgrid.bake.relocate`; None with ``relocate`` off).
    relocate_seconds : float
    texels, rays_per_probe : int
        6 S² and 6 S² K².
    weights : ndarray
        Cube-map projection weights (``cube_weights(S)``).
    defines : dict
        Build defines shared by capture.cl and bounce.cl (capture adds ``DIRECT``).
    dir_len : ndarray, shape (6 S²,), float64
        Length of each texel centre's unnormalised direction: a ray's t to distance when K = 1.
    ray_lengths : bool
        Visibility maps with K > 1: the capture writes each jittered ray's own direction length
        (``RAY_LENGTHS``), since its texel centre's is not its own.
    oct : ndarray, shape (6 S²,), int, or None
        Each texel's octahedral texel of the visibility map (None without visibility maps).
    reach : float
        Visibility distances are clamped to this (metres).
    kernel_grid : KernelGrid
    """

    def __init__(self, scene, s: BakeSettings):
        from ..trace.lighting import SceneLighting

        t0 = time.perf_counter()
        self.lighting = SceneLighting(scene)
        self.bvh_seconds = time.perf_counter() - t0
        self.grid = g = scene.grid
        self.positions = g.positions().reshape(-1, 3)
        t0 = time.perf_counter()
        self.offsets = relocate_probes(scene, self.lighting.tracer, g, self.positions) if s.relocate else None
        if self.offsets is not None:
            self.positions = self.positions + self.offsets
        self.relocate_seconds = time.perf_counter() - t0
        size, k = s.face_size, s.texel_samples
        self.texels = 6 * size * size
        self.rays_per_probe = self.texels * k * k
        self.weights = cube_weights(size)
        self.defines = {**self.lighting.defines(s.light_samples), **record.kernel_defines(),
                        "CAPTURE_TEXELS": CAPTURE_TEXELS, "FACE_SIZE": size, "RAYS_PER_SIDE": k}
        # Visibility maps: each ray's octahedral texel and the length of its (unnormalised) direction.
        a = cubemap.texel_centres(size)
        self.dir_len = np.broadcast_to(np.sqrt(1.0 + a[:, None] ** 2 + a[None, :] ** 2), (6, size, size)).reshape(-1)
        self.ray_lengths = bool(s.visibility_size) and k > 1
        self.oct = octahedral_texel(cubemap.texel_directions(size).reshape(-1, 3), s.visibility_size) \
            if s.visibility_size else None
        spacing = g.spacing
        diag = float(np.linalg.norm(spacing)) or float(np.linalg.norm(np.subtract(*scene.bounds[::-1]))) or 1.0
        self.reach = VISIBILITY_REACH * diag
        offset = float(NORMAL_OFFSET_FRACTION * spacing[spacing > 0].min()) if (spacing > 0).any() else 0.0
        self.kernel_grid = KernelGrid(tuple(g.bounds_min), tuple(g.bounds_max), tuple(g.dims), offset)

    def items(self, n: int) -> int:
        """Work-items of a brick of ``n`` probes (CAPTURE_TEXELS texels each)."""
        return -(-n * self.texels // CAPTURE_TEXELS)


_CONTEXTS: dict = {}


def bake_context(scene, s: BakeSettings) -> BakeContext:
    """The :class:`BakeContext` of ``scene`` and ``s``, built once per process (a few kept)."""
    key = (scene.content_hash or id(scene), s.face_size, s.texel_samples, s.light_samples, s.visibility_size,
           s.relocate, scene.grid)
    if key not in _CONTEXTS:
        if len(_CONTEXTS) > 2:
            _CONTEXTS.clear()
        _CONTEXTS[key] = BakeContext(scene, s)
    return _CONTEXTS[key]
