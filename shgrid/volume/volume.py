"""Probe volumes: the grid of SH probes (CONVENTIONS §5–6), its layers, and its queries and files.

A :class:`ProbeVolume` holds coefficients (nz, ny, nx, 9, 3) over a :class:`~shgrid.core.grid.Grid`,
the per-probe validity, an optional ``indirect.`` layer (only light reflected by surfaces), an
optional ``visibility`` layer and the bake's metadata (:mod:`shgrid.volume.arrays`). The work is
elsewhere, one thing per module: queries in :mod:`shgrid.volume.query` (their options in
:mod:`shgrid.volume.options`), the file format in :mod:`shgrid.volume.fileformat`, ``shgrid info``
in :mod:`shgrid.volume.info`; the methods here delegate to them.
"""

from __future__ import annotations

import json

import numpy as np

from ..core.errors import ShgridError
from ..core.grid import Grid
from . import fileformat
from .arrays import INDIRECT, TOTAL, check_coeffs, check_relocation, check_validity, check_visibility, nearest_valid
from .info import INFO_DIRECTIONS, volume_info
from .options import DIRECT_SAMPLES, WINDOW_WIDTH, QueryOptions, default_normal_offset
from .query import QUERY_CHUNK, query_volume
from .record import probe_records


class ProbeVolume:
    """A grid of order-2 SH probes (CONVENTIONS §5–6).

    Parameters
    ----------
    coeffs : array_like, shape (nz, ny, nx, 9, 3)
        Raw radiance projections L_lm per probe (what the probe sees in total).
    bounds_min, bounds_max : array_like, shape (3,)
        The box in metres; probes stand on its corners (CONVENTIONS §5).
    validity : array_like, shape (nz, ny, nx), optional
        1 = usable, 0 = inside geometry / rejected, fractions allowed (they scale the probe's
        weight in queries). Default all 1.
    indirect : array_like, shape (nz, ny, nx, 9, 3), optional
        Only light reflected by surfaces (the ``indirect.`` layer).
    meta : dict, optional
        JSON-serialisable metadata (bake settings, scene name and hash, timings).
    visibility : array_like, shape (nz, ny, nx, O·O, 2), optional
        Per probe, an O × O octahedral map (:func:`shgrid.core.octahedral.octahedral_texel`) of
        the mean and mean square distance to the geometry the probe sees (the ``visibility.``
        layer), for ``leak="visibility"`` (a Chebyshev test, as in DDGI).

    Examples
    --------
    >>> import numpy as np, shgrid
    >>> c = np.zeros((2, 2, 2, 9, 3)); c[..., 0, :] = 2 * np.sqrt(np.pi)   # constant sky, L = 1
    >>> vol = shgrid.ProbeVolume(c, bounds_min=(0, 0, 0), bounds_max=(1, 1, 1))
    >>> vol.irradiance([[0.5, 0.5, 0.5]], [[0, 1, 0]]).round(4)            # E = π·L
    array([[3.1416, 3.1416, 3.1416]], dtype=float32)
    """

    def __init__(self, coeffs, bounds_min, bounds_max, validity=None, indirect=None, meta=None, visibility=None,
                 relocation=None):
        self.coeffs = check_coeffs(coeffs).copy()
        nz, ny, nx = self.coeffs.shape[:3]
        self.grid = Grid(tuple(np.asarray(bounds_min, float).reshape(-1)),
                         tuple(np.asarray(bounds_max, float).reshape(-1)), (nx, ny, nz))
        self.validity = check_validity(validity, (nz, ny, nx))
        self.indirect = None if indirect is None else check_coeffs(indirect, "indirect coefficients").copy()
        if self.indirect is not None and self.indirect.shape != self.coeffs.shape:
            raise ShgridError(
                f"indirect coefficients have shape {self.indirect.shape}, expected {self.coeffs.shape}"
            )
        self.visibility = None if visibility is None else check_visibility(visibility, (nz, ny, nx))
        self.relocation = None if relocation is None else check_relocation(relocation, self.grid)
        self.meta = dict(meta or {})
        try:
            json.dumps(self.meta)
        except (TypeError, ValueError) as e:
            raise ShgridError(f"volume metadata must be JSON-serialisable ({e})") from None
        # The arrays are read-only: queries cache derived data (kernel layout, nearest valid probe).
        for arr in (self.coeffs, self.validity, self.indirect, self.visibility, self.relocation):
            if arr is not None:
                arr.setflags(write=False)
        self._nearest = None
        self._records = {}

    # --- construction and layers ----------------------------------------------------------

    @classmethod
    def from_probes(cls, grid: Grid, coeffs, validity=None, indirect=None, meta=None, visibility=None,
                    relocation=None) -> "ProbeVolume":
        """A volume from per-probe coefficients (N, 9, 3) in flat probe order i + nx·(j + ny·k)."""
        c = np.asarray(coeffs)
        if c.shape != (grid.count, 9, 3):
            raise ShgridError(
                f"per-probe coefficients have shape {c.shape}, expected ({grid.count}, 9, 3) for grid dims "
                f"{grid.dims} (flat order i + nx*(j + ny*k))"
            )
        shape = grid.shape
        v = None if validity is None else np.asarray(validity).reshape(shape)
        ind = None if indirect is None else np.asarray(indirect).reshape(shape + (9, 3))
        vis = None if visibility is None else np.asarray(visibility).reshape(shape + np.shape(visibility)[-2:])
        rel = None if relocation is None else np.asarray(relocation).reshape(shape + (3,))
        return cls(c.reshape(shape + (9, 3)), grid.bounds_min, grid.bounds_max, v, ind, meta, vis, rel)

    @property
    def dims(self) -> tuple:
        return self.grid.dims

    @property
    def nearest_valid(self) -> np.ndarray:
        """(nprobes,) int32: flat index of the nearest valid probe of each probe."""
        if self._nearest is None:
            self._nearest = nearest_valid(self.validity, self.grid)
        return self._nearest

    def probe_positions(self) -> np.ndarray:
        """(nprobes, 3) float64: where each probe stands, flat order: its grid position, moved by
        the ``relocation`` layer when there is one."""
        p = self.grid.positions().reshape(-1, 3)
        return p if self.relocation is None else p + self.relocation.reshape(-1, 3)

    @property
    def relocated(self) -> np.ndarray:
        """(nprobes,) bool: probes the bake moved off their grid point."""
        if self.relocation is None:
            return np.zeros(self.grid.count, bool)
        return (self.relocation.reshape(-1, 3) != 0).any(axis=1)

    def layer(self, name: str = TOTAL) -> np.ndarray:
        """Coefficients of a layer: ``total`` (what probes see) or ``indirect``."""
        if name == TOTAL:
            return self.coeffs
        if name == INDIRECT:
            if self.indirect is None:
                raise ShgridError("this volume has no indirect. layer; bake it with shgrid bake to get one")
            return self.indirect
        raise ShgridError(f"unknown layer {name!r}: use total or indirect")

    def records(self, name: str = TOTAL, half: bool = False) -> np.ndarray:
        """A layer as the query kernels read it (:func:`shgrid.volume.record.probe_records`; float16
        with ``half``), built once."""
        key = (name, bool(half))
        if key not in self._records:
            self._records[key] = probe_records(self.layer(name), self.validity, half=bool(half))
        return self._records[key]

    # --- queries --------------------------------------------------------------------------

    def default_normal_offset(self) -> float:
        """The normal offset of queries that give none: 0.1 × the smallest probe spacing, in metres."""
        return default_normal_offset(self.grid)

    def irradiance(self, positions, normals, quantity: str = "irradiance", albedo=None,
                   window: str = "none", window_width: float = WINDOW_WIDTH,
                   clamp_negative: bool = False, normal_offset: float | None = None,
                   layer: str = TOTAL, leak: str | None = None, scene=None, direct: str = "volume",
                   direct_samples: int = DIRECT_SAMPLES, seed: int = 0, half: bool = False,
                   reference: bool = False, return_outside: bool = False, options: QueryOptions | None = None,
                   out: np.ndarray | None = None, chunk: int = QUERY_CHUNK, reorder: bool = True,
                   progress: bool = False):
        """Irradiance (or radiosity, or exitant radiance) at points with normals.

        The options come as keywords or as one :class:`~shgrid.volume.options.QueryOptions`
        (``options=``), not both; :mod:`shgrid.volume.query` does the work.

        Parameters
        ----------
        positions : array_like, shape (N, 3)
            World positions in metres; points outside the box are clamped to it (and counted).
        normals : array_like, shape (N, 3)
            Surface normals, normalised here; zero or non-finite ones are an error naming the row.
        quantity : {"irradiance", "radiosity", "radiance"}
            E; B = ρ·E; or Lo = ρ·E/π, the exitant radiance of a Lambertian surface (CONVENTIONS §1).
        albedo : array_like, shape (3,) or (N, 3), optional
            ρ for radiosity and radiance (required for them).
        window : {"none", "hann", "lanczos"}
            Ringing control on bands l = 1, 2 (:func:`~shgrid.volume.options.window_factors`);
            ``none`` matches the paper.
        window_width : float
            The windows' w (default 3).
        clamp_negative : bool
            Clamp negative irradiance to 0.
        normal_offset : float, optional
            Metres along the normal that the sample point is moved before interpolation; default
            ``0.1 ×`` the smallest probe spacing.
        layer : {"total", "indirect"}
        leak : {"none", "validity", "visibility", "trace"}, optional
            Leak control (which of the cell's 8 probes count): ``none``, plain trilinear;
            ``validity``, invalid probes left out; ``visibility``, also the Chebyshev test of the
            probes' distance maps (the ``visibility`` layer, as DDGI); ``trace``, the segment from
            the point to each probe is traced through ``scene`` and probes behind geometry are left
            out. Default: the best the data allows (trace with a scene, visibility with the layer,
            else validity).
        scene : shgrid.scene.Scene, optional
            The level, for ``leak="trace"`` and ``direct="exact"``.
        direct : {"volume", "exact"}
            ``exact``: direct light (lights, emitters, sky) computed at the point with shadow rays
            through ``scene``, plus the volume's ``indirect`` layer: no order-2 error for small
            bright lights. ``volume``: everything from the volume's ``layer``.
        direct_samples : int
            Emitter and sky samples per point for ``direct="exact"`` (each a shadow ray).
        seed : int
            Seed of those samples (the same inputs give the same bits).
        half : bool
            Probe records as half floats on the device: half the memory traffic, each coefficient
            rounded to float16 (relative error at most 2**-11; the error in E is bounded in
            docs/queries.md). The reference mirrors the rounding.
        reference : bool
            Run the float64 NumPy mirror instead of the kernel (not for ``direct="exact"``).
        return_outside : bool
            Also return the number of points that lay outside the box.
        options : QueryOptions, optional
            All of the options above from ``quantity`` to ``half`` at once.
        out : ndarray, shape (N, 3), optional
            Where to write the results as they come, e.g. an ``np.lib.format.open_memmap``:
            float32 (float64 with ``reference``). Returned.
        chunk : int
            Points read, answered and written at a time: temporaries stay of this size, so
            ``positions`` and ``normals`` may be memory-mapped (``np.load(..., mmap_mode="r")``)
            and of any length. ``shgrid query`` streams files this way (:mod:`shgrid.volume.query_stream`).
        reorder : bool
            Visit each chunk's points bucket by bucket so that neighbours share cached probes
            (results in the input's order, bit for bit the same as without).
        progress : bool
            Show a progress bar on a terminal (``shgrid query`` does).

        Returns
        -------
        ndarray, shape (N, 3), float32 (float64 with ``reference=True``) [, int]
        """
        e, outside = query_volume(
            self, positions, normals, options, reference=reference, out=out, chunk=chunk, reorder=reorder,
            progress=progress, quantity=quantity, albedo=albedo,
            window=window, window_width=window_width, clamp_negative=clamp_negative,
            normal_offset=normal_offset, layer=layer, leak=leak, scene=scene, direct=direct,
            direct_samples=direct_samples, seed=seed, half=half)
        return (e, outside) if return_outside else e

    # --- inspection and files -------------------------------------------------------------

    def info(self, directions: int = INFO_DIRECTIONS) -> dict:
        """Facts about the volume for ``shgrid info`` (:func:`shgrid.volume.info.volume_info`)."""
        return volume_info(self, directions)

    def save(self, path, half: bool = False) -> None:
        """Write the volume atomically: ``.exr`` (CONVENTIONS §6; half floats with ``half``) or ``.npz``."""
        fileformat.write_volume(path, self, half)

    @classmethod
    def load(cls, path) -> "ProbeVolume":
        """Read a volume from ``.exr`` or ``.npz``; damaged or inconsistent files are refused in one line."""
        a = fileformat.read_volume(path)
        try:
            return cls(a.coeffs, a.grid.bounds_min, a.grid.bounds_max, a.validity, a.indirect, a.meta, a.visibility,
                       a.relocation)
        except ShgridError as e:
            raise ShgridError(f"{path}: {e}") from None
