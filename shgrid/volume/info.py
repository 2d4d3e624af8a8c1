"""Facts about a probe volume, as ``shgrid info`` reports them."""

from __future__ import annotations

import numpy as np

from ..core import sh
from .arrays import INDIRECT, RELOCATION, TOTAL, VISIBILITY

INFO_DIRECTIONS = 1024  # directions per probe over which the irradiance range is checked
INFO_BATCH = 1 << 24    # values per batch of the check: bounded memory for any volume


def fibonacci_directions(count: int) -> np.ndarray:
    """``count`` nearly uniform unit directions (Fibonacci sphere), shape (count, 3), float64."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def volume_info(volume, directions: int = INFO_DIRECTIONS) -> dict:
    """Facts about ``volume`` (a ProbeVolume) for ``shgrid info``, JSON-serialisable.

    Grid (dims, bounds, spacing, probe count), invalid and partly valid probes, the probes the bake
    moved (``relocated_probes``, and the largest move as a fraction of the spacing), the range of the
    total layer's irradiance over ``directions`` directions per probe and how many probes have a
    direction with negative irradiance or negative order-2 radiance, the layers, the metadata.
    """
    d = fibonacci_directions(directions)
    y = sh.basis(d).astype(np.float32)                        # (D, 9)
    flat = volume.coeffs.reshape(-1, 9, 3)
    e_min, e_max = np.full(3, np.inf), np.full(3, -np.inf)
    neg_e = neg_l = 0
    step = max(1, INFO_BATCH // (directions * 3))
    for s in range(0, flat.shape[0], step):
        c = flat[s : s + step]                                # (p, 9, 3)
        e = np.einsum("dk,pkc->pdc", y * sh.A_HAT.astype(np.float32), c)
        lrec = np.einsum("dk,pkc->pdc", y, c)
        e_min = np.minimum(e_min, e.min(axis=(0, 1)))
        e_max = np.maximum(e_max, e.max(axis=(0, 1)))
        neg_e += int(np.count_nonzero((e < 0).any(axis=(1, 2))))
        neg_l += int(np.count_nonzero((lrec < 0).any(axis=(1, 2))))
    v = volume.validity
    g = volume.grid
    moved = volume.relocated
    spacing = np.where(g.spacing > 0, g.spacing, 1.0)
    shift = 0.0 if volume.relocation is None else float(np.abs(volume.relocation.reshape(-1, 3) / spacing).max())
    return {
        "dims": list(g.dims),
        "bounds_min": list(g.bounds_min),
        "bounds_max": list(g.bounds_max),
        "spacing": g.spacing.tolist(),
        "probes": g.count,
        "invalid_probes": int(np.count_nonzero(v == 0)),
        "partly_valid_probes": int(np.count_nonzero((v > 0) & (v < 1))),
        "relocated_probes": int(np.count_nonzero(moved)),
        "relocated_invalid": int(np.count_nonzero(moved & (v.reshape(-1) == 0))),
        "max_relocation": round(shift, 6),
        "irradiance_min": e_min.tolist(),
        "irradiance_max": e_max.tolist(),
        "probes_with_negative_irradiance": neg_e,
        "probes_with_negative_radiance": neg_l,
        "directions_checked": directions,
        "layers": [TOTAL] + ([INDIRECT] if volume.indirect is not None else [])
        + ([VISIBILITY] if volume.visibility is not None else [])
        + ([RELOCATION] if volume.relocation is not None else []),
        "meta": volume.meta,
    }
