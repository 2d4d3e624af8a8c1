"""Float64 mirror of ``kernels/query_scene.cl``'s leak "trace": each of a point's 8 probes counts only
where the segment from the point (moved off its surface by the scene's epsilon) to the probe meets
no geometry (the probe where it stands: moved by the volume's relocation layer), traced brute force (:func:`shgrid.reference.tracer.occluded`); the blend and the
irradiance are :func:`shgrid.reference.query.query`'s. Exact direct light (Monte-Carlo light
sampling) has no mirror here.
"""

from __future__ import annotations

import numpy as np

from ..trace.tracer import scene_epsilon
from .query import probe_positions, query
from .tracer import occluded


def query_scene(coeffs, validity, nearest, grid, positions, normals, scene, normal_offset=0.0,
                sigma=(1.0, 1.0), clamp_negative=False, return_weight_sum=False, relocation=None):
    """Irradiance at points with leak "trace", float64.

    Parameters
    ----------
    coeffs, validity, nearest, grid, positions, normals, normal_offset, sigma, clamp_negative, return_weight_sum
        As :func:`shgrid.reference.query.query`.
    scene : shgrid.scene.Scene
        The level whose triangles block the point-to-probe segments.
    relocation : (nz, ny, nx, 3), optional
        Probe offsets (the volume's relocation layer): segments end at the moved probes.

    Returns
    -------
    As :func:`shgrid.reference.query.query`.
    """
    n = np.asarray(normals, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    eps = scene_epsilon(*scene.bounds) if scene.triangle_count else 0.0
    origin = np.asarray(positions, np.float64) + eps * n

    def unblocked(idx):
        seg = probe_positions(grid, idx, relocation) - origin
        length = np.linalg.norm(seg, axis=1)
        tmax = 1.0 - eps / np.where(length > 0, length, 1.0)
        blocked = occluded(scene.triangles, origin, seg, tmax, epsilon=0.0) & (length > 0)
        return ~blocked

    return query(coeffs, validity, nearest, grid, positions, normals, normal_offset, sigma, clamp_negative,
                 return_weight_sum, leak="validity", corner_weight=unblocked)
