"""Float64 mirror of one bounce pass of the baker, ``kernels/bounce.cl`` (with the probe blend of
``kernels/volume_sample.h``), and of the host's projection of its texel maps (``bounce_brick``).

At every front hit that the capture recorded (with per-hit materials: every lit hit, with the
albedo and the side of the normal of its shade record), the previous indirect volume is sampled at
the hit moved ``normal_offset`` along its normal, from the cell's probes that see the hit (the
capture's mask; all of the cell's valid probes when none does; the nearest valid probe when no
weight is left), and albedo/π of its irradiance is reflected toward the probe.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import sh
from .capture import locate_cell, normal_offset, probe_rays, scene_arrays
from .project import project


def blend(coeffs, validity, nearest, grid, idx, w, g, extra=None):
    """``volume_blend_cell``: the cell's probes weighted trilinear × validity (× extra), renormalised.

    coeffs : (N, 9, 3); validity : (N,); nearest : (N,) nearest valid probe of each probe;
    idx, w, g : from :func:`shgrid.reference.capture.locate_cell`; extra : (M, 8) or None.
    Where no weight is left, the coefficients of the probe ``nearest`` names for the corner closest
    to the point. Returns (M, 9, 3) coefficients and (M,) weight sums before renormalisation.
    """
    c = np.asarray(coeffs, np.float64).reshape(-1, sh.SH_COUNT, 3)
    wt = w * np.asarray(validity, np.float64).reshape(-1)[idx]
    if extra is not None:
        wt = wt * extra
    wsum = wt.sum(axis=1)
    acc = np.einsum("mk,mkcr->mcr", wt, c[idx])
    ok = wsum > 0
    acc[ok] /= wsum[ok, None, None]
    dims = np.array(grid.dims)
    r = np.minimum((g + 0.5).astype(np.int64), dims - 1)           # ties toward the upper corner
    nx, ny, _ = grid.dims
    acc[~ok] = c[np.asarray(nearest)[r[~ok] @ np.array([1, nx, nx * ny])]]
    return acc, wsum


def bounce(scene, coeffs, validity, nearest, probes, t, code, mask, face_size: int, texel_samples: int = 1,
           seed: int = 0, shade=None, relocation=None) -> dict:
    """Mirror of ``bounce_brick``: one more reflection gathered from the previous indirect volume.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    coeffs, validity, nearest : the previous indirect volume over ``scene.grid``: (N, 9, 3) (any
        leading shape), (N,), (N,) flat index of each probe's nearest valid probe
    probes : (P,) flat indices of the probes of the pass (their global index seeds the jitter)
    t, code, mask : (P, 6 S² K²) each ray's record from the capture (parametric t, hit code,
        probe-visibility bits)
    face_size, texel_samples, seed : as ``BakeSettings``
    shade : (P, 6 S² K², 4), optional
        Each ray's shade record from the capture (albedo at the hit, side of its normal), which
        the bounce reads in place of the triangle's albedo and front normal; needed (and only
        read) for a scene with per-hit materials (``MATERIALS=1``).
    relocation : (N, 3), optional
        Offsets of every probe of the grid (the bake's ``relocate``): the rays start there.

    Returns
    -------
    dict: coeffs (P, 9, 3) float64, the SH of the texel maps; maps (P, 6 S², 3) float64, the mean
    over each texel's K² rays of albedo/π · E_ind(hit) (0 for misses and back faces); path
    (P, 6 S² K²) int8, how each ray's hit was blended: 0 from the valid probes that see it, 1 from
    the cell's valid probes (none sees it), 2 from the nearest valid probe (none in the cell is
    valid), -1 no front hit.
    """
    a = scene_arrays(scene)
    probes = np.asarray(probes, np.int64)
    s, k = face_size, texel_samples
    code = np.asarray(code).reshape(len(probes), -1)
    nrays = code.shape[1]
    d = probe_rays(s, k, seed, probes).reshape(-1, 3)
    code, t, mask = code.reshape(-1), np.asarray(t, np.float64).reshape(-1), np.asarray(mask).reshape(-1)
    front = np.flatnonzero(code >= 0)
    tri = code[front]
    if a.surfaces is None:
        nrm, albedo = a.normal[tri], a.albedo[tri]
    elif shade is None:
        raise ValueError("bounce: a scene with per-hit materials needs the capture's shade records (shade=)")
    else:
        rec = np.asarray(shade, np.float64).reshape(-1, 4)[front]
        nrm, albedo = a.normal[tri] * rec[:, 3:], rec[:, :3]
    pos = scene.grid.positions().reshape(-1, 3)[probes]
    if relocation is not None:
        pos = pos + np.asarray(relocation, np.float64).reshape(-1, 3)[probes]
    x = pos[front // nrays] + t[front, None] * d[front] + normal_offset(scene.grid) * nrm
    idx, w, g = locate_cell(scene.grid, x)
    extra = ((mask[front, None].astype(np.int64) >> np.arange(8)) & 1).astype(np.float64)
    c, wsum = blend(coeffs, validity, nearest, scene.grid, idx, w, g, extra)
    hidden = wsum <= 0                                                # no valid probe sees the hit
    path = np.full(len(code), -1, np.int8)
    path[front] = 0
    if hidden.any():
        c[hidden], wsum2 = blend(coeffs, validity, nearest, scene.grid, idx[hidden], w[hidden], g[hidden])
        path[front[hidden]] = np.where(wsum2 > 0, 1, 2)
    e = np.einsum("mk,mkc->mc", sh.basis(nrm) * sh.A_HAT, c)
    radiance = np.zeros((len(code), 3))
    radiance[front] = albedo * e / math.pi
    maps = radiance.reshape(len(probes), 6 * s * s, k * k, 3).mean(axis=2)
    return {"coeffs": project(maps.reshape(-1, 6, s, s, 3)), "maps": maps, "path": path.reshape(len(probes), nrays)}
