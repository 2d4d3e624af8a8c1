"""Irradiance queries of a probe volume: the host side of ``kernels/query.cl``.

:func:`query_volume` checks the points, builds and resolves the :class:`~shgrid.volume.options.QueryOptions`,
and runs the float64 mirror (:mod:`shgrid.reference.query`) or the kernels, in launches of at most
:data:`QUERY_CHUNK` points; the quantity's albedo is applied last. Queries that trace the level
(leak ``trace``, exact direct light) run ``kernels/query_scene.cl`` (:mod:`shgrid.volume.query_scene`,
mirror :mod:`shgrid.reference.query_scene`) with the same arguments and then the scene's, the others
``query``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..core import cl, sh
from ..core.errors import ShgridError
from ..core.grid import Grid
from ..projection.irradiance import check_normals
from ..reference.query import query as reference_query
from ..reference.query_scene import query_scene as reference_query_scene
from . import query_scene, record
from .options import LEAK_MODES, QueryOptions

QUERY_CHUNK = 1 << 22  # points per kernel launch: bounded memory for any N
QUERY_POINTS_PER_ITEM = 16  # consecutive points per work-item of kernels/query.cl (8: -20 %, 32, 64: no gain)


@dataclasses.dataclass(frozen=True)
class QueryArgs:
    """The arguments of ``query`` in kernels/query.cl, named, in the kernel's order (``query_scene``
    takes the same, then :class:`shgrid.volume.query_scene.SceneArgs`)."""

    records: object        # buffer: (nprobes, 32) float32 probe records (shgrid.volume.record)
    nearest: object        # buffer: (nprobes,) int32 nearest valid probe
    visibility: object     # buffer: (nprobes, O*O, 2) float32 (one dummy map without the layer)
    vis_size: int          # O
    leak_mode: int         # index in LEAK_MODES
    probe_offsets: object  # buffer: (nprobes, 3) float32 relocation offsets (one dummy without the layer)
    relocated: bool        # the volume has a relocation layer
    positions: object      # buffer: (n, 3) float32
    normals: object        # buffer: (n, 3) float32
    out: object            # buffer: (n, 3) float32
    outside: object        # buffer: 2 int32, points outside the box and points with bad input
    grid: Grid             # lx ly lz, hx hy hz, nx ny nz
    normal_offset: float
    sigma: tuple           # sigma1, sigma2
    clamp_negative: bool
    n: int

    def values(self) -> list:
        g = self.grid
        return [self.records, self.nearest, self.visibility, np.int32(self.vis_size), np.int32(self.leak_mode),
                self.probe_offsets, np.int32(bool(self.relocated)),
                self.positions, self.normals, self.out, self.outside,
                *(np.float32(v) for v in g.bounds_min), *(np.float32(v) for v in g.bounds_max),
                *(np.int32(d) for d in g.dims), np.float32(self.normal_offset),
                np.float32(self.sigma[0]), np.float32(self.sigma[1]), np.int32(bool(self.clamp_negative)),
                np.int32(self.n)]


def query_defines() -> dict:
    """The ``-D`` constants of kernels/query.cl."""
    return {**sh.kernel_defines(), **record.kernel_defines(), "QUERY_POINTS_PER_ITEM": QUERY_POINTS_PER_ITEM}


def check_points(positions: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Refuse non-finite positions and zero or non-finite normals, naming the first bad row;
    returns the normals, made unit where float32 could not square them."""
    p = positions
    with np.errstate(over="ignore", invalid="ignore"):
        bad = np.zeros(len(p), bool) if np.isfinite(p.sum()) else ~np.isfinite(p).all(axis=1)
    if bad.any():
        row = int(np.argmax(bad))
        raise ShgridError(f"position at row {row} is not finite ({', '.join(map(repr, p[row].tolist()))}); "
                          f"{int(bad.sum())} bad rows in all")
    return check_normals(normals)


def query_volume(volume, positions, normals, options: QueryOptions | None = None, *, reference: bool = False,
                 **keywords):
    """Irradiance (or radiosity, or exitant radiance) at points: ``ProbeVolume.irradiance`` without its
    ``return_outside``.

    Parameters
    ----------
    volume : ProbeVolume
    positions, normals : array_like, shape (N, 3)
    options : QueryOptions, optional
        Or the same as ``keywords`` (not both).
    reference : bool
        The float64 mirror instead of the kernels.

    Returns
    -------
    values : ndarray, shape (N, 3), float32 (float64 with ``reference``)
    outside : int
        Points outside the box (clamped to it).
    """
    p = np.asarray(positions)
    if p.ndim != 2 or p.shape[1] != 3 or not np.issubdtype(p.dtype, np.number):
        raise ShgridError(f"positions have shape {p.shape}, expected (N, 3) numbers")
    n = np.asarray(normals)
    if n.shape[-1:] != (3,) or not np.issubdtype(n.dtype, np.number):
        raise ShgridError(f"normals have shape {n.shape} and dtype {n.dtype}, expected (..., 3) numbers")
    if n.shape != p.shape:
        raise ShgridError(f"normals have shape {n.shape}, positions {p.shape}: give one normal per position")
    if reference:
        n = check_points(p, n)
    opts = QueryOptions.from_keywords(options, **keywords)
    factor = opts.albedo_factor(len(p))
    opts = opts.resolve(volume)
    if reference:
        if opts.exact_direct:
            raise ShgridError("reference=True does not mirror direct='exact' (Monte-Carlo light sampling)")
        args = (volume.layer(opts.source_layer), volume.validity, volume.nearest_valid, volume.grid, p, n)
        if opts.leak == "trace":
            e, outside = reference_query_scene(*args, opts.scene, opts.normal_offset, opts.sigma,
                                               opts.clamp_negative, relocation=volume.relocation)
        else:
            e, outside = reference_query(*args, opts.normal_offset, opts.sigma, opts.clamp_negative,
                                         leak=opts.leak, visibility=volume.visibility,
                                         relocation=volume.relocation)
    else:
        e, outside, bad = run_kernel(volume, p, n, opts)
        if bad:
            # The kernel saw a bad row: name it, or (finite normals beyond float32's squares)
            # hand the kernel unit normals and run again.
            n = check_points(p, n)
            e, outside, _ = run_kernel(volume, p, n, opts)
    if factor is not None:
        e = (e * factor).astype(np.float64 if reference else np.float32)
    return e, outside


def run_kernel(volume, positions: np.ndarray, normals: np.ndarray, options: QueryOptions):
    """Irradiance from the kernels for resolved options (:meth:`QueryOptions.resolve`), unchecked input.

    Returns (E (N, 3) float32, points outside the box, points with a bad position or normal).
    """
    count = positions.shape[0]
    out = np.empty((count, 3), dtype=np.float32)
    if count == 0:
        return out, 0, 0
    records = volume.records(options.source_layer)
    queue = cl.get_queue()
    use_scene = query_scene.traces_scene(options)
    if use_scene:
        kern, scene_args = query_scene.scene_kernel(options)
    else:
        kern = cl.kernel("query.cl", "query", query_defines())
        scene_args = []
    vis = volume.visibility if volume.visibility is not None else np.zeros((1, 1, 1, 1, 2), np.float32)
    outside = np.zeros(2, np.int32)  # points outside the box, points with bad input
    obuf = cl.to_device(outside, write=True)
    local = (64,) if cl.is_cpu() and not use_scene else ((1,) if cl.is_cpu() else None)
    per_item = 1 if use_scene else QUERY_POINTS_PER_ITEM  # query.cl: points per work-item
    base = QueryArgs(records=cl.to_device(records), nearest=cl.to_device(volume.nearest_valid),
                     visibility=cl.to_device(vis), vis_size=math.isqrt(vis.shape[-2]),
                     leak_mode=LEAK_MODES.index(options.leak),
                     probe_offsets=cl.to_device(np.zeros(3, np.float32) if volume.relocation is None
                                          else np.ascontiguousarray(volume.relocation, np.float32)),
                     relocated=volume.relocation is not None, positions=None, normals=None, out=None,
                     outside=obuf, grid=volume.grid, normal_offset=options.normal_offset, sigma=options.sigma,
                     clamp_negative=options.clamp_negative, n=0)
    for start in range(0, count, QUERY_CHUNK):
        stop = min(start + QUERY_CHUNK, count)
        m = stop - start
        # Zero-copy where the caller's arrays already are float32 and contiguous.
        pos = np.ascontiguousarray(positions[start:stop], dtype=np.float32)
        nor = np.ascontiguousarray(normals[start:stop], dtype=np.float32)
        dst = cl.to_device(out[start:stop], write=True)
        args = dataclasses.replace(base, positions=cl.to_device(pos), normals=cl.to_device(nor), out=dst, n=m)
        kern.set_args(*args.values(), *scene_args)
        step = local[0] if local else 1
        items = -(-m // per_item)
        cl.run(kern, queue, (-(-items // step) * step,), local)
        cl.read_back(queue, dst, out[start:stop])
    cl.read_back(queue, obuf, outside)
    return out, int(outside[0]), int(outside[1])
