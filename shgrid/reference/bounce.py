"""Float64 mirror of one bounce pass of the baker, ``kernels/bounce.cl`` (with the probe blend of
``kernels/volume_sample.h``), and of the host's projection of its texel maps (``bounce_brick``).

At every lit final-gather hit y that the capture recorded (its gather record: y, y's normal facing
the gather ray, albedo_x albedo_y / π), the previous indirect volume is sampled at y moved
``normal_offset`` along its normal, from the cell's probes that see y (the capture's mask; all of
the cell's valid probes when none does; the nearest valid probe when no weight is left), and the
record's throughput times that irradiance reaches the probe.
"""

from __future__ import annotations

import numpy as np

from ..core import sh
from .capture import locate_cell, normal_offset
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


def bounce(scene, coeffs, validity, nearest, gcode, mask, gather, face_size: int, texel_samples: int = 1) -> dict:
    """Mirror of ``bounce_brick``: two more reflections, gathered from the previous indirect volume
    at the capture's final-gather hits.

    Parameters
    ----------
    scene : shgrid.scene.Scene
    coeffs, validity, nearest : the previous indirect volume over ``scene.grid``: (N, 9, 3) (any
        leading shape), (N,), (N,) flat index of each probe's nearest valid probe
    gcode, mask : (P, 6 S² K²) each ray's final-gather hit code and probe-visibility bits at that
        hit, from the capture
    gather : (P, 6 S² K², 9) each ray's gather record: the hit y, its normal facing the gather ray,
        albedo_x albedo_y / π
    face_size, texel_samples : as ``BakeSettings``

    Returns
    -------
    dict: coeffs (P, 9, 3) float64, the SH of the texel maps; maps (P, 6 S², 3) float64, the mean
    over each texel's K² rays of albedo_x albedo_y / π · E_ind(y) (0 without a lit gather hit); path
    (P, 6 S² K²) int8, how each gather hit was blended: 0 from the valid probes that see it, 1 from
    the cell's valid probes (none sees it), 2 from the nearest valid probe (none in the cell is
    valid), -1 no lit gather hit.
    """
    s, k = face_size, texel_samples
    gcode = np.asarray(gcode)
    p = gcode.shape[0]
    gcode, mask = gcode.reshape(-1), np.asarray(mask).reshape(-1)
    rec = np.asarray(gather, np.float64).reshape(-1, 9)
    lit = np.flatnonzero(gcode >= 0)
    nrm, thr = rec[lit, 3:6], rec[lit, 6:9]
    x = rec[lit, :3] + normal_offset(scene.grid) * nrm
    idx, w, g = locate_cell(scene.grid, x)
    extra = ((mask[lit, None].astype(np.int64) >> np.arange(8)) & 1).astype(np.float64)
    c, wsum = blend(coeffs, validity, nearest, scene.grid, idx, w, g, extra)
    hidden = wsum <= 0                                                # no valid probe sees the hit
    path = np.full(len(gcode), -1, np.int8)
    path[lit] = 0
    if hidden.any():
        c[hidden], wsum2 = blend(coeffs, validity, nearest, scene.grid, idx[hidden], w[hidden], g[hidden])
        path[lit[hidden]] = np.where(wsum2 > 0, 1, 2)
    e = np.einsum("mk,mkc->mc", sh.basis(nrm) * sh.A_HAT, c)
    radiance = np.zeros((len(gcode), 3))
    radiance[lit] = thr * e
    maps = radiance.reshape(p, 6 * s * s, k * k, 3).mean(axis=2)
    return {"coeffs": project(maps.reshape(-1, 6, s, s, 3)), "maps": maps, "path": path.reshape(p, -1)}
