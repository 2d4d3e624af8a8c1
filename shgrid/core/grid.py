"""The probe grid (CONVENTIONS §5): an axis-aligned box and probe counts per axis.

Probe (i, j, k) stands at min + (max − min) · (i, j, k)/(dims − 1): probes on the box's corners;
an axis with one probe stands at the box's centre on that axis. Arrays over the grid are shaped
(nz, ny, nx, ...), x fastest; the flat probe index is i + nx·(j + ny·k). :meth:`Grid.locate`
finds the cell of the 8 probes around a point, as the query kernels do (kernels/volume_sample.h).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ShgridError

MAX_PROBES = 1 << 26  # 67 million probes: beyond that no volume of this kind fits in memory
VOLUME_BYTES_PER_PROBE = 2 * 27 * 4 + 4  # float32 total and indirect. coefficients, validity
# The 8 corners of a cell, corner = dx + 2·dy + 4·dz (the order of volume_cell in the kernels).
CORNERS = np.array([[c & 1, (c >> 1) & 1, c >> 2] for c in range(8)])


def _vec3(value, what: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ShgridError(f"{what} must be three numbers, got {value!r}") from None
    if v.shape != (3,):
        raise ShgridError(f"{what} must be three numbers, got {value!r}")
    if not np.isfinite(v).all():
        raise ShgridError(f"{what} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class Location:
    """Where points lie in a grid (:meth:`Grid.locate`), N points.

    Attributes
    ----------
    coords : ndarray, shape (N, 3), float64
        Continuous grid coordinates (x, y, z), clamped to [0, dims − 1] (0 on one-probe axes).
    fractions : ndarray, shape (N, 3), float64
        Position inside the cell, each in [0, 1]: coords minus the cell's lower corner.
    corners : ndarray, shape (N, 8), int64
        Flat indices of the cell's 8 probes, corner = dx + 2·dy + 4·dz (:data:`CORNERS`); on an
        axis with one probe both sides name the same probe.
    nearest : ndarray, shape (N,), int64
        Flat index of the probe nearest to the point in grid coordinates (ties upward).
    outside : ndarray, shape (N,), bool
        The point lay outside the box (it was clamped to it).
    """

    coords: np.ndarray
    fractions: np.ndarray
    corners: np.ndarray
    nearest: np.ndarray
    outside: np.ndarray

    def weights(self, corner: int) -> np.ndarray:
        """Trilinear weights of one corner (0–7), shape (N,), float64."""
        d = CORNERS[corner]
        return np.prod(np.where(d, self.fractions, 1.0 - self.fractions), axis=1)


@dataclass(frozen=True)
class Grid:
    """Probe grid: ``bounds_min``, ``bounds_max`` (3,) float64 in metres and ``dims`` (nx, ny, nz)."""

    bounds_min: tuple
    bounds_max: tuple
    dims: tuple

    def __post_init__(self):
        lo = _vec3(self.bounds_min, "grid min")
        hi = _vec3(self.bounds_max, "grid max")
        try:
            dims = tuple(int(d) for d in np.asarray(self.dims).reshape(-1))
        except (TypeError, ValueError):
            raise ShgridError(f"grid dims must be three positive integers, got {self.dims!r}") from None
        if len(dims) != 3 or any(d < 1 for d in dims) or any(float(d) != float(x) for d, x in
                                                               zip(dims, np.asarray(self.dims).reshape(-1))):
            raise ShgridError(f"grid dims must be three positive integers, got {self.dims!r}")
        for axis, a, b, n in zip("xyz", lo, hi, dims):
            if b < a:
                raise ShgridError(f"grid max.{axis} = {b} is below min.{axis} = {a}; swap them")
            if b == a and n > 1:
                raise ShgridError(
                    f"grid is flat along {axis} (min = max = {a}) but has {n} probes there; "
                    f"give it an extent or dims {axis} = 1"
                )
        if math.prod(dims) > MAX_PROBES:  # refused before anything is allocated
            n = math.prod(dims)
            raise ShgridError(
                f"grid dims {dims} make {n:,} probes (about {n * VOLUME_BYTES_PER_PROBE // 2**30:,} GiB for "
                f"the volume alone), more than {MAX_PROBES:,}; use fewer probes (a larger spacing)"
            )
        object.__setattr__(self, "bounds_min", tuple(float(x) for x in lo))
        object.__setattr__(self, "bounds_max", tuple(float(x) for x in hi))
        object.__setattr__(self, "dims", dims)

    @classmethod
    def from_spacing(cls, bounds_min, bounds_max, spacing: float) -> "Grid":
        """The grid over the box with probes at most ``spacing`` apart (at least 2 per non-flat axis)."""
        lo, hi = _vec3(bounds_min, "grid min"), _vec3(bounds_max, "grid max")
        if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
            raise ShgridError(f"grid spacing must be a positive number of metres, got {spacing!r}")
        ext = hi - lo
        for axis, e in zip("xyz", ext):  # before the counts: 1e-200 m would make numbers of 200 digits
            if e / spacing > MAX_PROBES:
                raise ShgridError(f"grid spacing {spacing:g} m makes more than {MAX_PROBES:,} probes along {axis} "
                                  f"({e:g} m); use a larger spacing")
        dims = tuple(1 if e <= 0 else max(2, int(math.ceil(e / spacing - 1e-9)) + 1) for e in ext)
        return cls(tuple(lo), tuple(hi), dims)

    @property
    def count(self) -> int:
        return math.prod(self.dims)

    @property
    def shape(self) -> tuple:
        """(nz, ny, nx): the leading shape of arrays over the grid."""
        nx, ny, nz = self.dims
        return (nz, ny, nx)

    @property
    def spacing(self) -> np.ndarray:
        """Distance between neighbouring probes per axis, (3,) float64 (0 on one-probe axes)."""
        d = np.array(self.dims, dtype=np.float64)
        ext = np.array(self.bounds_max) - np.array(self.bounds_min)
        return np.where(d > 1, ext / np.maximum(d - 1, 1), 0.0)

    def positions(self) -> np.ndarray:
        """World position of every probe, shape (nz, ny, nx, 3), float64."""
        axes = []
        for a, b, n in zip(self.bounds_min, self.bounds_max, self.dims):
            axes.append(np.array([(a + b) / 2.0]) if n == 1 else a + (b - a) * np.arange(n) / (n - 1))
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        return np.stack([x, y, z], axis=-1)

    def flat_index(self, i, j, k):
        """i + nx·(j + ny·k)."""
        nx, ny, _ = self.dims
        return np.asarray(i) + nx * (np.asarray(j) + ny * np.asarray(k))

    def locate(self, points) -> Location:
        """The cell of the 8 probes around each point, as the query kernels find it.

        Points outside the box are clamped to it and flagged (CONVENTIONS §5); the last cell along
        an axis is [n − 2, n − 1], so a point on the box's upper face has fraction 1 there.

        Parameters
        ----------
        points : array_like, shape (N, 3)
            World positions in metres.

        Returns
        -------
        Location
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        nx, ny, _ = self.dims
        dims = np.array(self.dims)
        lo, hi = np.array(self.bounds_min), np.array(self.bounds_max)
        outside = ((p < lo) | (p > hi)).any(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            g = np.where(dims > 1, (np.clip(p, lo, hi) - lo) / (hi - lo) * (dims - 1), 0.0)
        g = np.clip(g, 0.0, dims - 1)
        c0 = np.minimum(np.floor(g).astype(np.int64), np.maximum(dims - 2, 0))
        step = np.array([1 if nx > 1 else 0, nx if ny > 1 else 0, nx * ny if dims[2] > 1 else 0])
        base = c0 @ np.array([1, nx, nx * ny])
        corners = base[:, None] + (CORNERS @ step)[None, :]
        r = np.minimum(np.floor(g + 0.5).astype(np.int64), dims - 1)  # ties upward, as the kernels
        return Location(coords=g, fractions=g - c0, corners=corners, nearest=r @ np.array([1, nx, nx * ny]),
                        outside=outside)

    def to_dict(self) -> dict:
        return {"min": list(self.bounds_min), "max": list(self.bounds_max), "dims": list(self.dims)}
