"""The arrays a probe volume holds: their layer names, shapes and checks, and what derives from them.

Layers (CONVENTIONS §6): ``total`` — the coefficients, what each probe sees (nz, ny, nx, 9, 3);
``indirect`` — only light reflected by surfaces, same shape; ``visibility`` — per probe an O × O
octahedral map (:func:`shgrid.core.octahedral.octahedral_texel`) of the mean and mean-square
distance to the geometry it sees (nz, ny, nx, O·O, 2); ``relocation`` — per probe the offset in
metres from its grid position to where the bake placed it (nz, ny, nx, 3), each component at most
half the spacing of its axis. ``validity`` (nz, ny, nx) in [0, 1] weighs every probe.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import ShgridError
from ..core.grid import Grid

TOTAL = "total"
INDIRECT = "indirect"
VISIBILITY = "visibility"
RELOCATION = "relocation"
LAYERS = (TOTAL, INDIRECT)  # the coefficient layers a query or an export can read


def check_coeffs(coeffs, what: str = "coeffs") -> np.ndarray:
    """Coefficients (nz, ny, nx, 9, 3) as C-contiguous float32; refuses other shapes and non-numbers."""
    c = np.asarray(coeffs)
    if c.ndim != 5 or c.shape[-2:] != (9, 3) or min(c.shape[:3]) < 1:
        raise ShgridError(f"{what} have shape {c.shape}, expected (nz, ny, nx, 9, 3)")
    if not np.issubdtype(c.dtype, np.number):
        raise ShgridError(f"{what} have dtype {c.dtype}, expected floats")
    return np.ascontiguousarray(c, dtype=np.float32)


def check_validity(validity, shape) -> np.ndarray:
    """Validity (nz, ny, nx) float32 in [0, 1] for a grid of ``shape``; all 1 when ``None``."""
    if validity is None:
        return np.ones(shape, np.float32)
    v = np.asarray(validity, dtype=np.float32)
    if v.shape != shape:
        raise ShgridError(f"validity has shape {v.shape}, expected {shape} like the coefficients")
    if not np.isfinite(v).all() or (v < 0).any() or (v > 1).any():
        raise ShgridError("validity must lie in [0, 1] (1 = usable, 0 = rejected)")
    return v.copy()


def check_visibility(visibility, shape) -> np.ndarray:
    """Visibility maps (nz, ny, nx, O·O, 2) float32 for a grid of ``shape``: finite, non-negative distances."""
    v = np.asarray(visibility, dtype=np.float32)
    size = math.isqrt(v.shape[-2]) if v.ndim == 5 else 0
    if v.ndim != 5 or v.shape[:3] != shape or v.shape[-1] != 2 or size * size != v.shape[-2] or size < 1:
        raise ShgridError(f"visibility has shape {v.shape}, expected {shape + ('O*O', 2)} (an O x O octahedral "
                          "map of mean and mean-square distance per probe)")
    if not np.isfinite(v).all() or (v < 0).any():
        raise ShgridError("visibility distances must be finite and non-negative")
    return v.copy()


def check_relocation(relocation, grid: Grid) -> np.ndarray:
    """Relocation offsets (nz, ny, nx, 3) float32 for ``grid``: finite, within half a spacing per axis."""
    r = np.asarray(relocation, dtype=np.float32)
    if r.shape != grid.shape + (3,):
        raise ShgridError(f"relocation has shape {r.shape}, expected {grid.shape + (3,)} (an offset in metres "
                          "per probe)")
    if not np.isfinite(r).all():
        raise ShgridError("relocation offsets must be finite")
    half = 0.5 * np.asarray(grid.spacing, np.float64) * (1 + 1e-6)
    far = np.abs(r.astype(np.float64)) > half
    if far.any():
        i = int(np.argmax(far.any(axis=-1).reshape(-1)))
        raise ShgridError(f"relocation offset of probe {i} ({', '.join(f'{v:g}' for v in r.reshape(-1, 3)[i])} m) "
                          f"leaves its cell: each component must be at most half the spacing "
                          f"({', '.join(f'{v:g}' for v in half)} m)")
    return r.copy()


def nearest_valid(validity: np.ndarray, grid: Grid) -> np.ndarray:
    """Flat index of the nearest probe with validity > 0 (in metres), for every probe: (nprobes,) int32.

    Every probe is its own when all or none are valid.
    """
    valid = validity > 0
    flat = np.arange(validity.size, dtype=np.int32).reshape(validity.shape)
    if valid.all() or not valid.any():
        return flat.reshape(-1)
    from scipy.ndimage import distance_transform_edt

    sampling = [s if s > 0 else 1.0 for s in grid.spacing[::-1]]  # (z, y, x) order
    _, idx = distance_transform_edt(~valid, sampling=sampling, return_indices=True)
    return flat[idx[0], idx[1], idx[2]].reshape(-1).astype(np.int32)
