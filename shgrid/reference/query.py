"""Float64 mirror of ``kernels/query.cl``: the cell from :meth:`shgrid.core.grid.Grid.locate`, trilinear
probe interpolation with leak control (none, validity, visibility), then irradiance.

The traced leak mode of ``kernels/query_scene.cl`` is mirrored by :mod:`shgrid.reference.query_scene`,
which hands its per-corner weights to :func:`query`."""

from __future__ import annotations

import numpy as np

from ..core import sh
from ..core.octahedral import octahedral_texel


def probe_positions(grid, idx, relocation=None):
    """World positions (N, 3) of the probes with flat indices ``idx`` (N,), moved by ``relocation``
    ((nz, ny, nx, 3) offsets, the volume's relocation layer) when given (volume_probe_moved in
    kernels/volume_sample.h)."""
    nx, ny, _ = grid.dims
    ijk = np.stack([idx % nx, (idx // nx) % ny, idx // (nx * ny)], axis=-1)
    lo, hi, dims = np.array(grid.bounds_min), np.array(grid.bounds_max), np.array(grid.dims)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(dims > 1, lo + (hi - lo) * ijk / np.maximum(dims - 1, 1), (lo + hi) / 2)
    if relocation is not None:
        q = q + np.asarray(relocation, np.float64).reshape(-1, 3)[idx]
    return q


def _visibility_weight(visibility, grid, idx, p, n, relocation=None):
    """Mirror of visibility_weights in kernels/leak.h for one corner: (N,) weights."""
    o2 = visibility.shape[-2]
    size = int(round(np.sqrt(o2)))
    v = p - probe_positions(grid, idx, relocation)
    d = np.linalg.norm(v, axis=1)
    safe = np.where(d > 0, d, 1.0)
    m = visibility.reshape(-1, o2, 2)[idx, octahedral_texel(v / safe[:, None], size)]
    mean, var = m[:, 0], np.abs(m[:, 1] - m[:, 0] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        cheb = np.where(d > mean, var / (var + (d - mean) ** 2), 1.0)
    w = np.where(d > 0, np.where(d > mean, cheb**3, 1.0), 1.0)
    return np.maximum(w, 1e-6)


def query(coeffs, validity, nearest, grid, positions, normals, normal_offset=0.0,
          sigma=(1.0, 1.0), clamp_negative=False, return_weight_sum=False, leak="validity",
          visibility=None, corner_weight=None, relocation=None):
    """Irradiance at points from a probe volume, float64.

    Parameters
    ----------
    coeffs : (nz, ny, nx, 9, 3); validity : (nz, ny, nx); nearest : (nz·ny·nx,) flat index of the
        nearest valid probe; grid : :class:`shgrid.core.grid.Grid`; positions, normals : (N, 3);
        sigma : window factors of bands 1 and 2; leak : "none", "validity" or "visibility", as
        ProbeVolume.irradiance, with visibility (nz, ny, nx, O·O, 2); relocation : (nz, ny, nx, 3)
        offsets of the probes, optional: the visibility test measures from the moved probes (the
        trilinear weights stay the grid's).
    corner_weight : callable, optional
        ``corner_weight(idx)`` → (N,) weights of the corners with flat probe indices ``idx`` (N,),
        multiplied into the validity weights (leak "trace",
        :func:`shgrid.reference.query_scene.query_scene`); a point it leaves no weight falls back to
        validity alone, as ``kernels/query_scene.cl`` does.

    Returns
    -------
    E : (N, 3) float64, outside : int (points outside the box, clamped)[, weight sum (N,): the
        validity-weighted trilinear weights before renormalisation; near 0 the result jumps to
        the nearest valid probe, so float32 and float64 may disagree there].
    """
    if leak not in ("none", "validity", "visibility"):
        raise ValueError(f"leak={leak!r}: this mirror takes none, validity or visibility "
                         "(leak 'trace' is shgrid.reference.query_scene)")
    flat = np.asarray(coeffs, np.float64).reshape(-1, 27)
    val = np.asarray(validity, np.float64).reshape(-1)
    n = np.asarray(normals, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    p = np.asarray(positions, np.float64) + normal_offset * n
    cell = grid.locate(p)
    outside = int(np.count_nonzero(cell.outside))

    def blend(extra_on: bool):
        acc = np.zeros((len(p), 27))
        wsum = np.zeros(len(p))
        for corner in range(8):
            idx = cell.corners[:, corner]
            w = cell.weights(corner) * (val[idx] if leak != "none" else 1.0)
            if extra_on and leak == "visibility":
                w = w * _visibility_weight(visibility, grid, idx, p, n, relocation)
            elif extra_on and corner_weight is not None:
                w = w * corner_weight(idx)
            acc += w[:, None] * flat[idx]
            wsum += w
        return acc, wsum

    acc, wsum = blend(True)
    if corner_weight is not None:  # every probe hidden: fall back to validity, as the kernel
        hidden = wsum <= 0
        if hidden.any():
            acc2, wsum2 = blend(False)
            acc[hidden], wsum[hidden] = acc2[hidden], wsum2[hidden]
    ok = wsum > 0
    acc[ok] /= wsum[ok, None]
    fallback = np.asarray(nearest)[cell.nearest[~ok]]
    acc[~ok] = flat[fallback]
    factors = np.array([1.0, sigma[0], sigma[0], sigma[0]] + [sigma[1]] * 5)
    e = np.einsum("nk,nkc->nc", sh.basis(n) * sh.A_HAT * factors, acc.reshape(-1, 9, 3))
    if clamp_negative:
        e = np.maximum(e, 0.0)
    return (e, outside, wsum) if return_weight_sum else (e, outside)


def bucket_keys(grid, positions, bucket_cells, bucket_dims):
    """The bucket of each point as kernels/query.cl's query_buckets computes it: a block of
    ``bucket_cells``³ cells numbered i + bnx·(j + bny·k) for ``bucket_dims`` (bnx, bny, bnz), from
    the position clamped to the box, in float32 as the kernel does."""
    p = np.asarray(positions, np.float32).reshape(-1, 3)
    lo, hi = np.float32(grid.bounds_min), np.float32(grid.bounds_max)
    key = np.zeros(len(p), np.int64)
    for axis in (2, 1, 0):
        n = grid.dims[axis]
        scale = np.float32(n - 1) / (hi[axis] - lo[axis]) if n > 1 else np.float32(0.0)
        with np.errstate(invalid="ignore", over="ignore"):
            g = (p[:, axis] - lo[axis]) * scale
        g = np.where(g >= 0, g, np.float32(0.0))             # NaN clamps to 0, as VS_CLAMPF
        g = np.minimum(g, np.float32(n - 1)).astype(np.int64) // bucket_cells
        key = key * bucket_dims[axis] + np.minimum(g, bucket_dims[axis] - 1)
    return key


def visiting_order(grid, positions, bucket_cells, bucket_dims):
    """Mirror of the counting sort in kernels/query.cl (query_buckets, query_offsets, query_scatter):
    the points' indices sorted, stably, by :func:`bucket_keys`."""
    return np.argsort(bucket_keys(grid, positions, bucket_cells, bucket_dims), kind="stable").astype(np.int32)
